"""The voluntary-motion separation against known answers: motion the model contains exactly
(a parabola) is followed without lag, a voluntary sine and a tremor sine are told apart
(within what a causal split can do: its measured leak is written beside the bound), and the
preview holds the voluntary angle."""
import math

import numpy as np
from numpy.testing import assert_allclose

from state_estimator.voluntary import VoluntaryMotionEstimator

H = 0.005


def separator(**overrides):
    options = dict(sample_time=H, jerk=1.0, tremor_std=0.01, frequencies=np.linspace(2.0, 8.0, 5),
                   damping=0.15, angle_std=1e-4, rate_std=1e-2)
    return VoluntaryMotionEstimator(**{**options, **overrides})


def test_a_parabola_is_followed_without_lag():
    # q = a + b t + c t^2 (per axis): the constant-acceleration model holds it exactly,
    # so after the transient the voluntary estimate is the parabola itself
    est = separator()
    coefficients = np.array([[0.1, -0.2], [0.3, 0.05], [-0.4, 0.2]])
    for k in range(1200):
        t = k * H
        q = coefficients[0] + coefficients[1] * t + coefficients[2] * t * t
        dq = coefficients[1] + 2 * coefficients[2] * t
        motion = est.make_step(q, dq)
    assert_allclose(motion.q, q, atol=1e-9)
    assert_allclose(motion.dq, dq, atol=1e-8)
    assert_allclose(motion.ddq, 2 * coefficients[2], atol=1e-6)
    assert_allclose(motion.tremor_q, 0.0, atol=1e-9)


def test_voluntary_and_tremor_sines_are_told_apart():
    est = separator()
    voluntary, tremor, rows = [], [], []
    for k in range(4000):
        t = k * H
        v = np.array([0.2 * math.sin(2 * math.pi * 0.3 * t), 0.3 * math.sin(2 * math.pi * 0.25 * t + 1.0)])
        dv = np.array([0.2 * 2 * math.pi * 0.3 * math.cos(2 * math.pi * 0.3 * t),
                       0.3 * 2 * math.pi * 0.25 * math.cos(2 * math.pi * 0.25 * t + 1.0)])
        w = 2 * math.pi * 5.0
        tr = 0.01 * math.sin(w * t) * np.ones(2)
        dtr = 0.01 * w * math.cos(w * t) * np.ones(2)
        motion = est.make_step(v + tr, dv + dtr)
        if t >= 2.0:
            voluntary.append(motion.q - v)
            tremor.append(motion.tremor_q - tr)
            rows.append(tr)
    voluntary_error = np.sqrt(np.mean(np.square(voluntary), axis=0))
    tremor_error = np.sqrt(np.mean(np.square(tremor), axis=0))
    tremor_rms = 0.01 / math.sqrt(2)
    # measured: 0.36 and 0.35 of the tremor's RMS (the causal split lets about a third of a
    # 5 Hz tremor through); taking the whole motion as voluntary would be off by all of it
    assert np.all(voluntary_error < 0.45 * tremor_rms), voluntary_error / tremor_rms
    assert np.all(tremor_error < 0.45 * tremor_rms), tremor_error / tremor_rms


def test_preview_holds_the_voluntary_angle():
    # a reference that ran ahead at the estimated rate would let the controller push the
    # wrist along its own motion (no restoring force, the filter's lag as negative damping)
    est = separator()
    assert_allclose(est.preview(3), np.zeros((3, 4)))
    est.make_step([0.1, 0.2], [0.5, -0.3])
    motion = est.make_step([0.1025, 0.1985], [0.5, -0.3])
    preview = est.preview(20)
    assert preview.shape == (20, 4)
    assert_allclose(preview[:, :2], np.tile(motion.q, (20, 1)), rtol=1e-15)
    assert_allclose(preview[:, 2:], 0.0)
