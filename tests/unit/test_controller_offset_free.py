"""Offset-free control: with the slow disturbance in its model, a constant model error
leaves no steady tracking error of its own (at a steady state the model plus the
disturbance reproduces the plant). What remains for the MPC is the thesis cost's trade-off
between the torque weight R |u|^2 and the tracking error, present without any disturbance."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, make_controller
from controller_fmu.nominal_model import nominal_model_from_settings

H, N = 0.005, 20
TARGET = np.array([0.1, 0.3, 0.0, 0.0])
DISTURBANCE = np.array([0.4, -0.6])   # N*m at the wrist: a heavier hand, an attachment pulling


def steady_error(mode, compensate, bias):
    """The nominal model as the plant (RK4 on 1 ms), pushed by DISTURBANCE; the controller
    is given ``bias`` as its estimate. Returns the angle error after 2 s."""
    settings = ControllerSettings(mode=mode, time_budget=10.0, disturbance_compensation=compensate,
                                  pd_kp_rud=20.0, pd_kp_fe=20.0, pd_kd_rud=0.5, pd_kd_fe=0.5)
    controller = make_controller(settings)
    model = nominal_model_from_settings(settings)
    x = TARGET.copy()
    preview = np.tile(TARGET, (N, 1))
    for k in range(400):
        u = controller.make_step(k * 0.005, x, preview, bias=bias).u
        for _ in range(5):
            f = lambda xx: model.dynamics(xx, u, DISTURBANCE)
            k1 = f(x); k2 = f(x + 0.0005 * k1); k3 = f(x + 0.0005 * k2); k4 = f(x + 0.001 * k3)
            x = x + 0.001 / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:2] - TARGET[:2]


def test_pd_cancels_a_known_constant_disturbance_exactly():
    assert np.abs(steady_error("pd", False, DISTURBANCE)).max() > 1e-2   # the disturbance moves the hand
    assert_allclose(steady_error("pd", True, DISTURBANCE), 0.0, atol=1e-9)


def test_mpc_removes_the_offset_of_a_known_constant_disturbance():
    uncompensated = np.abs(steady_error("mpc", False, DISTURBANCE)).max()
    compensated = np.abs(steady_error("mpc", True, DISTURBANCE)).max()
    assert uncompensated > 1e-2 and compensated < 0.01 * uncompensated
    # the remainder is the R |u|^2 trade-off: of the order of the undisturbed steady error
    # (6e-5 rad here), which grows with the torque the disturbance asks for
    assert compensated < 2e-4


def test_compensation_off_ignores_the_estimate():
    assert_allclose(steady_error("mpc", False, DISTURBANCE), steady_error("mpc", False, np.zeros(2)), atol=0)


def test_non_finite_estimate_is_refused():
    controller = make_controller(ControllerSettings(time_budget=10.0, disturbance_compensation=True))
    with pytest.raises(ValueError, match="disturbance estimate"):
        controller.make_step(0.0, TARGET, np.tile(TARGET, (N, 1)), bias=[np.nan, 0.0])
