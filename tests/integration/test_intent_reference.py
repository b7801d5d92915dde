"""Integration tests of the intent admittance in the measured loop: the StateEstimator FMU's
``ref_*`` outputs against the core, the switch back to the voluntary-motion reference, and
the user-intent scenario against gravity support alone."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.contract import PREVIEW_STEPS
from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from tests.fmu_harness import FmuHarness
from tremorsim.measured_loop import INTENT_ESTIMATOR

H = 0.005


def test_estimator_fmu_gives_the_admittance_and_its_preview(project_fmu):
    settings = dict(INTENT_ESTIMATOR, resonators=3, intent_inertia=0.01, intent_gravity_share_fe=0.2)
    inst = FmuHarness(project_fmu("StateEstimator")).initialized("estimator", **settings)
    core = WristStateEstimator(EstimatorSettings(**settings))
    rng = np.random.default_rng(5)
    names = [f"ref_{quantity}_{axis}{suffix}" for suffix in ("", "[1]", f"[{PREVIEW_STEPS}]")
             for quantity in ("q", "dq") for axis in ("rud", "fe")]
    for k in range(30):
        y, u = rng.normal(0, 0.1, 4), rng.normal(0, 0.5, 2)
        inst.set(q_meas_rud=y[0], q_meas_fe=y[1], dq_meas_rud=y[2], dq_meas_fe=y[3], tau_cmd_rud=u[0],
                 tau_cmd_fe=u[1])
        est = core.make_step(k * H, y[:2], y[2:], u)
        preview = core.intent.preview(PREVIEW_STEPS)
        expected = []
        for row in (np.concatenate([est.intent.q, est.intent.dq]), preview[0], preview[-1]):
            expected += [row[0], row[1], row[2], row[3]]
        got = inst.get(*names)
        assert_allclose(got, expected, rtol=1e-12, atol=1e-15)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    # the admittance moved: its reference is not the held voluntary angle
    assert abs(est.intent.q[0] - est.voluntary.q[0]) > 1e-6
    inst.slave.freeInstance()


def test_the_switch_back_to_the_voluntary_reference_brings_its_estimator_settings():
    from tremorsim.run import load_scenario

    def estimator(overrides):
        scenario = load_scenario("measured_tracking_user_intent", overrides)
        return next(i for i in scenario.instances if i.name == "estimator").parameters

    assert {k: estimator({})[k] for k in INTENT_ESTIMATOR} == INTENT_ESTIMATOR
    voluntary = estimator({"estimator.intent_reference": "voluntary"})
    assert voluntary["intent_reference"] == "voluntary"
    assert voluntary["bias_walk"] == EstimatorSettings().bias_walk      # as before the admittance
    # a field set beside the switch is kept
    assert estimator({"estimator.intent_reference": "voluntary", "estimator.bias_walk": 0.2})["bias_walk"] == 0.2


@pytest.mark.slow
def test_the_admittance_meets_the_users_intent_better_than_gravity_support_alone(tmp_path):
    """measured_tracking_user_intent, 10 s, direct drive: tracking RMS against the user's
    intent (the generator's trajectory, which reaches only the user) after the first
    second. Measured: admittance 5.69 / 5.84 deg, gravity support alone (the controller's
    gains zero) 9.15 / 12.16 deg."""
    from orchestrator.recorder import load_run
    from tremorsim.measured_studies import measured_gravity_support
    from tremorsim.run import run_scenario

    def intent_rms(overrides, folder):
        run_scenario("measured_tracking_user_intent", tmp_path / folder, progress=False, stop_time=10.0,
                     overrides=overrides)
        run = load_run(tmp_path / folder)
        after = run.time >= 1.0
        return np.degrees([np.sqrt(np.mean((run[f"reference.ref_q_{a}"] - run[f"plant.q_{a}"])[after] ** 2))
                           for a in ("rud", "fe")])

    admittance = intent_rms({}, "admittance")
    gravity_support = intent_rms(measured_gravity_support(), "gravity_support")
    assert np.all(admittance < 0.8 * gravity_support), (admittance, gravity_support)
