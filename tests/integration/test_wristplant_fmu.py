"""Integration tests: the built WristPlant.fmu under FMPy."""
import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from plant_exudyn import PlantSettings, WristPlantSimulator
from tests.fmu_harness import FMI2_ERROR, rss_growth_over_cycles

H = 0.005
INPUTS = [f"tau_{c}_{a}" for c in ("exo", "tremor", "user") for a in ("rud", "fe")]
OUTPUTS = ["q_rud", "q_fe", "dq_rud", "dq_fe"]
EXO_OUTPUTS = [f"q_exo_{i}" for i in range(1, 7)]
CLOSURE_OUTPUT = "closure_residual"  # m or rad, with the exoskeleton


def torque_profile(n, seed=3):
    return np.random.default_rng(seed).uniform(-0.4, 0.4, size=(n, len(INPUTS)))


def run_fmu(inst, profile):
    states = []
    for k, row in enumerate(profile):
        inst.slave.setReal([inst.vr[n] for n in INPUTS], list(row))
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        states.append(inst.get(*OUTPUTS))
    return np.array(states)


def run_core(settings, profile):
    plant = WristPlantSimulator(settings)
    return np.array([plant.make_step(plant.time + H, row[0:2], row[2:4], row[4:6]) for row in profile])


def test_fmpy_validate_reports_no_problem(wristplant_fmu):
    assert validate_fmu(str(wristplant_fmu)) == []


def test_model_description_declares_units_and_no_feedthrough(wristplant):
    variables = {v.name: v for v in wristplant.md.modelVariables}
    assert variables["tau_exo_fe"].unit == "N.m"
    assert variables["q_fe"].unit == "rad"
    assert variables["dq_rud"].unit == "rad/s"
    assert variables["internal_step"].unit == "s"
    outputs = wristplant.md.outputs
    assert [u.variable.name for u in outputs] == OUTPUTS + ["q_sup"] + EXO_OUTPUTS + [CLOSURE_OUTPUT]
    assert all(u.dependencies == [] for u in outputs)  # state outputs: no direct feedthrough
    assert sorted(u.variable.name for u in wristplant.md.initialUnknowns) == sorted(
        OUTPUTS + ["q_sup"] + EXO_OUTPUTS + [CLOSURE_OUTPUT])


def test_fmu_reproduces_the_core_trajectory(wristplant):
    profile = torque_profile(400)
    inst = wristplant.initialized("replay", hand_preset="mannequin", q0_fe=0.3)
    fmu_states = run_fmu(inst, profile)
    core_states = run_core(PlantSettings(hand_preset="mannequin", q0_fe=0.3), profile)
    assert np.max(np.abs(fmu_states[:, :2] - core_states[:, :2])) < 1e-9
    assert_allclose(fmu_states[:, 2:], core_states[:, 2:], atol=1e-9)
    inst.slave.terminate()
    inst.slave.freeInstance()


def test_two_instances_in_one_process_are_independent(wristplant):
    profile_a, profile_b = torque_profile(200, seed=1), torque_profile(200, seed=2)
    a = wristplant.initialized("a", hand_preset="cad", q0_rud=0.2)
    b = wristplant.initialized("b", hand_preset="p95_male", q0_fe=-0.4, mass_scale=1.2)
    states_a, states_b = [], []
    for k in range(len(profile_a)):  # interleaved, as a master steps them
        states_a.append(run_fmu_step(a, profile_a[k], k))
        states_b.append(run_fmu_step(b, profile_b[k], k))
    assert_allclose(states_a, run_core(PlantSettings(hand_preset="cad", q0_rud=0.2), profile_a),
                    atol=1e-12)
    assert_allclose(states_b, run_core(PlantSettings(hand_preset="p95_male", q0_fe=-0.4, mass_scale=1.2),
                                       profile_b), atol=1e-12)
    for inst in (a, b):
        inst.slave.terminate()
        inst.slave.freeInstance()


def run_fmu_step(inst, row, k):
    inst.slave.setReal([inst.vr[n] for n in INPUTS], list(row))
    inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    return inst.get(*OUTPUTS)


def test_fifty_instantiate_free_cycles_do_not_grow_memory(wristplant):
    """RSS after 50 more cycles stays within 1 MiB. PythonFMU 0.7 itself keeps about 6 KiB
    per fmi2Instantiate (the re-executed script's class and the objects its class search
    leaks); the script is kept minimal for that reason (measured here: 0.62-0.66 MiB per 50
    cycles after 10 warm-up cycles, 3.3 MiB with the facade defined in the script)."""
    def cycle(i):
        inst = wristplant.initialized(f"cycle{i}", hand_preset="cad")
        for k in range(20):
            inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        inst.slave.terminate()
        inst.slave.freeInstance()

    growth = rss_growth_over_cycles(cycle)
    assert growth < 1024 * 1024, f"RSS grew by {growth / 1024:.0f} KiB over 50 cycles"


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_an_fmi2_error_naming_the_variable(wristplant, value):
    inst = wristplant.initialized("nan")
    with pytest.raises(FMICallException) as info:
        inst.set(tau_tremor_rud=value)
    assert info.value.status == FMI2_ERROR
    assert (FMI2_ERROR, f"tau_tremor_rud must be a finite number (N.m), got {value!r}") in inst.logs
    with pytest.raises(FMICallException) as info:  # and it refuses to go on
        inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert info.value.status == FMI2_ERROR
    inst.slave.freeInstance()


@pytest.mark.parametrize("parameters,message", [
    ({"mass_scale": -1.0}, "mass_scale must be in (0, 10] (-), got -1.0"),
    ({"internal_step": 0.01}, "internal_step must be in (0, 0.001] s, got 0.01"),
    ({"hand_preset": "robot"},
     "hand_preset must be one of 'cad', 'mannequin', 'p5_female', 'p95_male', got 'robot'"),
    ({"q0_fe": 1.5}, "q0_fe must be in [-1.39626, 1.39626] rad (inside the end stops), got 1.5"),
])
def test_bad_parameter_is_an_fmi2_error_at_initialization(wristplant, parameters, message):
    assert (FMI2_ERROR, message) in wristplant.initialization_error_logs(**parameters)


def test_any_communication_step_works_as_declared(wristplant):
    """canHandleVariableCommunicationStepSize="true": steps shorter than internal_step (one
    RK4 step each) and longer ones, mixed, give the core's result for the same steps."""
    from plant_exudyn import PlantSettings, WristPlantSimulator

    assert wristplant.md.coSimulation.canHandleVariableCommunicationStepSize
    inst = wristplant.initialized("variable", internal_step=0.001, q0_fe=0.3)
    core = WristPlantSimulator(PlantSettings(internal_step=0.001, q0_fe=0.3))
    t = 0.0
    for h in (0.0005, 0.005, 0.0002, 0.0123, 0.0005):
        inst.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        state = core.make_step(core.time + h, (0.0, 0.0))
        t += h
    assert_allclose(inst.get("q_rud", "q_fe", "dq_rud", "dq_fe"), state, rtol=0, atol=1e-12)
    inst.slave.freeInstance()


def test_host_survives_errors_and_new_instances_still_run(wristplant):
    broken = wristplant.instantiate("broken")
    broken.set(mass_scale=-5.0)
    broken.slave.setupExperiment(startTime=0.0)
    broken.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        broken.slave.exitInitializationMode()
    broken.slave.freeInstance()
    healthy = wristplant.initialized("healthy", hand_preset="mannequin")
    healthy.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert healthy.get("q_fe")[0] < 0.0  # the hand starts to fall towards flexion
    healthy.slave.freeInstance()


def test_runs_under_fmpy_simulate(wristplant_fmu):
    result = simulate_fmu(str(wristplant_fmu), stop_time=0.5, step_size=H, output_interval=H,
                          start_values={"hand_preset": "mannequin"})
    assert_allclose(result["time"][-1], 0.5)
    assert result["q_fe"][-1] < -0.1  # released hand falls into flexion under gravity


def test_fmu_with_the_exoskeleton_matches_the_core_and_outputs_the_linkage(wristplant):
    profile = torque_profile(100)
    inst = wristplant.initialized("tawe", with_exoskeleton=True, q0_fe=0.2)
    fmu_states = run_fmu(inst, profile)
    plant = WristPlantSimulator(PlantSettings(with_exoskeleton=True, q0_fe=0.2))
    core_states = np.array([plant.make_step(plant.time + H, row[0:2], row[2:4], row[4:6]) for row in profile])
    assert_allclose(fmu_states, core_states, rtol=0, atol=1e-12)
    assert_allclose(inst.get(*EXO_OUTPUTS), plant.exo_angles, rtol=0, atol=1e-12)
    assert np.max(np.abs(plant.exo_angles)) > 0.01
    assert_allclose(inst.get(CLOSURE_OUTPUT), [plant.closure_error()], rtol=0, atol=1e-15)
    assert 0.0 < plant.closure_error() < 1e-9
    inst.slave.freeInstance()
