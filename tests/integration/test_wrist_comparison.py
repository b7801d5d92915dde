"""The wrist comparison study, shortened to one tremor scenario over 3 s: the serial run's
plant really is serial (no induced supination) and the split run's follows wrist_model's
split constraint, and the table and figure are written."""
import numpy as np

from orchestrator.recorder import load_run
from tremorsim.studies import wrist_comparison
from wrist_model.wrist_kinematics import WristKinematics


def test_both_wrists_run_as_named(tmp_path):
    study = wrist_comparison(tmp_path, scenarios=("posture_tremor_gravity_ff",), stop_time=3.0, log=lambda *_: None)
    split_kinematics = WristKinematics("split")
    for wrist in ("serial", "split"):
        run = load_run(tmp_path / wrist / "posture_tremor_gravity_ff")
        q = np.column_stack([run["plant.q_rud"], run["plant.q_fe"]])
        expected = [split_kinematics.supination(row) if wrist == "split" else 0.0 for row in q[::20]]
        assert np.abs(run["plant.q_sup"][::20] - expected).max() < 1e-9
    assert np.abs(run["plant.q_sup"]).max() > 1e-4     # the split run leaves the small-angle limit's zero
    assert study.metrics[("posture_tremor_gravity_ff", "split")].tremor_band_rms is not None
    assert "| posture_tremor_gravity_ff |" in (tmp_path / "wrist_comparison.md").read_text()
    assert study.figure.stat().st_size > 10_000
