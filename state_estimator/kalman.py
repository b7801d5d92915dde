"""The Kalman filter's two steps on a discrete linear(ised) model, with the innovation
statistics that check its consistency.

    z_{k+1} = Phi z_k + c_k + w_k,   w_k ~ N(0, Q)
    y_k     = H z_k + v_k,           v_k ~ N(0, R)

``predict`` propagates mean and covariance; ``update`` corrects them with a measurement
(Joseph form, symmetric and positive semi-definite under rounding, and right for any
gain, so that chosen states can be left out of an update) and returns the
innovation ``nu = y - H z^-``, its covariance ``S = H P^- H^T + R`` and the normalised
innovation squared ``nu^T S^-1 nu``, which is chi-square distributed with dim(y) degrees of
freedom when the model and its noises are right.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Innovation:
    """One measurement update's innovation ``nu`` (unit of y), its covariance ``S`` and
    the normalised innovation squared ``nis`` (dimensionless)."""

    nu: np.ndarray
    S: np.ndarray
    nis: float


class KalmanFilter:
    """Mean ``z`` and covariance ``P`` of the state; ``predict`` then ``update`` per sample."""

    def __init__(self, z0, P0):
        self.z = np.array(z0, dtype=float)
        self.P = np.array(P0, dtype=float)

    def predict(self, Phi: np.ndarray, offset, Q: np.ndarray) -> None:
        """``z <- Phi z + offset``, ``P <- Phi P Phi^T + Q``."""
        self.z = Phi @ self.z + offset
        P = Phi @ self.P @ Phi.T + Q
        self.P = 0.5 * (P + P.T)

    def update(self, y, H: np.ndarray, R: np.ndarray, frozen=()) -> Innovation:
        """Correct with measurement ``y``; returns its innovation statistics. ``frozen``:
        indices of states the update leaves as they are (their gain rows are zero; the
        Joseph form gives the covariance for that gain)."""
        nu = np.asarray(y, dtype=float) - H @ self.z
        PHt = self.P @ H.T
        S = H @ PHt + R
        S_inv = np.linalg.inv(S)
        gain = PHt @ S_inv
        if len(frozen):
            gain[frozen] = 0.0
        self.z = self.z + gain @ nu
        I_KH = np.eye(len(self.z)) - gain @ H
        P = I_KH @ self.P @ I_KH.T + gain @ R @ gain.T
        self.P = 0.5 * (P + P.T)
        return Innovation(nu, S, float(nu @ S_inv @ nu))
