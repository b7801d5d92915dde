"""The serial wrist's equations of motion in closed form, on plain floats: the per-step path
of the controller's nominal model and of the synthetic subjects' hand.

The distal frame is ``R_FW Rz(q_rud) Rx(q_fe)`` about one joint centre, so the body angular
velocity in E is ``J(q_fe) q'`` with ``J = [[0, 1], [sin q_fe, 0], [cos q_fe, 0]]`` and the
mass matrix is ``M(q_fe) = J^T K J``, ``K`` the inertia about the joint centre in E. M
depends on q_fe only; its first and second derivatives follow from ``J'`` and ``J''``, and
gravity's from the rotation derivatives ``Rz' = Rz [e_z]x``, ``Rx' = Rx [e_x]x``. With the
wrist's viscous damping ``D`` and joint torques ``tau``:

    M(q) q'' = tau - c(q, q') - D q' + tau_g(q),      c = M' q_fe' q' - 1/2 d(q'^T M q')/dq

``wrist_model.hand.HandModel.accelerations`` is the same physics for either wrist, in
matrix form (the tests hold the two against each other).
"""
from __future__ import annotations

import math

import numpy as np

from wrist_model.hand import DEFAULT_GRAVITY, WRIST_DAMPING, HandModel


class SerialWristDynamics:
    """Rigid-body forearm-wrist dynamics of a serial-wrist hand (SI units, axis order RUD, FE).

    Args:
        hand: hand mass properties and wrist placement (``hand_preset(name, "serial")``).
        damping: wrist viscous damping [RUD, FE] (N*m*s/rad).
        gravity: gravity in the forearm frame (m/s^2).
    """

    def __init__(self, hand: HandModel, damping=(WRIST_DAMPING, WRIST_DAMPING), gravity=DEFAULT_GRAVITY):
        if hand.kinematics != "serial":
            raise ValueError(f"{type(self).__name__} is the serial wrist's model, got a {hand.kinematics!r} hand")
        self.hand = hand
        c = np.asarray(hand.com_E, dtype=float)
        # plain floats: scalar arithmetic on numpy scalars costs ten times more per step
        self._K = tuple(tuple(float(v) for v in row) for row in hand.inertia_about_joint())
        self._com = tuple(float(v) for v in c)
        self._mg_W = tuple(float(v) for v in hand.mass * hand.R_FW.T @ np.asarray(gravity, dtype=float))
        self.damping = tuple(float(d) for d in damping)

    def mass_terms(self, q_fe: float):
        """``M`` entries and their q_fe derivatives: ``(m00, m01, m11, d00, d01, dd00, dd01)``
        (kg*m^2 per rad^0, ^1, ^2); ``m11`` is constant, so its derivatives vanish."""
        K = self._K
        s, c = math.sin(q_fe), math.cos(q_fe)
        s2, c2 = 2.0 * s * c, c * c - s * s  # sin, cos of 2 q_fe
        k11_minus_k22 = K[1][1] - K[2][2]
        m00 = K[1][1] * s * s + 2.0 * K[1][2] * s * c + K[2][2] * c * c
        m01 = K[1][0] * s + K[2][0] * c
        d00 = k11_minus_k22 * s2 + 2.0 * K[1][2] * c2
        d01 = K[1][0] * c - K[2][0] * s
        dd00 = 2.0 * k11_minus_k22 * c2 - 4.0 * K[1][2] * s2
        dd01 = -m01
        return m00, m01, K[0][0], d00, d01, dd00, dd01

    def gravity_terms(self, q_rud: float, q_fe: float):
        """Gravity torque and its Jacobian: ``(t_rud, t_fe, j_rud_rud, j_rud_fe, j_fe_fe)``
        (N*m, N*m/rad; the Jacobian is symmetric, a Hessian of the potential)."""
        gx, gy, gz = self._mg_W
        cz, sz, cx, sx = math.cos(q_rud), math.sin(q_rud), math.cos(q_fe), math.sin(q_fe)
        g0, g1, g2 = cz * gx + sz * gy, cz * gy - sz * gx, gz   # m*g in the RUD-rotated frame
        c0, c1, c2 = self._com
        v0, v1, v2 = c0, cx * c1 - sx * c2, sx * c1 + cx * c2   # COM in that frame
        return (g1 * v0 - g0 * v1, g2 * v1 - g1 * v2,
                -g0 * v0 - g1 * v1, g0 * v2, -g1 * v1 - g2 * v2)

    def mass_matrix(self, q) -> np.ndarray:
        """Joint-space mass matrix M(q) (kg*m^2)."""
        m00, m01, m11 = self.mass_terms(float(q[1]))[:3]
        return np.array([[m00, m01], [m01, m11]])

    def gravity_torque(self, q) -> np.ndarray:
        """Joint torques that gravity exerts on the hand (N*m); holding needs the negative."""
        return np.array(self.gravity_terms(float(q[0]), float(q[1]))[:2])

    def solve(self, q_rud: float, q_fe: float, dq_rud: float, dq_fe: float, tau_rud: float, tau_fe: float):
        """``(acc_rud, acc_fe, mass_terms, gravity_terms, (i00, i01, i11))``: the accelerations
        (rad/s^2) under joint torques ``tau`` (N*m), with the terms a linearisation reuses
        (``M^-1`` as its three distinct entries)."""
        mass = self.mass_terms(q_fe)
        gravity = self.gravity_terms(q_rud, q_fe)
        m00, m01, m11, d00, d01 = mass[:5]
        damp_rud, damp_fe = self.damping
        b1 = tau_rud + gravity[0] - (d00 * dq_rud * dq_fe + d01 * dq_fe * dq_fe) - damp_rud * dq_rud
        b2 = tau_fe + gravity[1] + 0.5 * d00 * dq_rud * dq_rud - damp_fe * dq_fe
        det = m00 * m11 - m01 * m01
        i00, i01, i11 = m11 / det, -m01 / det, m00 / det
        return i00 * b1 + i01 * b2, i01 * b1 + i11 * b2, mass, gravity, (i00, i01, i11)

    def rk4_step(self, x, tau, h: float) -> np.ndarray:
        """The state ``[q_rud, q_fe, dq_rud, dq_fe]`` after ``h`` s of one classical
        Runge-Kutta step, the joint torques ``tau`` (N*m) held over it."""
        tau_rud, tau_fe = float(tau[0]), float(tau[1])

        def rates(q1, q2, v1, v2):
            a1, a2 = self.solve(q1, q2, v1, v2, tau_rud, tau_fe)[:2]
            return v1, v2, a1, a2

        x0 = [float(v) for v in x]
        k1 = rates(*x0)
        k2 = rates(*[v + 0.5 * h * k for v, k in zip(x0, k1)])
        k3 = rates(*[v + 0.5 * h * k for v, k in zip(x0, k2)])
        k4 = rates(*[v + h * k for v, k in zip(x0, k3)])
        return np.array([v + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for v, a, b, c, d in zip(x0, k1, k2, k3, k4)])
