"""Kinematics of the wrist's rotation: the authors' split wrist and the serial wrist (numpy).

Both wrists describe the hand's rotation in the wrist base frame W by the ZYX Euler angles
of that rotation, ``q = [q_rud, q_fe] = [dev, flex]``, with a third Euler angle ``sup``
(pronation-supination) that the wrist does not control:

    R_WE(q) = Rz(dev) Ry(sup(q)) Rx(flex)

* ``serial``: one RUD joint about z, then one FE joint about the rotated x axis, so
  ``sup = 0`` and dev, flex are joint angles.
* ``split`` (the thesis's model): the rotation is divided evenly between the radiocarpal and
  the midcarpal joint, each a z-then-x pair with the same angles ``p = [a, b]``:
  ``R_WE = (Rz(a) Rx(b))^2``, a z-x-z-x chain. Its total rotation has a small induced
  supination, ``sup ~ -dev*flex/4`` near the zero pose. A rotation is of that form exactly
  when its principal square root has no ZYX pitch; for the square root of the unit
  quaternion ``(w, x, y, z)`` of R, proportional to ``(1 + w, x, y, z)``, the pitch's sine
  is proportional to ``(1 + w) y - x z``, so ``sup(dev, flex)`` is the root of

      g(dev, sup, flex) = (1 + w) y - x z = 0

  near ``-dev*flex/4`` (Newton's method), and its derivatives follow from the implicit
  function theorem with the analytic derivatives of g.

Generalized forces. Torques on the hand are body torques, as the authors apply them: the
RUD component about the base z axis, the FE component about the hand's x axis (reaction on
the forearm), so ``Q = B(q) tau`` with ``B = J_w^T [e_z, R_WE e_x]``; for the split wrist
``B = [[1, -sin sup], [-sin sup, 1]]``, for the serial wrist the identity (the two axes are
its joint axes). Damping acts on the three Euler rates: ``Q = -D(q) q'`` with
``D = diag(d_rud, d_fe) + d_sup grad(sup) grad(sup)^T``.

The angular velocity of the hand in W is ``omega = J_w(q) q'`` with
``J_w = [e_z, Rz(dev) e_y, Rz(dev) Ry(sup) e_x] [[1, 0], grad(sup), [0, 1]]``; its first
derivatives (for the Christoffel symbols of the mass matrix) are analytic too.
"""
from __future__ import annotations

import math

import numpy as np

WRIST_KINEMATICS = ("split", "serial")
E_Z = np.array([0.0, 0.0, 1.0])
E_X = np.array([1.0, 0.0, 0.0])


def check_kinematics(name: str) -> str:
    """Return ``name`` if it is one of ``WRIST_KINEMATICS``, else raise ValueError."""
    if name not in WRIST_KINEMATICS:
        raise ValueError(f"wrist_kinematics must be one of {', '.join(WRIST_KINEMATICS)}, got {name!r}")
    return name


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions ``(w, x, y, z)``."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([pw * qw - px * qx - py * qy - pz * qz,
                     pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx,
                     pw * qz + px * qy - py * qx + pz * qw])


def _axis_quaternions(angle: float, axis: int) -> np.ndarray:
    """(3, 4): the quaternion of a rotation by ``angle`` about ``axis`` and its first and
    second derivatives with respect to the angle."""
    c, s = math.cos(0.5 * angle), math.sin(0.5 * angle)
    q = np.zeros((3, 4))
    q[0, 0], q[0, 1 + axis] = c, s
    q[1, 0], q[1, 1 + axis] = -0.5 * s, 0.5 * c
    q[2] = -0.25 * q[0]
    return q


def _constraint_derivatives(dev: float, sup: float, flex: float):
    """The split constraint ``g`` (see the module docstring), its gradient (3,) and Hessian
    (3, 3) with respect to ``(dev, sup, flex)``."""
    factors = (_axis_quaternions(dev, 2), _axis_quaternions(sup, 1), _axis_quaternions(flex, 0))
    # quaternion derivatives by order per angle: Q[(i, j, k)] = d^(i+j+k) q / d dev^i d sup^j d flex^k
    orders = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (2, 0, 0), (0, 2, 0), (0, 0, 2),
              (1, 1, 0), (1, 0, 1), (0, 1, 1)]
    Q = {o: _qmul(_qmul(factors[0][o[0]], factors[1][o[1]]), factors[2][o[2]]) for o in orders}
    unit = [(1, 0, 0), (0, 1, 0), (0, 0, 1)]

    w0, x0, y0, z0 = Q[(0, 0, 0)]
    g = (1.0 + w0) * y0 - x0 * z0
    grad = np.empty(3)
    for i, o in enumerate(unit):
        w, x, y, z = Q[o]
        grad[i] = w * y0 + (1.0 + w0) * y - x * z0 - x0 * z
    hess = np.empty((3, 3))
    for i in range(3):
        for j in range(i, 3):
            oi, oj = unit[i], unit[j]
            oij = tuple(a + b for a, b in zip(oi, oj))
            wi, xi, yi, zi = Q[oi]
            wj, xj, yj, zj = Q[oj]
            wij, xij, yij, zij = Q[oij]
            hess[i, j] = hess[j, i] = (wij * y0 + wi * yj + wj * yi + (1.0 + w0) * yij
                                       - xij * z0 - xi * zj - xj * zi - x0 * zij)
    return g, grad, hess


def _solve_supination(dev: float, flex: float) -> float:
    """Root of the split constraint in sup near ``-dev*flex/4``: Newton's method on
    ``g = (1 + w) y - x z`` of the quaternion of ``Rz(dev) Ry(sup) Rx(flex)``."""
    cd, sd = math.cos(0.5 * dev), math.sin(0.5 * dev)
    cf, sf = math.cos(0.5 * flex), math.sin(0.5 * flex)
    sup = -0.25 * dev * flex
    for _ in range(20):
        cs, ss = math.cos(0.5 * sup), math.sin(0.5 * sup)
        w, x = cd * cs * cf + sd * ss * sf, cd * cs * sf - sd * ss * cf
        y, z = cd * ss * cf + sd * cs * sf, sd * cs * cf - cd * ss * sf
        # the quaternion's derivative with respect to sup
        dw, dx = 0.5 * (-cd * ss * cf + sd * cs * sf), 0.5 * (-cd * ss * sf - sd * cs * cf)
        dy, dz = 0.5 * (cd * cs * cf - sd * ss * sf), 0.5 * (-sd * ss * cf - cd * cs * sf)
        g = (1.0 + w) * y - x * z
        step = g / (dw * y + (1.0 + w) * dy - dx * z - x * dz)
        sup -= step
        if abs(step) <= 1e-16 + 1e-15 * abs(sup):
            break
    return sup


class WristKinematics:
    """Rotation of the hand in the wrist base frame W for ``q = [dev, flex]`` (rad).

    Args:
        name: ``split`` (the authors' radiocarpal/midcarpal split) or ``serial``.
    """

    def __init__(self, name: str = "split"):
        self.name = check_kinematics(name)
        self.split = name == "split"
        self._last = None

    def __repr__(self) -> str:
        return f"WristKinematics({self.name!r})"

    # --- the induced supination -------------------------------------------------------
    def supination(self, q) -> float:
        """The induced supination ``sup(q)`` (rad): 0 for the serial wrist."""
        if not self.split:
            return 0.0
        return self.supination_derivatives(q)[0]

    def supination_derivatives(self, q, sup: float | None = None):
        """``(sup, grad 2, hessian 2x2)`` of the induced supination at q (rad, 1, 1/rad);
        the last pose's are kept (every term of the dynamics needs them at the same q)."""
        if not self.split:
            return 0.0, np.zeros(2), np.zeros((2, 2))
        dev, flex = float(q[0]), float(q[1])
        last = self._last   # one read: threads may share this object
        if last is not None and last[0] == (dev, flex):
            return last[1]
        sup = _solve_supination(dev, flex) if sup is None else float(sup)
        _, g, h = _constraint_derivatives(dev, sup, flex)
        # implicit function theorem on g(dev, s(dev, flex), flex) = 0, indices (dev, sup, flex)
        free = (0, 2)
        grad = np.array([-g[i] / g[1] for i in free])
        hess = np.empty((2, 2))
        for a, i in enumerate(free):
            for b, j in enumerate(free):
                hess[a, b] = -(h[i, j] + h[i, 1] * grad[b] + h[1, j] * grad[a]
                               + h[1, 1] * grad[a] * grad[b]) / g[1]
        grad.setflags(write=False)
        hess.setflags(write=False)
        result = (sup, grad, hess)
        self._last = ((dev, flex), result)
        return result

    @staticmethod
    def split_constraint_gradient(dev: float, sup: float, flex: float) -> np.ndarray:
        """Gradient (3,) of the split constraint ``g(dev, sup, flex) = 0`` with respect to
        ``(dev, sup, flex)``, also at poses off the constraint (1/rad)."""
        return _constraint_derivatives(float(dev), float(sup), float(flex))[1]

    # --- rotation, angular velocity ---------------------------------------------------
    def rotation(self, q, sup: float | None = None) -> np.ndarray:
        """``R_WE(q) = Rz(dev) Ry(sup) Rx(flex)``."""
        sup = self.supination(q) if sup is None else sup
        return _rz(float(q[0])) @ _ry(sup) @ _rx(float(q[1]))

    @staticmethod
    def euler_axes(dev: float, sup: float):
        """The Euler rates' axes in W as columns ``[e_z, Rz e_y, Rz Ry e_x]`` and their
        derivatives with respect to dev and sup."""
        cd, sd, cs, ss = math.cos(dev), math.sin(dev), math.cos(sup), math.sin(sup)
        E = np.array([[0.0, -sd, cd * cs], [0.0, cd, sd * cs], [1.0, 0.0, -ss]])
        dE_ddev = np.array([[0.0, -cd, -sd * cs], [0.0, -sd, cd * cs], [0.0, 0.0, 0.0]])
        dE_dsup = np.array([[0.0, 0.0, -cd * ss], [0.0, 0.0, -sd * ss], [0.0, 0.0, -cs]])
        return E, dE_ddev, dE_dsup

    def angular_jacobian(self, q, derivatives=None) -> np.ndarray:
        """``J_w`` (3x2): the hand's angular velocity in W per unit ``q'``."""
        sup, grad, _ = self.supination_derivatives(q) if derivatives is None else derivatives
        E = self.euler_axes(float(q[0]), sup)[0]
        return E @ np.array([[1.0, 0.0], grad, [0.0, 1.0]])

    def angular_jacobian_derivatives(self, q, derivatives=None):
        """``(J_w 3x2, dJ_w 3x2x2)`` with ``dJ_w[:, :, k] = dJ_w / dq_k``."""
        sup, grad, hess = self.supination_derivatives(q) if derivatives is None else derivatives
        E, dE_ddev, dE_dsup = self.euler_axes(float(q[0]), sup)
        T = np.array([[1.0, 0.0], grad, [0.0, 1.0]])
        dJ = np.empty((3, 2, 2))
        for k in range(2):
            dE = dE_dsup * grad[k] + (dE_ddev if k == 0 else 0.0)
            dT = np.zeros((3, 2))
            dT[1] = hess[:, k]
            dJ[:, :, k] = dE @ T + E @ dT
        return E @ T, dJ

    # --- generalized forces -----------------------------------------------------------
    def input_map(self, q, sup: float | None = None) -> np.ndarray:
        """``B(q)`` (2x2): generalized forces ``B @ [tau_rud, tau_fe]`` of the body torques
        tau_rud about the base z axis and tau_fe about the hand's x axis (N*m)."""
        if not self.split:
            return np.eye(2)
        s = math.sin(self.supination(q) if sup is None else sup)
        return np.array([[1.0, -s], [-s, 1.0]])

    def damping_matrix(self, q, damping, grad=None) -> np.ndarray:
        """``D(q)`` (2x2, N*m*s/rad) for viscous ``damping = (d_rud, d_fe, d_sup)`` on the
        three Euler rates."""
        d_rud, d_fe, d_sup = (float(d) for d in damping)
        D = np.diag([d_rud, d_fe])
        if self.split:
            grad = self.supination_derivatives(q)[1] if grad is None else grad
            D = D + d_sup * np.outer(grad, grad)
        return D

    # --- the split wrist's own coordinates ----------------------------------------------
    def half_angles(self, q) -> np.ndarray:
        """The split wrist's joint angles ``p = [a, b]`` (rad) with ``R_WE = (Rz(a) Rx(b))^2``
        (for the serial wrist, ``p = q``)."""
        if not self.split:
            return np.array([float(q[0]), float(q[1])])
        sup = self.supination(q)
        quat = _qmul(_qmul(_axis_quaternions(float(q[0]), 2)[0], _axis_quaternions(sup, 1)[0]),
                     _axis_quaternions(float(q[1]), 0)[0])
        root = np.array([1.0 + quat[0], *quat[1:]])   # the principal square root's direction
        w, x, y, z = root / np.linalg.norm(root)
        return np.array([math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)),
                         math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))])

    def half_angle_jacobian(self, p) -> np.ndarray:
        """(3x2): the hand's angular velocity in W per unit ``p'``, ``(I + S) [e_z, Rz(a) e_x]``
        with ``S = Rz(a) Rx(b)`` (the axes of the z-x-z-x chain, summed per angle)."""
        a, b = float(p[0]), float(p[1])
        if not self.split:
            return np.column_stack([E_Z, _rz(a) @ E_X])
        S = _rz(a) @ _rx(b)
        return (np.eye(3) + S) @ np.column_stack([E_Z, _rz(a) @ E_X])

    def half_angle_rotation(self, p) -> np.ndarray:
        """``R_WE`` for the joint angles p: ``(Rz(a) Rx(b))^2`` (serial: ``Rz(a) Rx(b)``)."""
        S = _rz(float(p[0])) @ _rx(float(p[1]))
        return S @ S if self.split else S

    def euler_map(self, p):
        """``(q, sup, Phi)`` at joint angles p: the Euler angles dev, flex, the induced
        supination (rad) and ``Phi`` (3x2), the Euler rates ``(dev', sup', flex')`` per unit
        ``p'`` (from the chain's angular velocity through the inverse of the ZYX rate map;
        no root finding)."""
        dev, flex, sup, columns = self.euler_map_scalars(p)
        return np.array([dev, flex]), sup, np.array(columns).T

    def euler_map_scalars(self, p):
        """``euler_map`` in plain floats, for the plant's per-step work: ``(dev, flex, sup,
        (Phi's first column, Phi's second column))``."""
        a, b = float(p[0]), float(p[1])
        ca, sa, cb, sb = math.cos(a), math.sin(a), math.cos(b), math.sin(b)
        if self.split:
            # R = S S with S = Rz(a) Rx(b) = [[ca, -sa cb, sa sb], [sa, ca cb, -ca sb], [0, sb, cb]]
            r00, r10, r20 = ca * ca - sa * sa * cb, sa * ca * (1.0 + cb), sa * sb
            r21, r22 = sb * cb * (1.0 + ca), cb * cb - ca * sb * sb
            # W = (I + S) [e_z, Rz(a) e_x]
            w_a = (sa * sb, -ca * sb, 1.0 + cb)
            w_b = (ca + r00, sa + r10, r20)
        else:
            r00, r10, r20, r21, r22 = ca, sa, 0.0, sb, cb
            w_a, w_b = (0.0, 0.0, 1.0), (ca, sa, 0.0)
        dev, flex = math.atan2(r10, r00), math.atan2(r21, r22)
        sup = math.asin(max(-1.0, min(1.0, -r20))) if self.split else 0.0
        # omega = dev' e_z + sup' Rz e_y + flex' Rz Ry e_x; in Rz's frame:
        # (flex' cos sup, sup', dev' - flex' sin sup)
        cd, sd, cs, ss = math.cos(dev), math.sin(dev), math.cos(sup), math.sin(sup)
        columns = []
        for w in (w_a, w_b):
            flex_rate = (cd * w[0] + sd * w[1]) / cs
            columns.append((w[2] + flex_rate * ss, -sd * w[0] + cd * w[1], flex_rate))
        return dev, flex, sup, tuple(columns)

    def from_half_angles(self, p, dp=None):
        """Euler angles ``q`` (and rates ``q'`` when ``dp`` is given) of the split wrist's
        joint angles p (rad, rad/s); also returns ``sup``: ``(q, dq, sup)``."""
        dev, flex, sup, (phi_a, phi_b) = self.euler_map_scalars(p)
        if dp is None:
            return np.array([dev, flex]), None, sup
        da, db = float(dp[0]), float(dp[1])
        return (np.array([dev, flex]), np.array([phi_a[0] * da + phi_b[0] * db, phi_a[2] * da + phi_b[2] * db]),
                sup)

    def half_angle_rates(self, q, dq) -> np.ndarray:
        """``p'`` (rad/s) for Euler angles q and rates ``q'`` (rad, rad/s)."""
        Phi = self.euler_map(self.half_angles(q))[2]
        return np.linalg.solve(Phi[[0, 2]], np.asarray(dq, dtype=float))
