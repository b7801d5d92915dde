"""What the MPC needs of a nominal model: the state and input sizes, the affine (linearised,
or discretised) model, and the base class of the nonlinear nominal models
(``controller_fmu.nominal_model.NominalWristModel``, ``controller_fmu.tawe_model.TaweNominalModel``)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

N_STATES = 4
N_INPUTS = 2
# added to h [A, B, E, K] for forward Euler: A_d = I + A h (eq. 3.9b)
_EULER_IDENTITY = np.concatenate([np.eye(N_STATES).ravel(), np.zeros(N_STATES * (2 * N_INPUTS + 1))])


@dataclass(frozen=True)
class AffineModel:
    """``x_{k+1} = A x_k + B u_k + E tau_tremor_k + K`` (discrete) or
    ``x' = A x + B u + E tau_tremor + K`` (continuous). B maps the commands (N*m), E the
    torques at the wrist joints (tremor); they are equal for the forearm model, where the
    commands act at the wrist, and differ with the TAWE, whose actuators drive w1, w2."""

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray
    K: np.ndarray


class NominalModel:
    """What the MPC needs of a model: continuous dynamics, their linearisation and its
    discretisation. A subclass provides ``_evaluate(x, u, tau_tremor, jacobians)``: ``f``
    (4,), or with ``jacobians`` the flat ``[A, B, E, K]`` (row-major) of the linearisation,
    and ``gravity_torque(q)``: the commands whose effect equals gravity's (N*m; holding
    needs the negative, PD mode's feed-forward)."""

    def dynamics(self, x, u, tau_tremor=(0.0, 0.0)) -> np.ndarray:
        """``f(x, u) = [q', q'']`` (eq. 3.6) for commands ``u`` and wrist torques ``tau_tremor`` (N*m)."""
        return self._evaluate(x, u, tau_tremor, jacobians=False)

    def linearize(self, x, u, tau_tremor=(0.0, 0.0)) -> AffineModel:
        """Continuous linearisation at ``(x, u)`` (eq. 3.7-3.10).

        Returns ``AffineModel(A=df/dx, B=df/du, E=df/dtau_tremor, K=f - A x - B u - E tau_tremor)``,
        so that ``x' ~ A x + B u + E tau_tremor + K`` near the point.
        """
        return _split(self._evaluate(x, u, tau_tremor, jacobians=True))

    def discretize(self, x, u, h: float, method: str = "euler") -> AffineModel:
        """Discrete affine model over one sample ``h`` (s), linearised at ``(x, u)``.

        ``euler``: eq. 3.9b, ``A = I + F h``, ``B = G h``, ``E = G_tremor h``,
        ``K = (f - F x - G u) h``.
        ``zoh``: exact zero-order hold of the linearised model (inputs and tremor held),
        from the matrix exponential of ``[[F, G, G_tremor, k], [0, 0, 0, 0]] h``.
        """
        terms = self._evaluate(x, u, (0.0, 0.0), jacobians=True)
        if method == "euler":
            return _split(terms * h + _EULER_IDENTITY)
        lin = _split(terms)
        if method == "zoh":
            from scipy.linalg import expm

            n, m = N_STATES, N_INPUTS
            block = np.zeros((n + 2 * m + 1, n + 2 * m + 1))
            block[:n, :n], block[:n, n:n + m], block[:n, n + m:n + 2 * m] = lin.A, lin.B, lin.E
            block[:n, -1] = lin.K
            phi = expm(block * h)
            return AffineModel(phi[:n, :n], phi[:n, n:n + m], phi[:n, n + m:n + 2 * m], phi[:n, -1])
        raise ValueError(f"discretisation must be one of 'euler', 'zoh', got {method!r}")

    def _evaluate(self, x, u, tau_tremor, jacobians: bool) -> np.ndarray:
        raise NotImplementedError


def _split(terms: np.ndarray) -> AffineModel:
    """``AffineModel`` views of the flat ``[A, B, E (row-major), K]`` of ``_evaluate``."""
    n, m = N_STATES, N_INPUTS
    b, e = n * n, n * (n + m)
    return AffineModel(terms[:b].reshape(n, n), terms[b:e].reshape(n, m), terms[e:e + n * m].reshape(n, m),
                       terms[e + n * m:])
