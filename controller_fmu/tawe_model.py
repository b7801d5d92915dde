"""The controller's TAWE model: forearm + wrist + TAWE reduced dynamics (thesis eq. 3.2-3.5)
fast enough for the MPC, whose successive linearisation needs the dynamics and their
Jacobians at every 5 ms step.

The exact reduced model (``wrist_model.tawe_dynamics``) costs about 4.5 ms per evaluation
(the linkage's kinematics, loop solves and finite-differenced Jacobian rates), and its
Jacobians would cost ten of those. But on the closed loop the exo angles are a function of
the wrist angles, ``w = w(q)`` (the assembly branch of the zero pose), so every term that
depends on the configuration is a smooth function of the two wrist angles alone:

    M_r(q) = J_c^T M J_c,   g_r(q) = J_c^T tau_g,   D_r(q) = J_c^T D J_c,   J_u^T(q),   B(q)

and, because the constraint forces do no work, the reduced system is Lagrangian in q with
kinetic energy ``1/2 q'^T M_r(q) q'``: ``controller_fmu.tabulated_model`` tabulates these
terms as Chebyshev series and takes the velocity terms from the Christoffel symbols of M_r.
u are the actuator torques at w1, w2, the tremor acts on the hand as body torques (``B``,
the identity on the serial wrist). The sixteen functions of q are sampled once at setup
(``TaweNominalModel(...)``, 1-2 s); the patches keep the linkage's nearby singularity
(beyond full extension) from slowing the convergence. Accuracy against the exact reduced
model: ``tests/unit/test_tawe_model.py``.
"""
from __future__ import annotations

import numpy as np

from controller_fmu.tabulated_model import PatchedSurface, TabulatedModel, pack_terms
from wrist_model.hand import DEFAULT_GRAVITY, HandModel
from wrist_model.tawe import EXO_DAMPING, assemble
from wrist_model.tawe_dynamics import TaweReducedModel

# deg: the table's patch edges along RUD and FE. The box covers the range of motion and
# most of the plant's default end stops (-50..30 deg, -80..80 deg; beyond 77 deg extension
# the angles are clamped). The FE patches shrink towards full extension, where the closure
# Jacobian's smallest singular value falls to 0.02 near slight radial deviation
# (`tremorsim tawe-map`) and the terms vary fastest. 7 x 7 nodes on each of the 15 patches
# (735 evaluations of the exact model at setup, 1-2 s) give accelerations within 3.5e-4
# relative of the exact reduced model over the range of motion (median 8e-7; 3.4e-5 where
# |q_fe| <= 1 rad): see tests/unit/test_tawe_model.py.
TABLE_EDGES_DEG = ((-52.0, -15.0, 10.0, 32.0), (-82.0, -20.0, 30.0, 55.0, 68.0, 77.0))
TABLE_POINTS = 7  # Chebyshev nodes per axis and patch


def closed_loop_terms(model: TaweReducedModel):
    """``f(q_rud, q_fe) -> (16,)``: M_r, g_r, D_r, J_u^T, B of ``model`` at the closed pose,
    in the table's order. Each pose is assembled from the nearest one assembled before (a
    Newton solve of a few iterations), the first by walking from the zero pose."""
    poses: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []   # (q, w, dw/dq)

    def terms(q_rud: float, q_fe: float) -> np.ndarray:
        q = np.array([q_rud, q_fe])
        if poses:
            q_near, w_near, G = poses[int(np.argmin(np.abs(np.array([p[0] for p in poses]) - q).max(axis=1)))]
            w = assemble(model.hand, q, w_near + G @ (q - q_near))
        else:
            w = assemble(model.hand, q)
        poses.append((q, w, model.constraint_map(q, w)[2:]))
        return pack_terms(*model.configuration_terms(q, w))

    return terms


class TaweNominalModel(TabulatedModel):
    """Forearm + wrist + TAWE for the controller (SI units, axis order RUD, FE): the
    commands are the actuator torques at w1 (``u[0]``) and w2 (``u[1]``), the tremor acts on
    the hand (body torques; at the wrist joints of the serial wrist).

    Args:
        hand: hand mass properties and wrist placement (the loop closes at its back).
        damping: wrist viscous damping of the RUD, FE and (split) induced supination rates (N*m*s/rad).
        gravity: gravity in the forearm frame (m/s^2).
        exo_damping: viscous damping of each TAWE joint (N*m*s/rad).
        points: Chebyshev nodes per axis and patch of the table.
        edges_deg: the patches' edges along RUD and FE (deg).
        kernels: the implementation of the dynamics and Jacobians (``TabulatedModel.use_kernels``).

    Attributes:
        exact: the exact reduced model the table samples (``wrist_model.tawe_dynamics``).
        table: the ``PatchedSurface`` of the sixteen configuration terms.
    """

    def __init__(self, hand: HandModel, damping=(0.1, 0.1, 0.1), gravity=DEFAULT_GRAVITY,
                 exo_damping: float = EXO_DAMPING, points: int = TABLE_POINTS,
                 edges_deg=TABLE_EDGES_DEG, kernels: str = "auto"):
        self.hand = hand
        self.exact = TaweReducedModel(hand, tuple(float(g) for g in gravity),
                                      tuple(float(d) for d in damping), float(exo_damping))
        edges = [np.radians(e) for e in edges_deg]
        self.table = PatchedSurface.interpolate(closed_loop_terms(self.exact), edges, points)
        self.use_kernels(kernels)
