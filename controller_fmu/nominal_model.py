"""The controller's nominal forearm-wrist model: dynamics, analytical Jacobians, discretisation.

Independent of Exudyn and of the plant package (a controller must work against any plant
FMU, hardware included); the hand data come from ``wrist_model.HandModel``, so the presets,
frames and signs are the plant's. Thesis eq. 3.4/3.6 for the forearm model (J_u = I):

    M(q) q'' = -c(q, q') - D q' + tau_g(q) + u + tau_tremor,      x = [q_rud, q_fe, dq_rud, dq_fe]

with ``c`` the Coriolis/centripetal torque, ``D`` the wrist viscous damping and ``tau_g``
the gravity torque (the thesis's ``-h``).

Why the Jacobians are analytical and short: the distal frame is ``R_FW Rz(q_rud) Rx(q_fe)``
about one joint centre, so the body angular velocity in E is ``J(q_fe) q'`` with
``J = [[0, 1], [sin q_fe, 0], [cos q_fe, 0]]`` and the mass matrix is
``M(q_fe) = J^T K J``, ``K`` the inertia about the joint centre in E. M depends on q_fe only;
its first and second derivatives follow from ``J'`` and ``J''``, and gravity's from the
rotation derivatives ``Rz' = Rz [e_z]x``, ``Rx' = Rx [e_x]x``. The linearisation (eq.
3.7-3.10) uses ``d(M^-1 b)/dq_k = M^-1 (db/dq_k - dM/dq_k q'')``, which avoids the
symbolic inverse the thesis works around with eq. 3.11.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from controller_fmu.model import NominalModel
from wrist_model.hand import DEFAULT_GRAVITY, HandModel, hand_preset

class NominalWristModel(NominalModel):
    """Rigid-body forearm-wrist dynamics for the controller (SI units, axis order RUD, FE).

    Args:
        hand: hand mass properties and wrist placement (``wrist_model.hand_preset(...)``).
        damping: wrist viscous damping [RUD, FE] (N*m*s/rad).
        gravity: gravity in the forearm frame (m/s^2).
    """

    def __init__(self, hand: HandModel, damping=(0.1, 0.1), gravity=DEFAULT_GRAVITY):
        if hand.kinematics != "serial":
            raise ValueError(f"NominalWristModel is the serial wrist's model, got a {hand.kinematics!r} hand")
        self.hand = hand
        c = np.asarray(hand.com_E, dtype=float)
        # inertia about the joint centre, in E (parallel-axis theorem)
        self._K = hand.inertia_E + hand.mass * (c @ c * np.eye(3) - np.outer(c, c))
        self._com = tuple(float(v) for v in c)
        self._mg_W = tuple(float(v) for v in hand.mass * hand.R_FW.T @ np.asarray(gravity, dtype=float))
        self._D = np.diag(np.asarray(damping, dtype=float))

    # --- scalar building blocks (the per-step path: plain floats, no small arrays) -----
    def _mass_terms(self, q_fe: float):
        """``M`` entries and their q_fe derivatives: ``(m00, m01, m11, d00, d01, dd00, dd01)``
        (kg*m^2 per rad^0, ^1, ^2); ``m11`` is constant, so its derivatives vanish."""
        K = self._K
        s, c = math.sin(q_fe), math.cos(q_fe)
        s2, c2 = 2.0 * s * c, c * c - s * s  # sin, cos of 2 q_fe
        k11_minus_k22 = K[1, 1] - K[2, 2]
        m00 = K[1, 1] * s * s + 2.0 * K[1, 2] * s * c + K[2, 2] * c * c
        m01 = K[1, 0] * s + K[2, 0] * c
        d00 = k11_minus_k22 * s2 + 2.0 * K[1, 2] * c2
        d01 = K[1, 0] * c - K[2, 0] * s
        dd00 = 2.0 * k11_minus_k22 * c2 - 4.0 * K[1, 2] * s2
        dd01 = -m01
        return m00, m01, K[0, 0], d00, d01, dd00, dd01

    def _gravity_terms(self, q_rud: float, q_fe: float):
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
        m00, m01, m11 = self._mass_terms(float(q[1]))[:3]
        return np.array([[m00, m01], [m01, m11]])

    def gravity_torque(self, q) -> np.ndarray:
        """Joint torques that gravity exerts on the hand (N*m); holding needs the negative."""
        return np.array(self._gravity_terms(float(q[0]), float(q[1]))[:2])

    # --- dynamics and linearisation ----------------------------------------------------
    def _evaluate(self, x, u, tau_tremor, jacobians: bool):
        """``f`` (4,), or with ``jacobians`` the flat ``[A, B, E, K]`` of the linearisation
        (E = B: every torque acts at the wrist)."""
        q_rud, q_fe, dq1, dq2 = (float(v) for v in x)
        m00, m01, m11, d00, d01, dd00, dd01 = self._mass_terms(q_fe)
        t1, t2, j00, j01, j11 = self._gravity_terms(q_rud, q_fe)
        damp_rud, damp_fe = self._D[0, 0], self._D[1, 1]
        tau1 = float(u[0]) + float(tau_tremor[0])
        tau2 = float(u[1]) + float(tau_tremor[1])
        # c = M' q_fe' q' - 1/2 d(q'^T M q')/dq, with M = M(q_fe), M11 constant
        b1 = tau1 + t1 - (d00 * dq1 * dq2 + d01 * dq2 * dq2) - damp_rud * dq1
        b2 = tau2 + t2 + 0.5 * d00 * dq1 * dq1 - damp_fe * dq2
        det = m00 * m11 - m01 * m01
        i00, i01, i11 = m11 / det, -m01 / det, m00 / det
        acc1, acc2 = i00 * b1 + i01 * b2, i01 * b1 + i11 * b2
        if not jacobians:
            return np.array([dq1, dq2, acc1, acc2])
        # d b / d q_fe, including -dM/dq_fe q'' from d(M^-1)/dq_fe = -M^-1 M' M^-1
        bq1 = j01 - (dd00 * dq1 * dq2 + dd01 * dq2 * dq2) - (d00 * acc1 + d01 * acc2)
        bq2 = j11 + 0.5 * dd00 * dq1 * dq1 - d01 * acc1
        # d b / d q' = -(d c / d q' + D)
        bv11, bv12 = -d00 * dq2 - damp_rud, -(d00 * dq1 + 2.0 * d01 * dq2)
        bv21, bv22 = d00 * dq1, -damp_fe
        row2 = (i00 * j00 + i01 * j01, i00 * bq1 + i01 * bq2, i00 * bv11 + i01 * bv21, i00 * bv12 + i01 * bv22)
        row3 = (i01 * j00 + i11 * j01, i01 * bq1 + i11 * bq2, i01 * bv11 + i11 * bv21, i01 * bv12 + i11 * bv22)
        # K = f - A x - B tau: zero in the kinematic rows (A picks dq there)
        k2 = acc1 - (row2[0] * q_rud + row2[1] * q_fe + row2[2] * dq1 + row2[3] * dq2) - (i00 * tau1 + i01 * tau2)
        k3 = acc2 - (row3[0] * q_rud + row3[1] * q_fe + row3[2] * dq1 + row3[3] * dq2) - (i01 * tau1 + i11 * tau2)
        # one array of [A, B, E, K] (scalars into numpy once: this runs at every controller step)
        inverse = (0.0, 0.0, 0.0, 0.0, i00, i01, i01, i11)
        return np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, *row2, *row3,
                         *inverse, *inverse, 0.0, 0.0, k2, k3])


def nominal_model_from_settings(settings) -> NominalModel:
    """The nominal model of ``controller_fmu.settings.ControllerSettings``: the forearm
    model (serial: ``NominalWristModel``; split: ``SplitWristNominalModel``), or with
    ``with_exoskeleton`` the TAWE's (``controller_fmu.tawe_model``)."""
    kinematics = settings.nominal_wrist_kinematics
    if settings.with_exoskeleton:
        return _tabulated_model("tawe", settings.nominal_preset, kinematics, settings.nominal_mass_scale,
                                settings.wrist_damping, settings.gravity, settings.nominal_exo_damping)
    if kinematics == "split":
        return _tabulated_model("split", settings.nominal_preset, kinematics, settings.nominal_mass_scale,
                                settings.wrist_damping, settings.gravity, 0.0)
    hand = hand_preset(settings.nominal_preset, "serial").scaled(settings.nominal_mass_scale)
    return NominalWristModel(hand, settings.damping, settings.gravity)


@functools.lru_cache(maxsize=8)
def _tabulated_model(kind: str, preset: str, kinematics: str, mass_scale: float, damping, gravity,
                     exo_damping: float):
    """The tabulated models take up to 2 s to build; controllers of one process with the
    same nominal model share it (it is never modified after construction)."""
    hand = hand_preset(preset, kinematics).scaled(mass_scale)
    if kind == "tawe":
        from controller_fmu.tawe_model import TaweNominalModel

        return TaweNominalModel(hand, damping, gravity, exo_damping)
    from controller_fmu.tabulated_model import SplitWristNominalModel

    return SplitWristNominalModel(hand, damping, gravity)
