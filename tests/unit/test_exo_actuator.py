"""Unit tests of the actuator model against closed-form responses."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from exo_hardware.actuator import ACTUATOR_PRESETS, ActuatorCore, ActuatorSettings

H = 0.005
FREE = dict(preset="custom", dead_time=0.0, torque_max=1e3, torque_rate_max=1e9,
            coulomb_friction=0.0, viscous_friction=0.0)


def run(settings, commands, rates=None, read_rates=None):
    actuator = ActuatorCore(settings)
    rates = np.zeros((len(commands), 2)) if rates is None else rates
    read_rates = rates if read_rates is None else read_rates
    return np.array([actuator.make_step(k * H, u, dq, read) for k, (u, dq, read)
                     in enumerate(zip(commands, rates, read_rates))])


def test_ideal_actuator_applies_the_command():
    commands = np.random.default_rng(0).normal(0, 3, (50, 2))
    assert_allclose(run(ActuatorSettings(preset="ideal"), commands), commands, atol=0)


def test_first_order_lag_mean_over_each_step_is_the_analytic_one():
    f = 10.0
    T = 1 / (2 * math.pi * f)
    out = run(ActuatorSettings(bandwidth=f, **FREE), np.tile([1.0, -2.0], (40, 1)))
    k = np.arange(40)
    # y = 1 - exp(-t/T); its mean over [k h, (k+1) h]
    mean = 1 - T / H * np.exp(-k * H / T) * (1 - math.exp(-H / T))
    assert_allclose(out[:, 0], mean, atol=1e-12)
    assert_allclose(out[:, 1], -2 * mean, atol=1e-12)


def test_dead_time_shifts_the_response():
    s = ActuatorSettings(**{**FREE, "dead_time": 0.002, "bandwidth": 1e5, "substeps": 50})
    out = run(s, np.tile([1.0, 0.0], (4, 1)))
    # the command arrives 2 ms into the first 5 ms step: 3/5 of its mean, then all of it
    assert_allclose(out[:, 0], [0.6, 1.0, 1.0, 1.0], atol=2e-3)


def test_torque_rate_and_torque_saturation():
    s = ActuatorSettings(**{**FREE, "bandwidth": 1e5, "torque_rate_max": 100.0, "torque_max": 1.2})
    out = run(s, np.tile([5.0, -5.0], (4, 1)))
    # a ramp at 100 N.m/s reaches 1.2 N.m at 12 ms: means 0.25, 0.75, (2 ms * 1.1 + 3 ms * 1.2) / 5 ms, 1.2
    assert_allclose(out[:, 0], [0.25, 0.75, 1.16, 1.2], atol=1e-9)
    assert_allclose(out[:, 1], -out[:, 0], atol=1e-12)
    assert out[-1, 0] == pytest.approx(1.2, abs=1e-12)


def test_friction_opposes_the_joint_rate():
    s = ActuatorSettings(preset="cable_drive")
    coulomb, viscous = ACTUATOR_PRESETS["cable_drive"][4:]
    out = run(s, np.zeros((3, 2)), np.tile([1.0, -0.5], (3, 1)))
    assert_allclose(out[-1], [-(coulomb * math.tanh(100) + viscous), coulomb * math.tanh(50) + 0.5 * viscous],
                    rtol=1e-12)


def test_presets_fix_their_fields():
    problems = ActuatorSettings(preset="direct_drive", bandwidth=5.0).validate()
    assert len(problems) == 1 and problems[0].startswith("bandwidth is set to 5.0 but preset 'direct_drive'")
    assert ActuatorSettings(preset="custom", bandwidth=5.0).validate() == []
    with pytest.raises(SettingsError):
        ActuatorCore(ActuatorSettings(preset="hydraulic"))


def test_friction_compensation_cancels_the_friction_it_knows_through_the_lag():
    f, coulomb, nominal = 20.0, 0.05, 0.04
    T = 1 / (2 * math.pi * f)
    s = ActuatorSettings(**{**FREE, "bandwidth": f, "dead_time": 0.002, "coulomb_friction": coulomb},
                         friction_compensation=nominal)
    rates = np.tile([0.4, -0.2], (40, 1))          # the true joint rate: friction saturated
    read = np.tile([0.1, 0.0], (40, 1))            # the rate the drive reads: 0 on FE, no compensation
    out = run(s, np.zeros((40, 2)), rates, read)
    k = np.arange(40)
    # the compensation enters the lag at once (the drive computes it, no bus delay): a step
    # response, its mean over each step as in the lag's test, minus the full friction
    lag_mean = 1 - T / H * np.exp(-k * H / T) * (1 - math.exp(-H / T))
    expected_rud = nominal * math.tanh(0.1 / s.friction_compensation_velocity) * lag_mean - coulomb * math.tanh(40.0)
    assert_allclose(out[:, 0], expected_rud, atol=1e-12)
    assert_allclose(out[:, 1], coulomb * math.tanh(20.0), atol=1e-12)


def test_friction_compensation_is_off_by_default_and_not_with_the_ideal_drive():
    rates = np.tile([0.3, -0.3], (5, 1))
    s = ActuatorSettings(preset="direct_drive")
    assert_allclose(run(s, np.zeros((5, 2)), rates), run(s, np.zeros((5, 2)), rates, np.zeros((5, 2))), atol=0)
    problems = ActuatorSettings(preset="ideal", friction_compensation=0.01).validate()
    assert problems == ["friction_compensation must be 0 with preset 'ideal' (it has no friction), got 0.01"]
    assert len(ActuatorSettings(friction_compensation=-1.0, friction_compensation_velocity=0.0).validate()) == 2
