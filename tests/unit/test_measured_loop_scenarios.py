"""The measured-loop scenarios: how an ideal scenario is rewired, and that the shipped
``measured_*`` files are what the generator writes."""
import tomllib

import pytest

from tremorsim.measured_loop import (MEASURED_SCENARIOS, actuator_overrides, actuator_time_constant, load_definition,
                                     measured_definition, to_toml)
from tremorsim.catalog import SCENARIO_DIR


def pairs(definition):
    return {(c["from"], c["to"]) for c in definition["connections"]}


def test_the_controller_reads_the_estimator_and_the_plant_the_actuator():
    measured = measured_definition(load_definition("posture_tremor_mpc_bmflc"))
    links = pairs(measured)
    assert ("plant.*", "controller.*") not in links and ("controller.tau_exo_*", "plant.tau_exo_*") not in links
    assert {("estimator.q_est_fe", "controller.q_fe"), ("estimator.dq_est_rud", "controller.dq_rud"),
            ("estimator.tau_bias_est_fe", "controller.tau_bias_est_fe"),
            ("controller.tau_exo_*", "actuator.tau_cmd_*"), ("actuator.tau_exo_*", "plant.tau_exo_*"),
            ("controller.tau_exo_pred_*", "estimator.tau_cmd_*"), ("plant.*", "sensors.*"),
            ("estimator.dq_est_*", "actuator.dq_meas_*"),
            ("estimator.tau_tremor_est_*", "predictor.tau_tremor_obs_*")} <= links
    # nothing of the true tremor reaches the predictor any more
    assert not any(to.startswith("predictor.") and src.startswith("tremor.") for src, to in links)
    assert measured["fmus"]["controller"]["parameters"]["disturbance_compensation"] is True
    # the MPC predicts with the direct drive's nominal lag and dead time
    assert {k: measured["fmus"]["controller"]["parameters"][k] for k in
            ("actuator_model", "actuator_bandwidth", "actuator_dead_time")} == {
        "actuator_model": "lag", "actuator_bandwidth": 50.0, "actuator_dead_time": 0.001}
    assert measured["name"] == "measured_posture_tremor_mpc_bmflc"
    # the low-passed tremor estimate is 5 ms + the 16 Hz low-pass's 15.0 ms at 5 Hz old: 20 ms
    assert measured["fmus"]["estimator"]["parameters"]["tremor_lowpass"] == 16.0
    assert measured["fmus"]["predictor"]["parameters"]["tremor_delay"] == 0.02


def test_the_estimator_keeps_the_controllers_nominal_model_and_pd_stays_the_thesis_pd():
    robust = measured_definition(load_definition("robustness_p5_female"))
    # the MPC's actuator model is the estimator's too (it reads the torque that model expects)
    assert robust["fmus"]["estimator"]["parameters"] == {"nominal_preset": "mannequin",
                                                         "actuator_time_constant": 0.0,
                                                         "tremor_lowpass": 16.0}
    pd = measured_definition(load_definition("posture_tremor_pd"))
    assert "disturbance_compensation" not in pd["fmus"]["controller"]["parameters"]
    assert "actuator_model" not in pd["fmus"]["controller"]["parameters"]
    # PD has no actuator model: its estimator models the direct drive as a first-order lag,
    # 1 / (2 pi 50 Hz) + 1 ms
    assert pd["fmus"]["estimator"]["parameters"]["actuator_time_constant"] == 0.004183
    tawe = measured_definition(load_definition("tawe_tracking"))
    assert tawe["fmus"]["estimator"]["parameters"].get("with_exoskeleton") is True


def test_the_oracle_still_reads_the_true_future():
    oracle = measured_definition(load_definition("posture_tremor_mpc_oracle"))
    assert ("tremor.tau_tremor_future_*", "predictor.tau_tremor_future_*") in pairs(oracle)


def test_a_scenario_without_plant_and_controller_is_refused():
    with pytest.raises(ValueError, match="WristPlant and an MPCController"):
        measured_definition({"name": "x", "fmus": {"a": {"fmu": "TremorSource"}}, "connections": []})


@pytest.mark.regression
@pytest.mark.parametrize("name", MEASURED_SCENARIOS)
def test_shipped_measured_scenarios_are_the_generators_output(name):
    """Regression (the shipped files are the generator's own output): regenerate them with
    ``python -m tremorsim.measured_loop``."""
    shipped = (SCENARIO_DIR / f"measured_{name}.toml").read_text()
    expected = measured_definition(load_definition(name))
    assert tomllib.loads(shipped) == tomllib.loads(to_toml(expected))


def test_actuator_overrides_give_the_estimator_the_drives_lag_and_the_drive_its_friction_compensation():
    from exo_hardware.actuator import ACTUATOR_PRESETS, PRESET_FIELDS
    import math

    bandwidth, dead_time = (dict(zip(PRESET_FIELDS, ACTUATOR_PRESETS["cable_drive"]))[k]
                            for k in ("bandwidth", "dead_time"))
    cable = actuator_overrides("cable_drive")
    assert cable["actuator.preset"] == "cable_drive"
    assert (cable["controller.actuator_model"], cable["controller.actuator_bandwidth"],
            cable["controller.actuator_dead_time"]) == ("lag", bandwidth, dead_time)
    assert cable["estimator.actuator_time_constant"] == 0.0   # it reads the MPC's model of the drive
    assert actuator_time_constant("cable_drive") == pytest.approx(1 / (2 * math.pi * bandwidth) + dead_time, abs=1e-6)
    assert actuator_overrides("ideal")["estimator.actuator_time_constant"] == 0.0
    assert actuator_overrides("ideal")["controller.actuator_model"] == "ideal"
    custom = actuator_overrides("custom", 5.0)
    assert custom["actuator.bandwidth"] == 5.0 and custom["actuator.preset"] == "custom"
    assert custom["controller.actuator_bandwidth"] == 5.0 and custom["controller.actuator_dead_time"] == 0.001
    # the drive compensates 80 % of its preset's Coulomb friction (a nominal value, 20 % low)
    coulomb = PRESET_FIELDS.index("coulomb_friction")
    assert cable["actuator.friction_compensation"] == pytest.approx(0.8 * ACTUATOR_PRESETS["cable_drive"][coulomb])
    assert custom["actuator.friction_compensation"] == pytest.approx(0.8 * ACTUATOR_PRESETS["direct_drive"][coulomb])
    assert actuator_overrides("ideal")["actuator.friction_compensation"] == 0.0
    assert measured_definition(load_definition("mpc_tracking"))["fmus"]["actuator"]["parameters"] == {
        "preset": "direct_drive", "friction_compensation": pytest.approx(0.016)}
    with pytest.raises(ValueError, match="actuator must be one of ideal, direct_drive"):
        actuator_overrides("hydraulic")
    # the loop before the MPC had an actuator model: the estimator models the drive
    ignoring = actuator_overrides("cable_drive", mpc_models_actuator=False)
    assert ignoring["controller.actuator_model"] == "ideal" and "controller.actuator_bandwidth" not in ignoring
    assert ignoring["estimator.actuator_time_constant"] == actuator_time_constant("cable_drive")
    assert actuator_overrides("custom", 5.0, mpc_models_actuator=False)["estimator.actuator_time_constant"] == \
        actuator_time_constant("direct_drive", 5.0)


def test_a_serial_controller_gets_a_serial_estimator():
    ideal = load_definition("posture_tremor_mpc")
    ideal["fmus"]["controller"]["parameters"]["nominal_wrist_kinematics"] = "serial"
    measured = measured_definition(ideal)
    assert measured["fmus"]["estimator"]["parameters"]["nominal_wrist_kinematics"] == "serial"
    assert "nominal_wrist_kinematics" not in measured_definition(load_definition("posture_tremor_mpc"))[
        "fmus"]["estimator"]["parameters"]     # the default: split, as the controller's


def test_an_override_of_the_controllers_model_reaches_the_estimator_that_feeds_it():
    from tremorsim.measured_loop import linked_overrides

    measured = load_definition("measured_posture_tremor_mpc")
    assert linked_overrides(measured, {"controller.nominal_wrist_kinematics": "serial", "seed": 3}) == {
        "controller.nominal_wrist_kinematics": "serial", "estimator.nominal_wrist_kinematics": "serial", "seed": 3}
    # the estimator's own value, when given, stays; other fields and the ideal loop are left alone
    both = {"controller.nominal_preset": "mannequin", "estimator.nominal_preset": "cad"}
    assert linked_overrides(measured, both) == both
    assert linked_overrides(measured, {"controller.horizon": 10}) == {"controller.horizon": 10}
    assert linked_overrides(load_definition("posture_tremor_mpc"), {"controller.nominal_preset": "cad"}) == {
        "controller.nominal_preset": "cad"}


def test_the_predictor_is_told_the_age_of_the_low_passed_estimate_and_follows_an_override_of_it():
    """The age is one sample plus the low-pass's group delay over the tremor band, to the
    nearest sample, here from scipy.signal's design and group delay (independent of ours)."""
    import numpy as np
    from scipy.signal import butter, group_delay

    from tremorsim.measured_loop import estimate_age, linked_overrides
    from tremorsim.run import load_scenario

    def expected(cutoff, f_low=2.0, f_high=8.0):
        if not cutoff:
            return 0.005
        delay = group_delay(butter(2, cutoff, fs=200.0), w=np.linspace(f_low, f_high, 61), fs=200.0)[1].mean()
        return 0.005 + round(delay) * 0.005

    assert estimate_age() == pytest.approx(expected(16.0)) == pytest.approx(0.02)
    for cutoff in (0.0, 10.0, 12.0, 30.0):
        assert estimate_age({"tremor_lowpass": cutoff}) == pytest.approx(expected(cutoff))
    assert estimate_age({"tremor_lowpass": 12.0, "tremor_f_low": 6.0, "tremor_f_high": 8.0}) == pytest.approx(
        expected(12.0, 6.0, 8.0))
    measured = load_definition("measured_posture_tremor_mpc_bmflc")
    assert linked_overrides(measured, {"estimator.tremor_lowpass": 12.0}) == {
        "estimator.tremor_lowpass": 12.0, "predictor.tremor_delay": pytest.approx(expected(12.0))}
    # the predictor's own value, when given, stays; without a predictor nothing is added
    both = {"estimator.tremor_lowpass": 0.0, "predictor.tremor_delay": 0.01}
    assert linked_overrides(measured, both) == both
    assert linked_overrides(load_definition("measured_mpc_tracking"), {"estimator.tremor_lowpass": 12.0}) == {
        "estimator.tremor_lowpass": 12.0}
    scenario = load_scenario("measured_posture_tremor_mpc_bmflc", {"estimator.tremor_lowpass": 12.0})
    predictor = next(i for i in scenario.instances if i.name == "predictor")
    assert predictor.parameters["tremor_delay"] == pytest.approx(expected(12.0)) and scenario.warnings == ()


def test_a_loaded_measured_scenario_has_one_nominal_model_and_warns_when_told_two():
    from tremorsim.run import load_scenario

    def estimator_and_warnings(overrides):
        scenario = load_scenario("measured_posture_tremor_mpc", overrides)
        return next(i for i in scenario.instances if i.name == "estimator").parameters, scenario.warnings

    parameters, warnings = estimator_and_warnings({"controller.nominal_wrist_kinematics": "serial"})
    assert parameters["nominal_wrist_kinematics"] == "serial" and warnings == ()
    _, warnings = estimator_and_warnings({"controller.nominal_wrist_kinematics": "serial",
                                          "estimator.nominal_wrist_kinematics": "split"})
    assert len(warnings) == 1 and "nominal_wrist_kinematics = 'split' / 'serial'" in warnings[0]


def test_with_a_user_the_controller_follows_the_estimated_voluntary_motion():
    measured = measured_definition(load_definition("tracking_user_intent"))
    links = pairs(measured)
    assert ("estimator.ref_*", "controller.ref_*") in links
    assert ("reference.*", "controller.*") not in links       # the generator reaches only the user
    assert ("reference.*", "user.*") in links
    assert "estimator.ref_q_fe" in measured["record"] and "reference.ref_q_fe" in measured["record"]
    # without a user the generator's reference stays the controller's
    assert ("reference.*", "controller.*") in pairs(measured_definition(load_definition("mpc_tracking")))


def test_robustness_refuses_an_actuator_in_the_ideal_loop(tmp_path):
    from tremorsim.studies import robustness_study

    with pytest.raises(ValueError, match="actuator applies to loop 'measured' only"):
        robustness_study(tmp_path, loop="ideal", actuator="ideal")
    assert not any(tmp_path.iterdir())                     # refused before anything was written
    with pytest.raises(ValueError, match="actuator must be one of"):
        robustness_study(tmp_path, loop="measured", actuator="hydraulic")
    assert not any(tmp_path.iterdir())
