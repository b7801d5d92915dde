"""Integration tests: the built UserIntent.fmu under FMPy."""
import math

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from tests.fmu_harness import FMI2_ERROR, FmuHarness

H = 0.005


@pytest.fixture(scope="module")
def user_fmu(project_fmu):
    return project_fmu("UserIntent")


@pytest.fixture(scope="module")
def user(user_fmu):
    return FmuHarness(user_fmu)


def test_fmpy_validate_reports_no_problem(user_fmu):
    assert validate_fmu(str(user_fmu)) == []


def test_each_torque_depends_on_its_axis_inputs(user):
    outputs = {u.variable.name: sorted(d.name for d in u.dependencies) for u in user.md.outputs}
    assert outputs == {"tau_user_rud": ["dq_rud", "q_rud", "ref_dq_rud", "ref_q_rud"],
                       "tau_user_fe": ["dq_fe", "q_fe", "ref_dq_fe", "ref_q_fe"]}


def test_pd_torque_of_eq_3_28_follows_the_inputs_set_at_the_same_time(user):
    inst = user.initialized("pd", kp=0.5, kd=0.05)
    inst.set(ref_q_rud=0.1, ref_q_fe=-0.2, ref_dq_fe=1.0, q_fe=0.1, dq_rud=0.4)
    expected = [0.5 * 0.1 - 0.05 * 0.4, 0.5 * (-0.2 - 0.1) + 0.05 * 1.0]
    assert_allclose(inst.get("tau_user_rud", "tau_user_fe"), expected, atol=1e-15)  # before doStep
    inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    inst.set(q_fe=0.3)  # at t = h: the torque follows at once, no doStep needed
    assert_allclose(inst.get("tau_user_fe"), [0.5 * (-0.2 - 0.3) + 0.05 * 1.0], atol=1e-15)
    inst.slave.freeInstance()


def test_next_step_timing_publishes_the_torque_one_step_later(user):
    inst = user.initialized("late", kp=0.5, kd=0.05, output_timing="next_step")
    assert inst.get("tau_user_fe") == [0.0]  # from the initial inputs (all zero)
    inst.set(ref_q_fe=-0.2, q_fe=0.1)
    assert inst.get("tau_user_fe") == [0.0]  # no feedthrough
    inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert_allclose(inst.get("tau_user_fe"), [0.5 * (-0.2 - 0.1)], atol=1e-15)
    inst.slave.freeInstance()


def test_bad_gain_and_non_finite_input_are_fmi2_errors(user):
    assert (FMI2_ERROR, "kd must be in [0, 10] N*m*s/rad, got -0.1") in user.initialization_error_logs(kd=-0.1)
    inst = user.initialized("nan")
    with pytest.raises(FMICallException):
        inst.set(q_fe=math.inf)
    assert (FMI2_ERROR, "q_fe must be a finite number (rad), got inf") in inst.logs
    inst.slave.freeInstance()


def test_reference_user_and_plant_fmus_hold_the_gravity_equilibrium(project_fmu, user):
    """ReferenceTrajectory (constant posture) -> UserIntent -> WristPlant in one process,
    Gauss-Seidel at 200 Hz: the mannequin hand settles where the user's PD balances
    gravity, kp (ref - q) = m g (L / 2) cos q (FE; RUD is horizontal, no gravity load)."""
    import numpy as np
    from scipy.optimize import brentq

    from wrist_model.hand import MANNEQUIN_DIMENSIONS, STANDARD_GRAVITY

    kp, ref_fe = 2.0, -0.2
    reference = FmuHarness(project_fmu("ReferenceTrajectory")).initialized("ref", mode="constant",
                            constant_fe=ref_fe)
    intent = user.initialized("user", kp=kp, kd=0.2)
    plant = FmuHarness(project_fmu("WristPlant")).initialized("plant", hand_preset="mannequin")
    state_names = ["q_rud", "q_fe", "dq_rud", "dq_fe"]
    for k in range(800):
        t = k * H
        intent.set(**dict(zip(["ref_q_rud", "ref_q_fe", "ref_dq_rud", "ref_dq_fe"],
                              reference.get("ref_q_rud", "ref_q_fe", "ref_dq_rud", "ref_dq_fe"))),
                   **dict(zip(state_names, plant.get(*state_names))))
        plant.set(**dict(zip(["tau_user_rud", "tau_user_fe"], intent.get("tau_user_rud", "tau_user_fe"))))
        intent.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        plant.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        reference.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
    half_length = MANNEQUIN_DIMENSIONS[0] * 1e-3 / 2
    equilibrium = brentq(lambda q: kp * (ref_fe - q) - 0.4 * STANDARD_GRAVITY * half_length * np.cos(q), -1.5, 0.5)
    q_rud, q_fe, dq_rud, dq_fe = plant.get(*state_names)
    assert_allclose([q_rud, q_fe], [0.0, equilibrium], atol=1e-4)
    assert abs(q_fe - ref_fe) > 0.05  # a weak PD: the hand sags below the reference
    for inst in (reference, intent, plant):
        inst.slave.freeInstance()
