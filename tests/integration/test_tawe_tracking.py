"""The TAWE tracking scenario (thesis Fig. 3.5-3.6) under the master: the MPC on the TAWE's
reduced model drives the Exudyn closed chain through the actuators at w1, w2."""
import numpy as np

from orchestrator.recorder import load_run
from tremorsim.metrics import run_limits
from tremorsim.run import run_scenario

STOP_TIME = 2.0           # s: the first second settles, the second is measured
# measured over 1..2 s: RMS 9.9e-5 rad RUD, 5.1e-5 rad FE, max 1.3e-4 rad (the forearm-only
# mpc_tracking: 5.5e-5, 6.9e-5, max 8.8e-5); the bounds leave a factor of about 5
TRACKING_RMS_BOUND = 5e-4      # rad, per axis
TRACKING_MAX_BOUND = 1e-3      # rad, per axis
CLOSURE_BOUND = 1e-9           # m or rad (measured 7.9e-11)


def test_tawe_tracking_follows_the_reference_through_the_actuators(tmp_path):
    run_scenario("tawe_tracking", tmp_path, stop_time=STOP_TIME, progress=False)
    run = load_run(tmp_path)
    after = run.time >= 1.0
    _, torque_limits = run_limits(run)   # the run's own: the actuators' limits at w1, w2
    for axis in ("rud", "fe"):
        error = (run[f"reference.ref_q_{axis}"] - run[f"plant.q_{axis}"])[after]
        assert np.sqrt(np.mean(error ** 2)) <= TRACKING_RMS_BOUND, axis
        assert np.max(np.abs(error)) <= TRACKING_MAX_BOUND, axis
        low, high = torque_limits[axis]
        u = run[f"controller.tau_exo_{axis}"]
        assert np.all((low <= u) & (u <= high)), axis
    assert not np.any(run["controller.fallback_active"])
    assert np.all(run["controller.qp_status"] == 0)
    assert np.max(run["plant.closure_residual"]) < CLOSURE_BOUND
    # the linkage moves with the wrist: w1 follows RUD, w2 follows FE
    assert np.ptp(run["plant.q_exo_1"]) > 0.1 and np.ptp(run["plant.q_exo_2"]) > 0.1
