"""The user's voluntary motion separated from the tremor in the measured motion, and its
preview over the MPC horizon: the reference of a controller that follows the user's intent
(thesis future work 2c) instead of a generator's trajectory.

Per axis a linear Kalman filter reads the estimated angle and rate (``q_est``, ``dq_est`` of
``state_estimator.estimator``) as the sum of two motions:

* voluntary: ``[q_v, dq_v, ddq_v]``, a constant-acceleration model driven by white jerk of
  intensity ``jerk`` (rad/s^3/sqrt(Hz)): slow, smooth motion, followed without lag where it
  is a polynomial of degree two;
* tremor: a bank of lightly damped oscillators over the tremor band (the estimator's
  frequencies and damping), each two states ``(c, s)`` as in the estimator's torque bank,
  of stationary RMS ``tremor_std`` (rad) together; the tremor angle is the sum of the ``c``,
  its rate the sum of ``c' = -zeta w c - w s``.

Measurements ``y = [q_est, dq_est] = [q_v + sum c, dq_v + sum c'] + noise`` (``angle_std``,
``rate_std``). Both axes share the model, so one covariance recursion serves both. The
split is causal: about a third of a 5 Hz tremor stays in the voluntary part (see the tests).

The preview (the ``x_k^des`` rows a ``MpcCore`` takes) holds the voluntary angle at rest
over the horizon. A preview that ran ahead at the estimated rate (or acceleration) let the
MPC push the wrist along its own motion: nothing restored it, and the filter's lag acted as
negative damping (the wrist drifted tens of degrees off the user's intent). Held, the
controller is stiff against the tremor and yields to the user's torque as the voluntary
estimate follows the motion.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

VOLUNTARY = 3   # q_v, dq_v, ddq_v


@dataclass(frozen=True)
class VoluntaryMotion:
    """One step's decomposition per axis [RUD, FE]: the voluntary angle (rad), rate (rad/s)
    and acceleration (rad/s^2), and the tremor-band angle (rad) that was separated out."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tremor_q: np.ndarray


class VoluntaryMotionEstimator:
    """``make_step(q, dq)`` per sample (the state estimate of both axes), then ``preview``.

    Args:
        sample_time: s between samples.
        jerk: white-jerk intensity of the voluntary model (rad/s^3/sqrt(Hz)), > 0.
        tremor_std: RMS of the tremor-band motion (rad), > 0.
        frequencies: the tremor oscillators' frequencies (Hz); ``damping`` their damping ratio.
        angle_std, rate_std: noise of the angle (rad) and rate (rad/s) read, > 0.
    """

    def __init__(self, sample_time: float, jerk: float, tremor_std: float, frequencies, damping: float,
                 angle_std: float, rate_std: float):
        h = self.sample_time = float(sample_time)
        frequencies = np.atleast_1d(np.asarray(frequencies, dtype=float))
        n = VOLUNTARY + 2 * len(frequencies)
        Phi = np.eye(n)
        Phi[0, 1], Phi[0, 2], Phi[1, 2] = h, 0.5 * h * h, h
        Q = np.zeros((n, n))
        Q[:3, :3] = jerk ** 2 * np.array([[h ** 5 / 20, h ** 4 / 8, h ** 3 / 6],
                                          [h ** 4 / 8, h ** 3 / 3, h ** 2 / 2],
                                          [h ** 3 / 6, h ** 2 / 2, h]])
        self.H = np.zeros((2, n))
        self.H[0, 0] = self.H[1, 1] = 1.0
        P0 = np.zeros(n)
        P0[:3] = (1e-2, 1e-1, 1.0)       # around the first reading: rad, rad/s, rad/s^2
        variance = tremor_std ** 2 / max(len(frequencies), 1)
        for i, f in enumerate(frequencies):
            w = 2.0 * math.pi * f
            sigma = damping * w
            j = VOLUNTARY + 2 * i
            Phi[j:j + 2, j:j + 2] = math.exp(-sigma * h) * np.array(
                [[math.cos(w * h), -math.sin(w * h)], [math.sin(w * h), math.cos(w * h)]])
            Q[j, j] = Q[j + 1, j + 1] = 2.0 * sigma * variance * h
            P0[j:j + 2] = variance
            self.H[0, j] = 1.0
            self.H[1, j], self.H[1, j + 1] = -sigma, -w
        self.Phi, self.Q = Phi, Q
        self.R = np.diag([angle_std ** 2, rate_std ** 2])
        self.P = np.diag(P0)
        self.z: np.ndarray | None = None     # (n, 2): the columns are the axes

    def make_step(self, q, dq) -> VoluntaryMotion:
        """The decomposition after the readings ``q``, ``dq`` ([RUD, FE], rad and rad/s)."""
        y = np.vstack([np.asarray(q, dtype=float), np.asarray(dq, dtype=float)])   # (2 readings, 2 axes)
        if self.z is None:
            self.z = np.zeros((self.Phi.shape[0], 2))
            self.z[0], self.z[1] = y[0], y[1]
        else:
            self.z = self.Phi @ self.z
            P = self.Phi @ self.P @ self.Phi.T + self.Q
            self.P = 0.5 * (P + P.T)
        PHt = self.P @ self.H.T
        gain = PHt @ np.linalg.inv(self.H @ PHt + self.R)
        self.z = self.z + gain @ (y - self.H @ self.z)
        I_KH = np.eye(len(self.P)) - gain @ self.H
        P = I_KH @ self.P @ I_KH.T + gain @ self.R @ gain.T
        self.P = 0.5 * (P + P.T)
        z = self.z
        return VoluntaryMotion(z[0].copy(), z[1].copy(), z[2].copy(), self.H[0, VOLUNTARY:] @ z[VOLUNTARY:])

    def preview(self, steps: int) -> np.ndarray:
        """(steps, 4) rows ``[q_rud, q_fe, dq_rud, dq_fe]`` of the voluntary motion at
        t + k h, k = 1..steps, extrapolated at constant acceleration (zeros before the
        first step)."""
        if self.z is None:
            return np.zeros((steps, 4))
        return np.tile(np.concatenate([self.z[0], np.zeros(2)]), (steps, 1))
