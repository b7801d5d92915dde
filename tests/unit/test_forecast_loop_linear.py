"""The loop a wrong hand inertia closes through the tremor forecast, on a linear wrist where
it can be solved: the estimator core in closed loop against the eigenvalues of the same loop
assembled as one linear map, and the runaway threshold against its small-gain estimate.

The loop (README, measured loop): with a hand s times the model's inertia the command's
effect is 1 / s times the model's, so the estimator's unexplained torque carries about
(1 / s - 1) times the command (exactly so where the inertia dominates the wrist's
spring and damping); a controller that cancels g times the tremor estimate
(g: a forecast's gain, 1 for the hold) feeds it back. For s > 1 the feedback is positive:
it runs away once g |1 - 1 / s| |T_d| > 1, with T_d the tremor estimate's response to an
unexplained torque (close to 1 above the band, the filter tracking within a few samples),
at the frequency where the estimator's phase makes the loop's phase zero; the hold (g = 1)
stays below that for every heavier hand.
"""
import functools
import math

import numpy as np
import pytest
import scipy.linalg

from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from tests.unit.test_state_estimator import LinearWrist

H = 0.005
SETTINGS = EstimatorSettings(gyro_latency=0.0)   # the default bank (2-8 Hz), no low-pass


def truth(scale):
    """The plant, exactly discretised: the model's wrist with ``scale`` times its inertia
    (spring and damping as the model's)."""
    model = LinearWrist(inertia=2e-3 * scale)
    block = np.zeros((6, 6))
    block[:4, :4], block[:4, 4:] = model.A, model.B
    step = scipy.linalg.expm(block * H)
    return step[:4, :4], step[:4, 4:]


@functools.cache
def steady_filter():
    """The estimator's one-step map on the linear wrist: ``(Phi, command, K, tremor_rows,
    H)``, with the command's column of the prediction and the Kalman gain at its steady
    state (the covariance recursion, which does not depend on the data, run to convergence)."""
    est = WristStateEstimator(SETTINGS, model=LinearWrist())
    Phi, offset = est.transition(np.zeros(2))
    command = np.column_stack([est.transition(e)[1] - offset for e in np.eye(2)])
    kf = est.filter
    for _ in range(3000):
        kf.update(np.zeros(4), est.H, est.R)
        kf.predict(Phi, np.zeros(est.n), est.Q)
    K = kf.P @ est.H.T @ np.linalg.inv(est.H @ kf.P @ est.H.T + est.R)
    return Phi, command, K, est.tremor_rows, est.H


def loop_matrix(scale, gain):
    """The closed loop ``[x; z] -> [x; z]`` over one step: plant x, the estimate z after its
    update; command u = -gain * tau_tremor_est, applied over the step and told to the
    estimator at the next sample; readings y = x (noise-free, zero gyroscope bias)."""
    Phi, command, K, tremor_rows, H_meas = steady_filter()
    n = len(Phi)
    Ad, Bd = truth(scale)
    feedback = -gain * tremor_rows                            # u = feedback @ z
    I_KH = np.eye(n) - K @ H_meas
    M = np.zeros((4 + n, 4 + n))
    M[:4, :4], M[:4, 4:] = Ad, Bd @ feedback
    M[4:, :4] = K[:, :4] @ Ad
    M[4:, 4:] = I_KH @ (Phi + command @ feedback) + K[:, :4] @ Bd @ feedback
    return M


def dominant(scale, gain, above=0.0):
    """Modulus and frequency (Hz) of the loop's largest eigenvalue of a frequency over
    ``above`` Hz or more (5 Hz: the ringing mode, not the slow disturbances' walks near 1)."""
    ev = np.linalg.eigvals(loop_matrix(scale, gain))
    frequency = np.abs(np.angle(ev)) / (2 * math.pi * H)
    ev, frequency = ev[frequency >= above], frequency[frequency >= above]
    i = np.argmax(abs(ev))
    return abs(ev[i]), frequency[i]


def threshold(scale, low=1.0, high=10.0):
    """The gain at which the loop's spectral radius reaches 1 (bisection)."""
    for _ in range(30):
        middle = 0.5 * (low + high)
        low, high = (low, middle) if dominant(scale, middle)[0] > 1.0 else (middle, high)
    return high


def simulate(scale, gain, steps=2600, kick=2000):
    """The estimator core in that loop; a torque kick at ``kick`` once the filter has settled.
    Returns the plant's FE angle per step."""
    est = WristStateEstimator(SETTINGS, model=LinearWrist())
    Ad, Bd = truth(scale)
    x, u, angles = np.zeros(4), np.zeros(2), []
    for k in range(steps):
        estimate = est.make_step(k * H, x[:2], x[2:], u)
        u = -gain * estimate.tau_tremor
        if k == kick:
            u = u + np.array([0.0, 1e-3])
        x = Ad @ x + Bd @ u
        angles.append(x[1])
    return np.array(angles)


@pytest.mark.parametrize("scale", [1.5, 2.0, 4.0])
def test_the_heavy_hands_runaway_threshold_is_the_small_gain_estimate(scale):
    g_star = threshold(scale)
    small_gain = 1.0 / (1.0 - 1.0 / scale)                    # |T_d| = 1
    assert small_gain < g_star < 1.25 * small_gain
    assert 8.0 < dominant(scale, g_star)[1] < 13.0             # the measured runaway: 10.0-10.7 Hz
    assert dominant(scale, 1.0)[0] < 1.0                       # the hold: stable


def test_a_matched_hand_closes_no_loop_whatever_the_forecast_gain():
    assert dominant(1.0, 20.0)[0] < 1.0
    # what is left is the filter's own step (3rd order) against the exact plant
    assert dominant(1.0, 20.0)[0] == pytest.approx(dominant(1.0, 0.0)[0], abs=1e-6)
    assert dominant(2.0, 20.0)[0] > 5.0


@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_the_estimator_core_in_the_loop_grows_or_decays_as_the_linear_map_says(factor):
    scale = 2.0
    gain = factor * threshold(scale)
    # above 1 Hz: the modes the kick shows in the angle (the disturbances' walks near 1 barely move it)
    rho, frequency = dominant(scale, gain, above=1.0)
    angle = simulate(scale, gain)
    late = np.abs(angle[2300:2600])
    # the growth per step between the envelopes' peaks of two windows 200 steps apart
    growth = (late[200:].max() / late[:100].max()) ** (1.0 / 200)
    assert growth == pytest.approx(rho, abs=2e-3)
    assert (growth > 1.0) == (factor > 1.0)
    if factor > 1.0:   # the growing ringing: its frequency (a decay's spectrum is its envelope's)
        spectrum = np.abs(np.fft.rfft(angle[2200:2600] * np.hanning(400)))
        assert np.fft.rfftfreq(400, H)[spectrum.argmax()] == pytest.approx(frequency, abs=0.75)
