"""The reduced 2-DOF dynamics of forearm, wrist and TAWE (thesis eq. 3.2-3.5), in numpy.

Open-tree coordinates ``theta = [q_rud, q_fe, w1..w6]``; the loop closure
``J_q q' + J_w w' = 0`` (``wrist_model.tawe.closure_jacobian``: analytic Jacobians of the
closure frame's velocity and angular velocity) leaves the wrist angles q independent:

    theta' = J_c q',  J_c = [I; -J_w^-1 J_q],   theta'' = J_c q'' + b,   b = [0; -J_w^-1 (dJ/dt) theta']

and projecting the open-tree dynamics ``M theta'' + c = Q + J^T lambda`` with ``J_c^T``:

    (J_c^T M J_c) q'' = J_c^T (Q - c - M b)

Q holds gravity, damping (the wrist's on its Euler rates, ``D(q)`` of
``wrist_model.wrist_kinematics``, the exo joints' on theirs), the wrist torques (tremor,
user: body torques on the hand, ``B(q) tau``) and the actuator torques about w1, w2. The open tree's mass matrix is analytic; in its velocity terms and in the closure's
dJ/dt theta' only the Jacobians' time derivatives are central differences of analytic
Jacobians along the motion (errors far below 1e-6 relative). This is the model a TAWE-aware controller linearises.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wrist_model.hand import DEFAULT_GRAVITY, HandModel
from wrist_model.tawe import EXO_DAMPING, TAWE_JOINTS, closure_jacobian, exo_axes, exo_frames


def exo_bodies(w, lead: int) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """The TAWE links as bodies of an open tree whose coordinates are ``lead`` others
    followed by ``w1..w6``: (mass, inertia about the COM in F, J_v 3xn, J_omega 3xn, COM
    position), n = lead + 6."""
    frames = exo_frames(w)
    axes, origins = exo_axes(frames)
    bodies = []
    for k, (joint, (p, R)) in enumerate(zip(TAWE_JOINTS, frames)):
        com = p + R @ joint.com
        J_v, J_omega = np.zeros((3, lead + 6)), np.zeros((3, lead + 6))
        # a serial chain: every joint up to k moves link k
        J_v[:, lead:lead + k + 1] = np.cross(axes[:k + 1], com - origins[:k + 1]).T
        J_omega[:, lead:lead + k + 1] = axes[:k + 1].T
        bodies.append((joint.mass, R @ joint.inertia @ R.T, J_v, J_omega, com))
    return bodies


class OpenTree:
    """Lagrangian terms of an open tree of rigid bodies given by ``bodies(theta)``: a list
    of (mass, inertia about the COM in F, J_v, J_omega, COM position), the Jacobians 3xn
    in the tree's n coordinates. SI units; ``gravity`` (m/s^2, forearm frame) is an
    attribute of the subclass."""

    def bodies(self, theta) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        raise NotImplementedError

    def mass_matrix(self, theta, bodies=None) -> np.ndarray:
        """Open-tree mass matrix (nxn, kg*m^2); ``bodies``: ``self.bodies(theta)`` if known."""
        return sum(m * J_v.T @ J_v + J_omega.T @ inertia @ J_omega
                   for m, inertia, J_v, J_omega, _ in bodies or self.bodies(theta))

    def gravity_forces(self, theta, bodies=None) -> np.ndarray:
        """Generalized gravity forces of the open tree (N*m); ``bodies`` as in ``mass_matrix``."""
        g = np.asarray(self.gravity, dtype=float)
        return sum(J_v.T @ (m * g) for m, _, J_v, _, _ in bodies or self.bodies(theta))

    def coriolis(self, theta, dtheta, eps: float = 1e-6) -> np.ndarray:
        """Velocity terms c(theta, theta') (N*m): per body J_v^T m (dJ_v/dt theta')
        + J_omega^T (I (dJ_omega/dt theta') + omega x I omega), with dJ/dt theta' by a central
        difference along theta'."""
        theta, dtheta = np.asarray(theta, float), np.asarray(dtheta, float)
        now = self.bodies(theta)
        ahead, behind = self.bodies(theta + eps * dtheta), self.bodies(theta - eps * dtheta)
        c = np.zeros(len(theta))
        for (m, inertia, J_v, J_omega, _), a, b in zip(now, ahead, behind):
            linear = (a[2] - b[2]) @ dtheta / (2 * eps)
            angular = (a[3] - b[3]) @ dtheta / (2 * eps)
            omega = J_omega @ dtheta
            c += m * J_v.T @ linear + J_omega.T @ (inertia @ angular + np.cross(omega, inertia @ omega))
        return c


@dataclass(frozen=True)
class TaweReducedModel(OpenTree):
    """Forearm + wrist + TAWE dynamics in the wrist coordinates (SI units).

    Attributes:
        hand: the hand (its back-of-hand frame is where the linkage closes).
        gravity: in the forearm frame (m/s^2).
        wrist_damping: viscous damping of the RUD, FE and (split wrist) induced supination
            rates (N*m*s/rad).
        exo_damping: viscous damping of each exo joint (N*m*s/rad).
    """

    hand: HandModel
    gravity: tuple[float, float, float] = DEFAULT_GRAVITY
    wrist_damping: tuple[float, float, float] = (0.1, 0.1, 0.1)
    exo_damping: float = EXO_DAMPING

    # --- the open tree -------------------------------------------------------------------
    def bodies(self, theta) -> list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """Every body of the open tree ``theta = [q_rud, q_fe, w1..w6]`` as (mass, inertia
        about the COM in F, J_v 3x8, J_omega 3x8, COM position), the hand first."""
        theta = np.asarray(theta, dtype=float)
        q, w = theta[:2], theta[2:]
        J_omega_hand, J_v_hand = self.hand.jacobians(q)
        R_hand = self.hand.R_FE(q)
        return [(self.hand.mass, R_hand @ self.hand.inertia_E @ R_hand.T,
                 np.hstack([J_v_hand, np.zeros((3, 6))]), np.hstack([J_omega_hand, np.zeros((3, 6))]),
                 self.hand.p_W + self.hand.com_offset(q))] + exo_bodies(w, 2)

    # --- reduced dynamics ----------------------------------------------------------------
    def constraint_map(self, q, w) -> np.ndarray:
        """``J_c`` (8x2, rad/rad): open-tree rates per wrist rate on the closed loop."""
        J_q, J_w = closure_jacobian(self.hand, q, w)
        return np.vstack([np.eye(2), -np.linalg.solve(J_w, J_q)])

    def damping_matrix(self, q) -> np.ndarray:
        """Open-tree damping (8x8, N*m*s/rad): the wrist's ``D(q)``, the exo joints' own."""
        D = np.diag(np.concatenate([np.zeros(2), np.full(6, self.exo_damping)]))
        D[:2, :2] = self.hand.damping_matrix(q, self.wrist_damping)
        return D

    def configuration_terms(self, q, w) -> tuple[np.ndarray, ...]:
        """The reduced model's terms that depend on the configuration only, at a closed
        pose: ``(M_r 2x2 kg*m^2, gravity torque 2 N*m, D_r 2x2 N*m*s/rad, J_u^T 2x2, B_r 2x2)``,
        with ``M_r q'' = gravity - D_r q' - (velocity terms) + B_r tau_wrist + J_u^T u_exo``."""
        theta = np.concatenate([np.asarray(q, float), np.asarray(w, float)])
        bodies = self.bodies(theta)
        J_c = self.constraint_map(q, w)
        return (J_c.T @ self.mass_matrix(theta, bodies) @ J_c, J_c.T @ self.gravity_forces(theta, bodies),
                J_c.T @ self.damping_matrix(q) @ J_c, J_c[2:4, :].T, self.hand.input_map(q))

    def reduced(self, q, dq, w, tau_wrist=(0.0, 0.0), u_exo=(0.0, 0.0), eps: float = 1e-6):
        """(M_r 2x2, f_r 2, J_u^T 2x2) with M_r q'' = f_r + J_u^T u_exo; f_r includes
        gravity, damping, Coriolis and the wrist (body) torques ``tau_wrist`` (N*m)."""
        q, dq, w = np.asarray(q, float), np.asarray(dq, float), np.asarray(w, float)
        J_c = self.constraint_map(q, w)
        J_w = closure_jacobian(self.hand, q, w)[1]
        dw = J_c[2:] @ dq
        theta, dtheta = np.concatenate([q, w]), np.concatenate([dq, dw])
        # dJ/dt theta' along the motion, then b = theta'' - J_c q''
        plus = closure_jacobian(self.hand, q + eps * dq, w + eps * dw)
        minus = closure_jacobian(self.hand, q - eps * dq, w - eps * dw)
        J_dot_theta = ((np.hstack(plus) - np.hstack(minus)) / (2 * eps)) @ dtheta
        b = np.concatenate([np.zeros(2), -np.linalg.solve(J_w, J_dot_theta)])
        M = self.mass_matrix(theta)
        Q = self.gravity_forces(theta) - self.damping_matrix(q) @ dtheta
        Q[:2] += self.hand.input_map(q) @ np.asarray(tau_wrist, dtype=float)
        M_r = J_c.T @ M @ J_c
        f_r = J_c.T @ (Q - self.coriolis(theta, dtheta) - M @ b)
        J_uT = J_c[2:4, :].T  # the actuators act about w1, w2 (theta indices 2, 3)
        return M_r, f_r, J_uT

    def accelerations(self, q, dq, w, tau_wrist=(0.0, 0.0), u_exo=(0.0, 0.0)) -> np.ndarray:
        """Wrist accelerations q'' (rad/s^2)."""
        M_r, f_r, J_uT = self.reduced(q, dq, w, tau_wrist)
        return np.linalg.solve(M_r, f_r + J_uT @ np.asarray(u_exo, dtype=float))
