"""Nominal models whose configuration terms are tabulated as Chebyshev series in the two
wrist angles, for the MPC's successive linearisation at every 5 ms step.

A holonomic 2-DOF model in q = [q_rud, q_fe] is Lagrangian with kinetic energy
``1/2 q'^T M(q) q'``, so its velocity terms are the Christoffel symbols of M,
``c_i = sum_jk Gamma_ijk q'_j q'_k``, ``Gamma_ijk = (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) / 2``,
and its dynamics are

    M(q) q'' = g(q) - D(q) q' - c(q, q') + J_u^T(q) u + B(q) tau_tremor

with u the commands and tau_tremor the tremor's body torques on the hand. The sixteen
functions of q (M, g, D, J_u^T, B) are sampled once at setup at Chebyshev nodes on patches of
the range of motion and kept as tensor-product Chebyshev series: analytic in q, with exact
derivatives, so the Coriolis terms and the linearisation's Jacobians come from the series'
first and second derivatives (one small tensor contraction per step: about 0.1 ms for
dynamics and Jacobians in numpy, a few microseconds compiled, ``controller_fmu.kernels``). Chebyshev interpolation of analytic functions converges
geometrically, where a bicubic spline converges as h^4 and its second derivatives, which
the Coriolis Jacobian needs, as h^2. Outside the box the angles are clamped.

Users: the split wrist's forearm model (``SplitWristNominalModel`` below) and the TAWE's
(``controller_fmu.tawe_model``).
"""
from __future__ import annotations

import numpy as np

from controller_fmu.model import NominalModel
from wrist_model.hand import DEFAULT_GRAVITY, HandModel

# the sixteen tabulated functions, in this order
M_ENTRIES = [[0, 1], [1, 2]]          # M = [[m00, m01], [m01, m11]]
GRAVITY = slice(3, 5)                  # g
D_ENTRIES = [[5, 6], [6, 7]]           # D (symmetric)
J_ENTRIES = [[8, 9], [10, 11]]         # J_u^T, row-major
B_ENTRIES = [[12, 13], [14, 15]]       # B (tremor), row-major


def pack_terms(M, g, D, J, B) -> np.ndarray:
    """The sixteen table entries of ``(M, g, D, J_u^T, B)``, in the table's order."""
    return np.array([M[0, 0], M[0, 1], M[1, 1], *g, D[0, 0], D[0, 1], D[1, 1], *np.ravel(J), *np.ravel(B)])


class ChebyshevSurface:
    """Vector-valued functions of (x, y) on a box as tensor-product Chebyshev series, with
    their derivatives up to second order.

    Args:
        lower, upper: the box (x, y).
        coefficients: (n, n, k), the series' coefficients of T_a(s_x) T_b(s_y).
    """

    def __init__(self, lower, upper, coefficients: np.ndarray):
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.coefficients = np.asarray(coefficients, float)
        self._scale = 2.0 / (self.upper - self.lower)   # ds/dx, ds/dy

    @classmethod
    def interpolate(cls, function, lower, upper, points: int) -> "ChebyshevSurface":
        """The series through ``function(x, y) -> (k,)`` at ``points x points`` Chebyshev
        nodes (first kind) of the box; ``function`` is called row by row (y inner), nodes
        in increasing order, so it can walk from its last result."""
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        s = np.cos(np.pi * (np.arange(points)[::-1] + 0.5) / points)   # increasing
        x = lower[0] + 0.5 * (s + 1.0) * (upper[0] - lower[0])
        y = lower[1] + 0.5 * (s + 1.0) * (upper[1] - lower[1])
        values = np.array([[function(xi, yj) for yj in y] for xi in x])   # (n, n, k)
        inverse = np.linalg.inv(np.polynomial.chebyshev.chebvander(s, points - 1))
        return cls(lower, upper, np.einsum("ai,ijq,bj->abq", inverse, values, inverse))

    def derivatives(self, x: float, y: float) -> np.ndarray:
        """(3, 3, k): entry [a, b] is d^(a+b) f / dx^a dy^b at (x, y) (the model uses
        a + b <= 2). Points outside the box are clamped to it."""
        bx = self._basis(x, 0)
        by = self._basis(y, 1)
        n, _, k = self.coefficients.shape
        partial = (bx @ self.coefficients.reshape(n, -1)).reshape(3, n, k)
        return np.einsum("ajq,bj->abq", partial, by)

    def _basis(self, value: float, axis: int) -> np.ndarray:
        """(3, n): T_k, dT_k/dx, d2T_k/dx2 at ``value`` (clamped), by the recurrences
        T_{k+1} = 2 s T_k - T_{k-1} and their derivatives."""
        scale = self._scale[axis]
        s = min(1.0, max(-1.0, (value - self.lower[axis]) * scale - 1.0))
        n = self.coefficients.shape[axis]
        t, dt, ddt = [1.0, s], [0.0, 1.0], [0.0, 0.0]
        for k in range(1, n - 1):
            t.append(2.0 * s * t[k] - t[k - 1])
            dt.append(2.0 * t[k] + 2.0 * s * dt[k] - dt[k - 1])
            ddt.append(4.0 * dt[k] + 2.0 * s * ddt[k] - ddt[k - 1])
        return np.array([t[:n], dt[:n], ddt[:n]]) * np.array([[1.0], [scale], [scale * scale]])


class PatchedSurface:
    """A box split into patches at ``edges`` (per axis, increasing), a ``ChebyshevSurface``
    on each: the series converge faster on smaller patches, which matters near full
    extension, where the linkage's nearest singularity would slow a single series."""

    def __init__(self, edges, surfaces):
        self.edges = [np.asarray(e, float) for e in edges]
        self.surfaces = surfaces   # [i][j]: patch i along x, j along y

    @classmethod
    def interpolate(cls, function, edges, points: int) -> "PatchedSurface":
        """The series through ``function`` (see ``ChebyshevSurface.interpolate``) on every
        patch, ``points x points`` nodes each."""
        ex, ey = (np.asarray(e, float) for e in edges)
        return cls((ex, ey), [[ChebyshevSurface.interpolate(function, (ex[i], ey[j]), (ex[i + 1], ey[j + 1]),
                                                            points)
                               for j in range(len(ey) - 1)] for i in range(len(ex) - 1)])

    def derivatives(self, x: float, y: float) -> np.ndarray:
        """As ``ChebyshevSurface.derivatives``, from the patch that holds (x, y) (clamped)."""
        ex, ey = self.edges
        i = min(max(int(np.searchsorted(ex, x)) - 1, 0), len(ex) - 2)
        j = min(max(int(np.searchsorted(ey, y)) - 1, 0), len(ey) - 2)
        return self.surfaces[i][j].derivatives(x, y)


class TabulatedModel(NominalModel):
    """A nominal model from a ``PatchedSurface`` of the sixteen configuration terms (see the
    module docstring); subclasses build ``self.table``, then call ``use_kernels``, and define
    ``gravity_torque``."""

    table: "PatchedSurface"
    _compiled = None   # the compiled form of ``_evaluate_numpy`` (controller_fmu.kernels), or None

    def use_kernels(self, kernels: str = "auto") -> None:
        """Evaluate the dynamics and Jacobians with the compiled kernel (``"c"``), the numpy
        code (``"numpy"``) or the first where a C compiler is found (``"auto"``)."""
        from controller_fmu.kernels import TableKernel, load

        library = load(kernels)
        self._compiled = None if library is None else TableKernel(library, self.table)

    @property
    def compiled_table(self):
        """The compiled kernel of the table (``controller_fmu.kernels.TableKernel``), or None
        with the numpy code."""
        return self._compiled

    def __deepcopy__(self, memo):
        """The model itself: it is not modified after set-up (controllers and estimators of a
        process share it), and its compiled kernel holds ctypes pointers, which cannot be copied."""
        return self

    def terms(self, q):
        """(M 2x2, g 2, D 2x2, J_u^T 2x2, B 2x2) from the table at wrist angles q (rad)."""
        if self._compiled is not None:
            f = self._compiled.terms(q)
        else:
            f = self.table.derivatives(float(q[0]), float(q[1]))[0, 0]
        return f[M_ENTRIES], f[GRAVITY], f[D_ENTRIES], f[J_ENTRIES], f[B_ENTRIES]

    def mass_matrix(self, q) -> np.ndarray:
        """Mass matrix M(q) (kg*m^2)."""
        return self.terms(q)[0]

    def gravity_torque(self, q) -> np.ndarray:
        """The commands whose effect equals gravity's (N*m): solves ``J_u^T u = g``;
        holding needs the negative."""
        _, g, _, J, _ = self.terms(q)
        return np.linalg.solve(J, g)

    def _evaluate(self, x, u, tau_tremor, jacobians: bool):
        if self._compiled is not None:
            return self._compiled(x, u, tau_tremor, jacobians)
        return self._evaluate_numpy(x, u, tau_tremor, jacobians)

    def _evaluate_numpy(self, x, u, tau_tremor, jacobians: bool):
        q_rud, q_fe = float(x[0]), float(x[1])
        v = np.array([float(x[2]), float(x[3])])
        u = np.array([float(u[0]), float(u[1])])
        tau = np.array([float(tau_tremor[0]), float(tau_tremor[1])])
        d = self.table.derivatives(q_rud, q_fe)
        f, first = d[0, 0], np.stack([d[1, 0], d[0, 1]], axis=-1)          # first[:, k] = d/dq_k
        M, g, D, J, B = f[M_ENTRIES], f[GRAVITY], f[D_ENTRIES], f[J_ENTRIES], f[B_ENTRIES]
        dM = first[M_ENTRIES]                                              # dM[i, j, k] = dM_ij/dq_k
        christoffel = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 0, 1))
        c = np.einsum("ijk,j,k->i", christoffel, v, v)
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[0, 1]
        M_inv = np.array([[M[1, 1], -M[0, 1]], [-M[0, 1], M[0, 0]]]) / det
        acc = M_inv @ (g - D @ v - c + J @ u + B @ tau)
        if not jacobians:
            return np.array([v[0], v[1], acc[0], acc[1]])
        second = np.array([[d[2, 0], d[1, 1]], [d[1, 1], d[0, 2]]]).transpose(2, 0, 1)  # [q, k, l]
        ddM = second[M_ENTRIES]                                            # [i, j, k, l]
        d_christoffel = 0.5 * (ddM + ddM.transpose(0, 2, 1, 3) - ddM.transpose(2, 0, 1, 3))
        # d b / d q_l with b = g - D q' - c + J u + B tau, minus dM/dq_l q'' (d(M^-1) = -M^-1 dM M^-1)
        db_dq = (first[GRAVITY] - np.einsum("ijl,j->il", first[D_ENTRIES], v)
                 - np.einsum("ijkl,j,k->il", d_christoffel, v, v)
                 + np.einsum("ijl,j->il", first[J_ENTRIES], u) + np.einsum("ijl,j->il", first[B_ENTRIES], tau)
                 - np.einsum("ijl,j->il", dM, acc))
        db_dv = -D - 2.0 * np.einsum("imk,k->im", christoffel, v)
        lower = M_inv @ np.hstack([db_dq, db_dv])                          # rows q'' of A
        B_lower, E_lower = M_inv @ J, M_inv @ B
        K_lower = acc - lower @ np.asarray(x, float) - B_lower @ u - E_lower @ tau
        A = np.zeros((4, 4))
        A[0, 2] = A[1, 3] = 1.0
        A[2:] = lower
        return np.concatenate([A.ravel(), np.zeros(4), B_lower.ravel(), np.zeros(4), E_lower.ravel(),
                               np.zeros(2), K_lower])


# deg: the split forearm table's patch edges along RUD and FE (the range of motion and the
# plant's default end stops, -50..30 deg and -80..80 deg, with a margin)
SPLIT_TABLE_EDGES_DEG = ((-52.0, -10.0, 32.0), (-82.0, -30.0, 30.0, 82.0))
SPLIT_TABLE_POINTS = 8   # Chebyshev nodes per axis and patch


class SplitWristNominalModel(TabulatedModel):
    """The split wrist's forearm model for the controller (SI units, axis order RUD, FE):
    ``q`` the Euler angles dev, flex of the hand's rotation, the commands and the tremor body
    torques on the hand (``wrist_model.wrist_kinematics``).

    Args:
        hand: a hand on the split wrist (``wrist_model.hand_preset(name)``).
        damping: viscous damping of the RUD, FE and induced supination rates (N*m*s/rad).
        gravity: gravity in the forearm frame (m/s^2).
        points, edges_deg: Chebyshev nodes per axis and patch, the patches' edges (deg).
        kernels: the implementation of the dynamics and Jacobians (``use_kernels``).

    Attributes:
        table: the ``PatchedSurface`` of the sixteen configuration terms, sampled from the
            analytic model of ``wrist_model.hand.HandModel`` (48 evaluations per patch, < 0.5 s).
    """

    def __init__(self, hand: HandModel, damping=(0.1, 0.1, 0.1), gravity=DEFAULT_GRAVITY,
                 points: int = SPLIT_TABLE_POINTS, edges_deg=SPLIT_TABLE_EDGES_DEG, kernels: str = "auto"):
        if hand.kinematics != "split":
            raise ValueError(f"SplitWristNominalModel needs a hand on the split wrist, got {hand.kinematics!r}")
        self.hand = hand
        self.damping = tuple(float(d) for d in damping)
        self.gravity = tuple(float(g) for g in gravity)

        def terms(q_rud: float, q_fe: float) -> np.ndarray:
            q = np.array([q_rud, q_fe])
            B = hand.input_map(q)
            return pack_terms(hand.mass_matrix(q), hand.gravity_torque(q, self.gravity),
                              hand.damping_matrix(q, self.damping), B, B)

        self.table = PatchedSurface.interpolate(terms, [np.radians(e) for e in edges_deg], points)
        self.use_kernels(kernels)
