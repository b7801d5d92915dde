"""The replay of saved runs (plant_exudyn.authors_replay) on a run written here in the
authors' file layout: RK4 of the analytic split wrist at 0.1 ms under piecewise-constant
body torques, so the plant's replay errors and the inverse-dynamics residual measure how
well the Exudyn plant and the analytic model agree (and the serial wrist does not)."""
import numpy as np
import pytest

from plant_exudyn.authors_replay import AuthorsDataError, format_results, validate_authors
from wrist_model.hand import hand_preset

STEP = 0.002
GRAVITY = 9.8067


def write_checkout(root, seconds=1.3):
    from scipy.io import savemat

    hand = hand_preset("cad")
    damping = (0.1, 0.1, 0.1)
    n = int(round(seconds / STEP))
    t = STEP * np.arange(n + 1)
    inputs = np.zeros((6, n + 1))
    inputs[0] = -0.05 + 0.1 * np.sin(2 * np.pi * 1.3 * t)
    inputs[1] = 0.45 + 0.2 * np.sin(2 * np.pi * 0.9 * t)
    x = np.array([0.1, -0.2, 0.0, 0.0])
    states = np.zeros((6, n + 1))
    for k in range(n + 1):
        sup, grad, _ = hand.wrist.supination_derivatives(x[:2])
        states[:, k] = [x[0], x[1], sup, x[2], x[3], grad @ x[2:]]
        u = inputs[:2, k]

        def f(y):
            return np.concatenate([y[2:], hand.accelerations(y[:2], y[2:], u, damping, (0.0, 0.0, -GRAVITY))])

        h = STEP / 20
        for _ in range(20):
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    (root / "Data").mkdir()
    savemat(root / "Data" / "arm_no_trem.mat", {"simStateData": states})
    savemat(root / "Data" / "arm_no_trem_inp.mat", {"simInputData": inputs})
    (root / "Arm_Parameters.m").write_text(f"P_Sys_Val=  [{GRAVITY};  {GRAVITY};  100;  0.1;  0.05;  1];\n")
    return root


@pytest.mark.slow
def test_replay_of_an_analytic_split_run(tmp_path):
    results = validate_authors(write_checkout(tmp_path), runs=("arm_no_trem",), windows=2, stride=5)
    split, serial = results
    worst = split.replay[0.1][1]
    # the residual left is the 2 ms differences' own error (about 5e-6 N*m here)
    assert worst.max() < 2e-5 and split.torque_rms.max() < 2e-5
    assert serial.torque_rms[0] > 100 * split.torque_rms[0]
    # this run keeps the split constraint, so its recorded supination changes nothing
    assert split.supination_drift_rms < 1e-12 and split.torque_rms_recorded_sup.max() < 2e-5
    assert serial.torque_rms_recorded_sup is None
    assert "arm_no_trem | split" in format_results(results)


def test_a_folder_without_the_runs_is_refused(tmp_path):
    (tmp_path / "Arm_Parameters.m").write_text("P_Sys_Val=[9.81; 9.81];\n")
    with pytest.raises(AuthorsDataError, match="missing run files"):
        validate_authors(tmp_path, runs=("arm_no_trem",))
    with pytest.raises(AuthorsDataError, match="no such directory"):
        validate_authors(tmp_path / "nowhere")
