"""The TAWE exoskeleton: geometry, link bodies and loop closure with the hand (numpy).

Six revolute joints w1..w6 from the forearm to the back of the hand (reference document
section 2). Each row of the chain is a translation in the parent frame, then a rotation
about one axis of ``offset + w_i`` (this order closes the loop with the hand at the zero
pose to 9 um and 0.003 deg with the published numbers; the other order misses by 5 mm).
The offsets are the configuration at which the wrist is at zero, so w = 0 there.

Closure: the frame ``Attach * Trans(-5, -30, 1) mm`` coincides with the hand's back-of-hand
frame (``HandModel.dorsum_pose``) in position and orientation: 6 equations, so the 6 exo
angles follow from the 2 wrist angles. Actuators act about w1 (RUD-like) and w2 (FE-like).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wrist_model.hand import HandModel, rot_x, rot_y, rot_z

MM = 1e-3
AXIS_ROTATIONS = {"x": rot_x, "y": rot_y, "z": rot_z}
AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
EXO_DAMPING = 0.05  # N*m*s/rad at every exoskeleton joint


@dataclass(frozen=True)
class TaweJoint:
    """One exoskeleton joint and the link it carries (SI units, link frame = joint frame).

    Attributes:
        name: joint name (w1..w6); link: the body it moves.
        parent: index of the parent joint (-1: the forearm).
        offset: translation from the parent frame (m, in the parent frame).
        axis: ``x``, ``y`` or ``z`` of the joint frame; angle_offset (rad) at w = 0.
        mass (kg), com (m, link frame), inertia (kg*m^2 about the COM, link frame).
    """

    name: str
    link: str
    parent: int
    offset: np.ndarray
    axis: str
    angle_offset: float
    mass: float
    com: np.ndarray
    inertia: np.ndarray

    @property
    def R_offset(self) -> np.ndarray:
        return AXIS_ROTATIONS[self.axis](self.angle_offset)


def _inertia(mass: float, xx, xy, xz, yy, yz, zz) -> np.ndarray:
    return mass * np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def _joint(name, link, parent, offset_mm, axis, angle_offset, mass, com_mm, *inertia):
    return TaweJoint(name, link, parent, np.array(offset_mm, float) * MM, axis, angle_offset,
                     mass, np.array(com_mm, float) * MM, _inertia(mass, *inertia))


TAWE_JOINTS = (
    _joint("w1", "Pan", -1, (-68.6, 12, 21.5), "z", -0.3699, 0.092, (-3.08, -10.54, -1.87),
           2.267e-4, -1.115e-5, -3.116e-6, 1.831e-4, -9.881e-6, 2.478e-4),
    _joint("w2", "Link1", 0, (0, 0, 0), "x", 0.7732, 0.028, (20.42, 48.05, 0),
           1.490e-3, -1.936e-4, -2.869e-4, 1.114e-3, -6.778e-4, 5.672e-4),
    _joint("w3", "Link2", 1, (0, 120, 0), "x", -1.8355, 0.032, (34.56, 60, 0),
           2.169e-3, -1.516e-4, 3.318e-4, 1.860e-3, 8.138e-4, 4.813e-4),
    _joint("w4", "Link3", 2, (0, 120, 0), "x", 0.7874, 0.012, (9.06, 8.28, 0),
           5.682e-5, 2.011e-5, 9.749e-9, 1.630e-4, -2.356e-9, 1.776e-4),
    _joint("w5", "Link4", 3, (0, 30, 0), "y", 0.1527, 0.018, (1.72, -4.49, -10.65),
           1.602e-4, 4.302e-7, -4.109e-5, 1.493e-4, -2.381e-5, 1.656e-4),
    _joint("w6", "Attach", 4, (10, 0, -25), "z", 0.3268, 0.030, (-1.32, -18.35, -2.32),
           2.260e-4, 1.539e-5, 1.650e-12, 3.106e-4, -6.426e-12, 5.167e-4),
)
ATTACH_POINT = np.array([-5.0, -30.0, 1.0]) * MM  # closure point in the Attach frame


class ClosureError(ValueError):
    """The loop cannot close for the requested wrist angles."""


def exo_frames(w: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Origin (m) and rotation in the forearm frame of every link frame for angles ``w``."""
    frames = []
    for i, joint in enumerate(TAWE_JOINTS):
        p, R = (np.zeros(3), np.eye(3)) if joint.parent < 0 else frames[joint.parent]
        frames.append((p + R @ joint.offset, R @ joint.R_offset @ AXIS_ROTATIONS[joint.axis](w[i])))
    return frames


def closure_residual(hand: HandModel, q: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Position (m, 3) and orientation (rad, 3: rotation vector) error of the loop."""
    p_attach, R_attach = exo_frames(w)[-1]
    p_dorsum, R_dorsum = hand.dorsum_pose(q)
    R_error = R_dorsum.T @ R_attach
    rotation = 0.5 * np.array([R_error[2, 1] - R_error[1, 2], R_error[0, 2] - R_error[2, 0],
                               R_error[1, 0] - R_error[0, 1]])
    return np.concatenate([p_attach + R_attach @ ATTACH_POINT - p_dorsum, rotation])


def exo_axes(frames) -> tuple[np.ndarray, np.ndarray]:
    """World axes and origins (6x3 each, a row per exo joint) for the frames of ``exo_frames``."""
    return (np.array([R[:, AXIS_INDEX[j.axis]] for j, (_, R) in zip(TAWE_JOINTS, frames)]),
            np.array([p for p, _ in frames]))


def point_jacobian(axes, levers) -> np.ndarray:
    """(6xk): velocity (3 rows, m/s) and angular velocity (3 rows, rad/s) of a point per
    unit rate about each of k unit axes (rows of ``axes``, kx3), the point at ``levers``
    (kx3, or 3 for all) from a point on each axis."""
    return np.vstack([np.cross(axes, levers).T, axes.T])


def attach_jacobian(w) -> np.ndarray:
    """(6x6): velocity (3 rows, m/s) and angular velocity (3 rows, rad/s) in the forearm
    frame of the exo's closure point per unit joint rate ``w'``, analytic."""
    frames = exo_frames(w)
    p_attach, R_attach = frames[-1]
    axes, origins = exo_axes(frames)
    return point_jacobian(axes, p_attach + R_attach @ ATTACH_POINT - origins)


def closure_jacobian(hand: HandModel, q, w) -> tuple[np.ndarray, np.ndarray]:
    """(J_q 6x2, J_w 6x6), analytic: the closure frame's velocity (3 rows, m/s) and angular
    velocity (3 rows, rad/s) in the forearm frame, exo side minus hand side, per unit joint
    rate. The loop stays closed for ``J_q q' + J_w w' = 0``."""
    J_w = attach_jacobian(w)
    p_dorsum, _ = hand.dorsum_pose(q)
    J_q = -point_jacobian(hand.axes(q).T, p_dorsum - hand.p_W)
    return J_q, J_w


def consistent_rates(hand: HandModel, q, w, dq) -> np.ndarray:
    """Exoskeleton joint rates w' (rad/s) that keep the loop closed for wrist rates ``dq``."""
    J_q, J_w = closure_jacobian(hand, q, w)
    return -np.linalg.solve(J_w, J_q @ np.asarray(dq, dtype=float))


def assemble(hand: HandModel, q, w_guess=None, tolerance: float = 1e-13, steps: int = 20) -> np.ndarray:
    """Exoskeleton angles w (rad) that close the loop for wrist angles ``q`` (rad).

    Newton's method from ``w_guess`` (a nearby pose's angles on the same assembly branch,
    ideally moved by ``J_c``); without one, walking from the zero pose to ``q`` in ``steps``
    stages to stay on the assembly branch of the zero pose. Raises ClosureError when the
    loop does not close (residual above ``tolerance`` in m and rad).
    """
    q = np.asarray(q, dtype=float)
    w = np.zeros(6) if w_guess is None else np.array(w_guess, dtype=float)
    stages = [q] if w_guess is not None else [q * s / steps for s in range(1, steps + 1)]
    for q_stage in stages:
        w, residual = _newton(hand, q_stage, w, tolerance)
    if not np.all(np.isfinite(residual)) or np.max(np.abs(residual)) > tolerance:
        start = "" if w_guess is None else f" from the guess {np.asarray(w_guess).round(4).tolist()} rad"
        raise ClosureError(f"the TAWE loop does not close at q_rud = {q[0]:.4g} rad, q_fe = {q[1]:.4g} rad"
                           f"{start} (residual {np.max(np.abs(residual)):.2g}); choose wrist angles inside "
                           "the exoskeleton's workspace")
    return w


def _newton(hand: HandModel, q: np.ndarray, w: np.ndarray, tolerance: float,
            iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """(w, residual) after Newton's method on the closure with the analytic ``J_w``, its
    rotation rows in the back-of-hand frame as ``closure_residual``'s orientation error is
    (exact at convergence, so the iteration converges fast)."""
    R_dorsum = hand.dorsum_pose(q)[1]
    for _ in range(iterations):
        r = closure_residual(hand, q, w)
        if not np.all(np.isfinite(r)) or np.max(np.abs(r)) <= tolerance:
            break
        J_w = closure_jacobian(hand, q, w)[1]
        w = w - np.linalg.lstsq(np.vstack([J_w[:3], R_dorsum.T @ J_w[3:]]), r, rcond=None)[0]
    else:
        r = closure_residual(hand, q, w)
    return w, r


def singularity_map(hand: HandModel, rud: np.ndarray, fe: np.ndarray) -> np.ndarray:
    """Smallest singular value of the closure Jacobian with respect to w (m or rad per rad)
    over the grid ``rud x fe`` (rad): where it nears zero the linkage is singular and the
    exo angles stop following the wrist. Rows follow ``rud``, columns ``fe``."""
    sigma = np.empty((len(rud), len(fe)))
    for i, q_rud in enumerate(rud):
        w = assemble(hand, (q_rud, fe[0]))
        for j, q_fe in enumerate(fe):
            w = assemble(hand, (q_rud, q_fe), w_guess=w)  # walk along the row from the last pose
            sigma[i, j] = np.linalg.svd(closure_jacobian(hand, (q_rud, q_fe), w)[1], compute_uv=False)[-1]
    return sigma
