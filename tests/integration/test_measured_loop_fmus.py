"""Integration tests: the built Sensors, Actuator and StateEstimator FMUs under FMPy, and
the measured loop under the master."""
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from exo_hardware.actuator import ActuatorCore, ActuatorSettings
from exo_hardware.sensors import SensorsCore, SensorSettings
from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from tests.fmu_harness import FMI2_ERROR, FmuHarness

H = 0.005
NAMES = ("Sensors", "Actuator", "StateEstimator")


@pytest.fixture(scope="module")
def harness(project_fmu):
    return {name: FmuHarness(project_fmu(name)) for name in NAMES}


@pytest.mark.parametrize("name", NAMES)
def test_fmpy_validate_reports_no_problem(harness, name):
    assert validate_fmu(str(harness[name].path)) == []


def test_declared_feedthrough(harness):
    def deps(name):
        return {u.variable.name: sorted(d.name for d in u.dependencies) for u in harness[name].md.outputs}
    sensors = deps("Sensors")
    assert sensors["q_meas_fe"] == ["q_fe"] and sensors["dq_meas_rud"] == ["dq_rud"]
    assert deps("Actuator") == {"tau_exo_rud": ["dq_meas_rud", "dq_rud", "tau_cmd_rud"],
                                "tau_exo_fe": ["dq_fe", "dq_meas_fe", "tau_cmd_fe"]}
    # the estimates follow the readings of the same step, never the torque of the last one
    estimator = deps("StateEstimator")
    assert estimator["q_est_rud"] == ["dq_meas_fe", "dq_meas_rud", "q_meas_fe", "q_meas_rud"]
    assert all("tau_cmd_rud" not in d for d in estimator.values())


def test_sensors_fmu_reproduces_the_core(harness):
    inst = harness["Sensors"].initialized("sensors", seed=9, gyro_rate=400.0)
    core = SensorsCore(SensorSettings(seed=9, gyro_rate=400.0))
    rng = np.random.default_rng(1)
    for k in range(60):  # FMI order at t_k: set the state, get the reading (taken from it), step
        state = rng.normal(0, 0.3, 4)
        inst.set(q_rud=state[0], q_fe=state[1], dq_rud=state[2], dq_fe=state[3])
        reading = core.make_step(k * H, state[:2], state[2:])
        assert_allclose(inst.get("q_meas_rud", "q_meas_fe", "dq_meas_rud", "dq_meas_fe", "gyro_bias_fe"),
                        np.r_[reading.q, reading.dq, reading.gyro_bias[1]], atol=1e-15)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    inst.slave.freeInstance()


def test_actuator_fmu_reproduces_the_core(harness):
    inst = harness["Actuator"].initialized("actuator", preset="cable_drive", friction_compensation=0.1)
    core = ActuatorCore(ActuatorSettings(preset="cable_drive", friction_compensation=0.1))
    for k in range(40):
        u, dq, read = [np.sin(0.3 * k), 2.0], [0.1 * np.cos(0.2 * k), -0.05], [0.1 * np.cos(0.2 * k - 0.3), -0.04]
        inst.set(tau_cmd_rud=u[0], tau_cmd_fe=u[1], dq_rud=dq[0], dq_fe=dq[1], dq_meas_rud=read[0],
                 dq_meas_fe=read[1])
        assert_allclose(inst.get("tau_exo_rud", "tau_exo_fe"), core.make_step(k * H, u, dq, read), atol=1e-15)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    inst.slave.freeInstance()


def test_estimator_fmu_reproduces_the_core(harness):
    inst = harness["StateEstimator"].initialized("estimator", resonators=3)
    core = WristStateEstimator(EstimatorSettings(resonators=3))
    rng = np.random.default_rng(2)
    for k in range(30):
        y, u = rng.normal(0, 0.1, 4), rng.normal(0, 0.5, 2)
        inst.set(q_meas_rud=y[0], q_meas_fe=y[1], dq_meas_rud=y[2], dq_meas_fe=y[3], tau_cmd_rud=u[0],
                 tau_cmd_fe=u[1])
        est = core.make_step(k * H, y[:2], y[2:], u)
        assert_allclose(inst.get("q_est_rud", "q_est_fe", "dq_est_rud", "dq_est_fe", "tau_bias_est_fe",
                                 "tau_tremor_est_rud", "tau_tremor_est_std_fe", "nis"),
                        [*est.x, est.tau_bias[1], est.tau_tremor[0], est.tau_tremor_std[1], est.innovation.nis],
                        rtol=1e-12, atol=1e-15)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    inst.slave.freeInstance()


def test_bad_parameters_are_fmi2_errors_naming_the_field(harness):
    logs = harness["Actuator"].initialization_error_logs(preset="cable_drive", bandwidth=3.0)
    assert any(status == FMI2_ERROR and "bandwidth is set to 3.0 but preset 'cable_drive'" in message
               for status, message in logs)
    logs = harness["StateEstimator"].initialization_error_logs(resonators=99)
    assert any("resonators must be an integer in [0, 32]" in message for _, message in logs)


def test_measured_loop_orders_the_estimator_first_and_feeds_it_the_last_command(tmp_path):
    from orchestrator.master import gauss_seidel_order
    from orchestrator.recorder import load_run
    from tremorsim.run import run_scenario
    from tremorsim.run import load_scenario

    scenario = load_scenario("measured_posture_tremor_mpc")
    order = gauss_seidel_order(scenario)
    assert order.index("sensors") < order.index("estimator") < order.index("controller") \
        < order.index("actuator") < order.index("plant")
    run_scenario("measured_posture_tremor_mpc", tmp_path, progress=False, stop_time=0.5)
    run = load_run(tmp_path)
    # the estimate follows the plant within about an encoder count
    for axis in ("rud", "fe"):
        error = run[f"estimator.q_est_{axis}"][20:] - run[f"plant.q_{axis}"][20:]
        assert np.sqrt(np.mean(error ** 2)) < 5e-4


@pytest.mark.slow
def test_a_light_hand_tracks_under_tremor_with_the_low_passed_estimate_and_runs_away_without(tmp_path):
    """Thesis Fig. 3.14b in the measured loop: the p5_female hand (0.42 times the mannequin's
    inertia) under MPC and estimator with the mannequin model, S5's tremor replayed, the
    corpus network forecasting the estimate, ideal actuator, 3 s. The estimate's fast moves
    carry 1 / 0.42 - 1 = 1.4 times the command's own effect back into the forecast: without
    the low-pass the loop ran away (measured over 1-3 s: FE RMS 28 deg at 20 s runs, 1.1 deg
    within the first second); with it it tracks within 0.05 deg. The forecast guard, which
    would catch the runaway by handing the controller the hold, is off in the unfiltered run:
    the low-pass alone must hold the loop."""
    from orchestrator.recorder import load_run
    from tremorsim.demo import replay_overrides, tremor_record
    from tremorsim.measured_loop import actuator_overrides
    from tremorsim.run import run_scenario

    record, _ = tremor_record(tmp_path, "S5", None, lambda *_: None)
    overrides = {"plant.hand_preset": "p5_female", "controller.nominal_preset": "mannequin",
                 "predictor.backend": "nn", "predictor.model_file": "inloop_corpus_mlp",
                 **replay_overrides(record), **actuator_overrides("ideal")}

    def fe_rms(extra, folder):
        run_scenario("measured_tracking_tremor_mpc_bmflc", tmp_path / folder, progress=False, stop_time=3.0,
                     overrides={**overrides, **extra})
        run = load_run(tmp_path / folder)
        after = run.time >= 1.0
        return np.degrees(np.sqrt(np.mean((run["reference.ref_q_fe"] - run["plant.q_fe"])[after] ** 2)))

    assert fe_rms({}, "low_passed") < 0.05
    assert fe_rms({"estimator.tremor_lowpass": 0.0, "predictor.tremor_delay": 0.005,
                   "predictor.guard_frequency": 0.0}, "unfiltered") > 1.0


@pytest.mark.slow
def test_the_drives_friction_compensation_removes_most_of_what_the_friction_costs(tmp_path):
    """The direct drive's 0.02 N.m Coulomb friction, measured loop, mannequin, no tremor,
    5 s: the reference is the same drive without Coulomb friction. Compensating 80 % of it
    from the estimated rate (the shipped scenarios) must remove at least half of what the
    friction costs on each axis (measured at 20 s: RUD 0.056 deg uncompensated, 0.024 compensated,
    0.018 without friction)."""
    from orchestrator.recorder import load_run
    from tremorsim.measured_loop import actuator_overrides
    from tremorsim.run import run_scenario

    custom = actuator_overrides("custom", 50.0)   # the direct drive's fields, as a custom drive

    def rms(extra, folder):
        run_scenario("measured_mpc_tracking", tmp_path / folder, progress=False, stop_time=5.0,
                     overrides={"plant.hand_preset": "mannequin", "controller.nominal_preset": "mannequin",
                                **custom, **extra})
        run = load_run(tmp_path / folder)
        after = run.time >= 1.0
        return np.array([np.sqrt(np.mean((run[f"reference.ref_q_{a}"] - run[f"plant.q_{a}"])[after] ** 2))
                         for a in ("rud", "fe")])

    friction_free = rms({"actuator.coulomb_friction": 0.0, "actuator.friction_compensation": 0.0}, "friction_free")
    uncompensated = rms({"actuator.friction_compensation": 0.0}, "uncompensated")
    compensated = rms({}, "compensated")
    assert np.all(uncompensated > 1.5 * friction_free)
    assert np.all(compensated - friction_free < 0.5 * (uncompensated - friction_free))


@pytest.mark.slow
def test_the_heavy_hand_runs_away_through_the_forecast_unless_the_guard_hands_over_the_hold(tmp_path):
    """Measured loop, the mannequin model, the synthetic Parkinsonian tremor (both axes),
    MPC + BMFLC, direct drive, 6 s. The p95_male hand (2.3 times the model's inertia) makes
    the tremor estimate carry 1 - 1 / 2.3 = 0.56 of the command's own effect, which BMFLC
    forecasts with a gain of 3-5 above its band: without the forecast guard the loop runs
    away (measured at 10 s: tracking RMS 35.7 / 69.4 deg, ringing at 10-11 Hz); with it both
    axes switch to the hold within 3 s and the hand tracks (0.55 / 0.30 deg at 10 s). The
    light p5_female hand (0.42 times) stays bounded and never trips the guard."""
    from orchestrator.recorder import load_run
    from tremorsim.run import run_scenario

    def run(hand, folder, extra=None):
        run_scenario("measured_tracking_tremor_mpc_bmflc", tmp_path / folder, progress=False, stop_time=6.0,
                     overrides={"plant.hand_preset": hand, "controller.nominal_preset": "mannequin", **(extra or {})})
        record = load_run(tmp_path / folder)
        after = record.time >= 1.0
        rms = [np.degrees(np.sqrt(np.mean((record[f"reference.ref_q_{a}"] - record[f"plant.q_{a}"])[after] ** 2)))
               for a in ("rud", "fe")]
        tripped = [record.time[record[f"predictor.guard_tripped_{a}"] > 0.5] for a in ("rud", "fe")]
        return np.array(rms), [t[0] if len(t) else None for t in tripped]

    unguarded, _ = run("p95_male", "p95_unguarded", {"predictor.guard_frequency": 0.0})
    assert unguarded.max() > 10.0
    guarded, tripped = run("p95_male", "p95_guarded")
    assert guarded.max() < 1.0
    assert all(t is not None and t < 3.0 for t in tripped)
    light, tripped = run("p5_female", "p5_guarded")
    assert light.max() < 0.5
    assert tripped == [None, None]
