"""The MPC's actuator model (``actuator_model = "lag"``, controller_fmu/actuator_model.py):
its coefficients against scipy's discretisation of the lag and against the Actuator FMU's
own integration, the augmented model against scipy's discretisation of the linear wrist,
every QP backend on the same problem (the sparse ones on the augmented state, the condensed
one on the Toeplitz map), the settings' checks, and a closed loop on a plant with that lag."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.signal import cont2discrete

from controller_fmu import ControllerSettings, MpcCore
from controller_fmu.actuator_model import ActuatorLag
from controller_fmu.controller import predict_state, stage_tremor
from controller_fmu.qp import CvxpyQP, DaqpCondensedQP, PiqpSparseQP, QpSetup
from exo_hardware.actuator import ActuatorCore, ActuatorSettings

H = 0.005
LAG = {"actuator_model": "lag", "actuator_bandwidth": 20.0, "actuator_dead_time": 0.002}


def lag_and_mean_over(a, held, duration, T):
    """The lag's torque and the integral of it after ``duration`` s with input ``held``, from
    ``a`` (scipy: the lag with an integrator of its output, zero-order hold)."""
    F = np.array([[-1.0 / T, 0.0], [1.0, 0.0]])
    G = np.array([[1.0 / T], [0.0]])
    Ad, Bd, *_ = cont2discrete((F, G, np.eye(2), np.zeros((2, 1))), duration, method="zoh")
    return Ad @ np.array([a, 0.0]) + Bd[:, 0] * held


@pytest.mark.parametrize("bandwidth,dead_time", [(50.0, 0.001), (10.0, 0.003), (20.0, 0.0), (5.0, H)])
def test_the_lag_over_a_step_is_scipys_discretisation_of_its_two_parts(bandwidth, dead_time):
    """Over [t, t + d) the lag is driven by the previous command, then by the new one: the end
    value and the step's mean from scipy's zero-order hold of each part."""
    lag = ActuatorLag.from_data(bandwidth, dead_time, H)
    T = 1.0 / (2.0 * math.pi * bandwidth)
    rng = np.random.default_rng(1)
    for a, previous, command in rng.normal(0.0, 2.0, (20, 3)):
        first = lag_and_mean_over(a, previous, dead_time, T) if dead_time > 0 else np.array([a, 0.0])
        second = lag_and_mean_over(first[0], command, H - dead_time, T) if dead_time < H else np.array([first[0], 0.0])
        end, mean = lag.step([a], [previous], [command])
        assert_allclose(end, second[0], rtol=1e-12, atol=1e-12)
        assert_allclose(mean, (first[1] + second[1]) / H, rtol=1e-12, atol=1e-12)
    # a held command is reached without offset
    assert lag.decay + lag.from_previous + lag.from_command == pytest.approx(1.0)
    assert lag.mean_torque + lag.mean_previous + lag.mean_command == pytest.approx(1.0)


@pytest.mark.parametrize("bandwidth,dead_time", [(50.0, 0.001), (10.0, 0.003)])
def test_the_model_is_the_actuator_fmus_mean_torque(bandwidth, dead_time):
    """The Actuator core (sub-stepped, its own dead-time queue) without friction and
    saturation hands on the mean torques the controller's model predicts."""
    core = ActuatorCore(ActuatorSettings(preset="custom", bandwidth=bandwidth, dead_time=dead_time,
                                         coulomb_friction=0.0, viscous_friction=0.0, torque_max=1e3,
                                         torque_rate_max=1e9, sample_time=H))
    lag = ActuatorLag.from_data(bandwidth, dead_time, H)
    torque, previous = np.zeros(2), np.zeros(2)
    for k, command in enumerate(np.random.default_rng(2).normal(0.0, 3.0, (60, 2))):
        applied = core.make_step(k * H, command, (0.0, 0.0))
        torque, mean = lag.step(torque, previous, command)
        previous = command
        assert_allclose(applied, mean, rtol=0, atol=1e-12)
        assert_allclose(core.motor, torque, rtol=0, atol=1e-12)


def linear_wrist():
    """A linearised wrist (continuous): the nominal model at a posture, its F and G."""
    model = MpcCore(ControllerSettings(nominal_preset="mannequin")).model
    lin = model.linearize(np.array([0.1, -0.2, 0.3, -0.5]), np.array([0.2, -0.4]))
    return lin.A, lin.B


def test_the_augmented_model_is_scipys_wrist_driven_by_the_actuators_output():
    """``augment`` on scipy's zero-order hold of the linear wrist against that wrist stepped
    with the Actuator core's torques (which the plant holds over each step)."""
    F, G = linear_wrist()
    Ad, Bd, *_ = cont2discrete((F, G, np.eye(4), np.zeros((4, 2))), H, method="zoh")
    lag = ActuatorLag.from_data(20.0, 0.002, H)
    A_aug, B_aug = lag.augment(Ad, Bd)
    core = ActuatorCore(ActuatorSettings(preset="custom", bandwidth=20.0, dead_time=0.002, coulomb_friction=0.0,
                                         viscous_friction=0.0, torque_max=1e3, torque_rate_max=1e9))
    x, z = np.array([0.1, -0.2, 0.0, 0.3]), np.r_[0.1, -0.2, 0.0, 0.3, np.zeros(4)]
    for k, command in enumerate(np.random.default_rng(3).normal(0.0, 1.0, (40, 2))):
        x = Ad @ x + Bd @ core.make_step(k * H, command, (0.0, 0.0))
        z = A_aug @ z + B_aug @ command
        assert_allclose(z[:4], x, rtol=1e-10, atol=1e-12)
    # and the mean-torque hold against the continuous series connection (no dead time): scipy's
    # hold of lag -> wrist, where the wrist sees the torque's shape within the step, not its
    # mean: close, not equal
    T = 1.0 / (2.0 * math.pi * 20.0)
    Fs = np.block([[F, G], [np.zeros((2, 4)), -np.eye(2) / T]])
    Gs = np.vstack([np.zeros((4, 2)), np.eye(2) / T])
    As, Bs, *_ = cont2discrete((Fs, Gs, np.eye(6), np.zeros((6, 2))), H, method="zoh")
    A0, B0 = ActuatorLag.from_data(20.0, 0.0, H).augment(Ad, Bd)
    rng = np.random.default_rng(4)
    for _ in range(10):
        x0, a0, u = rng.normal(0.0, 1.0, 4), rng.normal(0.0, 1.0, 2), rng.normal(0.0, 1.0, 2)
        series = As @ np.r_[x0, a0] + Bs @ u
        held = A0 @ np.r_[x0, a0, 0.0, 0.0] + B0 @ u
        assert_allclose(held[4:6], series[4:], rtol=1e-12, atol=1e-12)   # the lag itself: exact
        # the wrist: within a few per cent of the step's change (measured: at most 3.1 %)
        assert np.abs(held[:4] - series[:4]).max() < 0.05 * np.abs(series[:4] - x0).max()


def test_the_toeplitz_map_and_free_response_are_the_lag_stepped():
    lag = ActuatorLag.from_data(10.0, 0.003, H)
    rng = np.random.default_rng(5)
    torque0, previous0, commands = rng.normal(size=2), rng.normal(size=2), rng.normal(size=(12, 2))
    torque, previous, means = torque0.copy(), previous0.copy(), []
    for u in commands:
        torque, mean = lag.step(torque, previous, u)
        previous = u
        means.append(mean)
    predicted = lag.free_response(torque0, previous0, 12) + lag.command_map(12) @ commands
    assert_allclose(predicted, means, rtol=0, atol=1e-12)


def qp_problem(settings, seed=0):
    rng = np.random.default_rng(seed)
    core = MpcCore(settings)
    N = settings.horizon
    x0 = np.array([0.05, -0.1, 0.3, -0.2])
    reference = np.zeros((N, 4))
    reference[:, 1] = 0.1
    tremor = rng.normal(0.0, 0.2, (N, 2))
    previous, torque = np.array([0.3, -0.5]), np.array([0.2, -0.1])
    lin = core.model.discretize(x0, previous, settings.sample_time, "euler")
    affine = lin.K + stage_tremor(tremor, settings.tremor_hold) @ lin.E.T
    return core, lin, x0, affine, reference, tremor, previous, torque


@pytest.mark.parametrize("overrides", [{}, {"rate_weight_rud": 1.0, "rate_weight_fe": 2.0},
                                       {"tremor_model": "bmflc_naive", "bmflc_components": 4},
                                       {"actuator_bandwidth": 50.0, "actuator_dead_time": 0.0}],
                         ids=["default", "input_rate", "bmflc", "no_dead_time"])
def test_every_backend_solves_the_same_qp_with_the_lag(overrides):
    """PIQP and cvxpy on the augmented state, DAQP (numpy, compiled, fused) on the condensed
    Toeplitz map: one optimum; its states are the wrist stepped with the lag's mean torques."""
    settings = ControllerSettings(nominal_preset="mannequin", time_budget=10.0, **{**LAG, **overrides})
    core, lin, x0, affine, reference, tremor, previous, torque = qp_problem(settings)
    setup = QpSetup.from_settings(settings)
    args = (lin.A, lin.B, x0, affine, reference, previous, torque)
    plans = {"piqp": PiqpSparseQP(setup).solve(*args), "cvxpy": CvxpyQP(setup, "CLARABEL").solve(*args),
             "daqp_numpy": DaqpCondensedQP(setup, "numpy").solve(*args),
             "daqp_c": DaqpCondensedQP(setup, "c").solve(*args)}
    fused = DaqpCondensedQP(setup, "c")
    assert fused.fuse(core.model, settings.sample_time, settings.tremor_hold, settings.plausible_state_box)
    plans["fused"] = fused.solve_from_state(x0, previous, reference, tremor, np.zeros(2), torque)
    unaware = {k: v for k, v in overrides.items() if not k.startswith("actuator_")}
    without = DaqpCondensedQP(QpSetup.from_settings(ControllerSettings(nominal_preset="mannequin", **unaware)),
                              "c").solve(*args)
    want = plans["piqp"]
    for name, plan in plans.items():
        assert_allclose(plan.u, want.u, rtol=0, atol=5e-6, err_msg=name)
        assert_allclose(plan.x, want.x, rtol=0, atol=5e-6, err_msg=name)
    assert np.abs(without.u[0] - want.u[0]).max() > 0.05   # the lag changes the plan
    lag = ActuatorLag.from_settings(settings)
    x, a, p = x0, torque, previous
    phi = plans["daqp_c"].phi
    for k in range(settings.horizon):
        a, mean = lag.step(a, p, plans["daqp_c"].u[k])
        p = plans["daqp_c"].u[k]
        tremor_torque = 0.0 if phi is None else setup.tremor_regressors[k] @ phi
        x = lin.A @ x + lin.B @ (mean + tremor_torque) + affine[k]
        assert_allclose(plans["daqp_c"].x[k], x, rtol=0, atol=1e-9)


def test_a_redone_step_restores_the_actuator_model():
    settings = ControllerSettings(nominal_preset="mannequin", **LAG)
    core, _, x0, _, reference, tremor, _, _ = qp_problem(settings)
    first = core.make_step(0.0, x0, reference, tremor)
    saved = core.checkpoint()
    second = core.make_step(H, x0, reference, tremor)
    core.restore(saved)
    again = core.make_step(H, x0, reference, tremor)
    assert_allclose(again.u, second.u, rtol=0, atol=1e-12)
    lag = ActuatorLag.from_settings(settings)
    torque, mean = lag.step(lag.step(np.zeros(2), np.zeros(2), first.u)[0], first.u, again.u)
    assert_allclose(core.actuator_torque, torque, rtol=0, atol=1e-12)
    assert_allclose(core.applied_torque, mean, rtol=0, atol=1e-12)
    ideal = MpcCore(ControllerSettings(nominal_preset="mannequin"))
    command = ideal.make_step(0.0, x0, reference, tremor).u
    assert_allclose(ideal.applied_torque, command, rtol=0, atol=0)   # no model: the command itself


def test_settings_check_the_actuator_model():
    problems = ControllerSettings(actuator_model="hydraulic", actuator_bandwidth=0.0).validate()
    assert any("actuator_model must be one of" in p for p in problems)
    assert any("actuator_bandwidth" in p for p in problems)
    problems = ControllerSettings(**{**LAG, "actuator_dead_time": 0.006}).validate()
    assert any("actuator_dead_time" in p and "at most one sample" in p for p in problems)
    assert any("needs mode = 'mpc'" in p for p in ControllerSettings(mode="pd", **LAG).validate())
    problems = ControllerSettings(actuator_bandwidth=20.0).validate()
    assert any("actuator_model = 'ideal' does not use it" in p for p in problems)
    assert ControllerSettings(**LAG).validate() == []


def closed_loop(settings, seconds=1.5):
    """Tracking RMS (rad) of the MPC on its nominal wrist behind the Actuator core of LAG's
    bandwidth and dead time (no friction, no saturation), a 5 Hz tremor forecast exactly."""
    core = MpcCore(settings)
    actuator = ActuatorCore(ActuatorSettings(preset="custom", bandwidth=LAG["actuator_bandwidth"],
                                             dead_time=LAG["actuator_dead_time"], coulomb_friction=0.0,
                                             viscous_friction=0.0, torque_max=1e3, torque_rate_max=1e9))
    N, x, errors = settings.horizon, np.zeros(4), []

    def reference(t):
        w = 2.0 * np.pi * np.array([1.0, 1.3])
        return np.concatenate([np.array([0.1, 0.2]) * np.sin(np.multiply.outer(t, w)),
                               np.array([0.1, 0.2]) * w * np.cos(np.multiply.outer(t, w))], axis=-1)

    def tremor(t):
        return 0.3 * np.sin(2.0 * np.pi * 5.0 * np.asarray(t))[..., None] * np.ones(2)

    for k in range(int(seconds / H)):
        t = k * H
        ahead = t + H * np.arange(1, N + 1)
        u = core.make_step(t, x, reference(ahead), tremor(ahead)).u
        x = predict_state(core.model, x, actuator.make_step(t, u, x[2:]), tremor(ahead[:2]), H, "zero_order",
                          now=tremor(t))
        if t >= 0.5:
            errors.append(x[:2] - reference(t + H)[:2])
    return np.sqrt(np.mean(np.square(errors), axis=0))


def test_an_mpc_that_knows_the_lag_tracks_better_on_a_plant_with_it():
    """Measured (1.5 s): RUD / FE 0.27 / 0.19 deg without the model, 0.05 / 0.03 with it."""
    knows = closed_loop(ControllerSettings(nominal_preset="mannequin", **LAG))
    ignores = closed_loop(ControllerSettings(nominal_preset="mannequin"))
    assert np.all(knows < 0.5 * ignores)
