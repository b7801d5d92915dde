"""The controller's nominal forearm-wrist model: dynamics, analytical Jacobians, discretisation.

Independent of Exudyn and of the plant package (a controller must work against any plant
FMU, hardware included); the dynamics are the serial wrist's closed form of
``wrist_model.serial_dynamics`` on the hand data of ``wrist_model.HandModel``, so the presets,
frames and signs are the plant's. Thesis eq. 3.4/3.6 for the forearm model (J_u = I):

    M(q) q'' = -c(q, q') - D q' + tau_g(q) + u + tau_tremor,      x = [q_rud, q_fe, dq_rud, dq_fe]

with ``c`` the Coriolis/centripetal torque, ``D`` the wrist viscous damping and ``tau_g``
the gravity torque (the thesis's ``-h``). The Jacobians are analytical and short (M depends
on q_fe only, see ``wrist_model.serial_dynamics``). The linearisation (eq. 3.7-3.10) uses
``d(M^-1 b)/dq_k = M^-1 (db/dq_k - dM/dq_k q'')``, which avoids the symbolic inverse the
thesis works around with eq. 3.11.
"""
from __future__ import annotations

import functools

import numpy as np

from controller_fmu.model import NominalModel
from wrist_model.hand import hand_preset
from wrist_model.serial_dynamics import SerialWristDynamics

class NominalWristModel(SerialWristDynamics, NominalModel):
    """Rigid-body forearm-wrist dynamics for the controller (SI units, axis order RUD, FE).

    Args:
        hand: hand mass properties and wrist placement (``wrist_model.hand_preset(...)``).
        damping: wrist viscous damping [RUD, FE] (N*m*s/rad).
        gravity: gravity in the forearm frame (m/s^2).
    """

    # --- dynamics and linearisation ----------------------------------------------------
    def _evaluate(self, x, u, tau_tremor, jacobians: bool):
        """``f`` (4,), or with ``jacobians`` the flat ``[A, B, E, K]`` of the linearisation
        (E = B: every torque acts at the wrist)."""
        q_rud, q_fe, dq1, dq2 = (float(v) for v in x)
        tau1 = float(u[0]) + float(tau_tremor[0])
        tau2 = float(u[1]) + float(tau_tremor[1])
        acc1, acc2, mass, gravity, (i00, i01, i11) = self.solve(q_rud, q_fe, dq1, dq2, tau1, tau2)
        if not jacobians:
            return np.array([dq1, dq2, acc1, acc2])
        _, _, _, d00, d01, dd00, dd01 = mass
        _, _, j00, j01, j11 = gravity
        damp_rud, damp_fe = self.damping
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
                                settings.wrist_damping, settings.gravity, settings.nominal_exo_damping,
                                settings.kernels)
    if kinematics == "split":
        return _tabulated_model("split", settings.nominal_preset, kinematics, settings.nominal_mass_scale,
                                settings.wrist_damping, settings.gravity, 0.0, settings.kernels)
    hand = hand_preset(settings.nominal_preset, "serial").scaled(settings.nominal_mass_scale)
    return NominalWristModel(hand, settings.damping, settings.gravity)


@functools.lru_cache(maxsize=8)
def _tabulated_model(kind: str, preset: str, kinematics: str, mass_scale: float, damping, gravity,
                     exo_damping: float, kernels: str):
    """The tabulated models take up to 2 s to build; controllers of one process with the
    same nominal model share it (it is never modified after construction)."""
    hand = hand_preset(preset, kinematics).scaled(mass_scale)
    if kind == "tawe":
        from controller_fmu.tawe_model import TaweNominalModel

        return TaweNominalModel(hand, damping, gravity, exo_damping, kernels=kernels)
    from controller_fmu.tabulated_model import SplitWristNominalModel

    return SplitWristNominalModel(hand, damping, gravity, kernels=kernels)
