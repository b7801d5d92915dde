"""The MPC quadratic programme (thesis eq. 3.12-3.15) with soft state bounds, three backends.

Over the horizon N, with the successive linearisation ``x_{k+1} = A x_k + B u_k + e_k``
(``e_k = K + B tau_tremor_k``, eq. 3.20/3.27):

    min  sum_{k=1}^{N-1} |x_k - r_k|_Q^2 + |x_N - r_N|_P^2 + sum_{k=0}^{N-1} |u_k|_R^2
         + sum_{k=0}^{N-1} |u_k - u_{k-1}|_{R_d}^2 + sum_{k=1}^{N} (rho 1^T s_k + sigma |s_k|^2)
    s.t. x_{k+1} = A x_k + B u_k + e_k,   U_l <= u_k <= U_u,
         X_l - s_k <= x_k <= X_u + s_k,   s_k >= 0.

With ``tremor_model = bmflc_naive`` (thesis 3.2.4) the BMFLC amplitudes phi are extra
decision variables: ``e_k`` gains ``B J_phi,k^T phi`` (eq. 3.20) and the cost
``bmflc_reg |phi|^2`` (eq. 3.21).

With an actuator model (``actuator_model = "lag"``, ``controller_fmu.actuator_model``) the
wrist is driven by the lag's mean torque over each step instead of the command: the sparse
backends carry the lag's torque and the previous command as four more states per stage
(``QpSetup.augmented``; cost, bounds and slacks stay on the wrist's four), the condensed one
maps the commands onto the mean torques with the lag's Toeplitz matrix and adds the response
to the lag's present torque to the free response. The BMFLC amplitudes, a tremor, act on
the wrist directly.

``u_{-1}`` is the command applied last. The input-rate weight ``R_d`` (the thesis has none:
zero by default, and then the QP is exactly the thesis's) damps step-to-step changes of the
command, which a high-gain MPC on a plant lighter than its model otherwise alternates at
the Nyquist frequency.

The slacks make the QP feasible for any state (thesis future-work item 2a); the l1 term is an
exact penalty: when the hard-bounded problem is feasible and ``rho`` exceeds its largest
multiplier, the slacks are exactly zero. Torque bounds stay hard (they are box bounds).

Backends share ``solve(A, B, x0, affine, reference) -> QpSolution``:

* ``PiqpSparseQP``: the sparse form on PIQP's own API, set up once (at the first solve, so
  its scaling fits real data); each later step writes the new A, B into the equality
  matrix's value array (fixed sparsity pattern) and updates b and c.
  Variables are ordered by stage, ``[u_0, x_1, s_1, u_1, x_2, s_2, ...]``, so the KKT system
  is banded.
* ``CvxpyQP``: the same problem in cvxpy, DPP-compliant (A, B, x0, e_k and r_k are
  parameters), compiled once; the reference path and the door to OSQP and Clarabel.
* ``DaqpCondensedQP``: the states eliminated, ``X = G [U; phi] + c`` (compiled, or in numpy),
  and the dense QP in the 2 N inputs (and the amplitudes) solved by DAQP's dual active-set method, with the torque
  bounds as hard box bounds and the state bounds as DAQP soft constraints weighted so that
  their penalty is exactly ``rho s + sigma s^2``; the working set of the previous step is the
  warm start of the next.
"""
from __future__ import annotations

import enum
import time
from dataclasses import dataclass

import numpy as np

from controller_fmu.actuator_model import N_ACTUATOR_STATES, ActuatorLag
from controller_fmu.model import N_INPUTS, N_STATES
from cosim_common.contract import FIRST_ORDER

# PIQP's relative tolerance: its residuals are relative to the largest cost and multiplier
# terms (2 Q r ~ 3e3, the slack penalty ~ 1e4), and u0 is determined only to residual / 2R,
# so the default 1e-9 leaves errors near 1e-5 N*m; 1e-11 gives about 4e-6 N*m on the
# recorded instances for one or two more iterations.
PIQP_EPS_REL = 1e-11
DAQP_SOFT = 8  # DAQP's sense flag of a soft constraint


class QpStatus(enum.IntEnum):
    """Status codes of the ``qp_status`` output."""

    NO_QP = -1            # PD mode: no optimisation
    SOLVED = 0
    MAX_ITERATIONS = 1
    INFEASIBLE = 2        # cannot happen with soft state bounds unless the data are broken
    NUMERICAL = 3
    TIME_BUDGET = 4       # solved, but later than the time budget: the shifted plan was used
    INVALID_STATE = 5     # non-finite state input: the last command was held


# DAQP's failure exit flags (> 0 is optimal, 2 with some soft row violated)
_DAQP_STATUS = {-1: QpStatus.INFEASIBLE, -4: QpStatus.MAX_ITERATIONS}


@dataclass(frozen=True)
class QpSetup:
    """What stays fixed over a run of the QP: horizon, weights (diagonal, on [q_rud, q_fe, dq_rud,
    dq_fe] and [u_rud, u_fe]), bounds, slack penalties and the iteration limit (SI units)."""

    horizon: int
    state_weights: np.ndarray      # Q
    terminal_weights: np.ndarray   # P
    input_weights: np.ndarray      # R
    state_lower: np.ndarray
    state_upper: np.ndarray
    torque_lower: np.ndarray
    torque_upper: np.ndarray
    slack_linear: float
    slack_quadratic: float
    max_iterations: int
    tremor_regressors: np.ndarray | None = None   # (N, 2, p) J_phi^T per stage (bmflc_naive)
    tremor_regularisation: float = 0.0            # S = this * I on the p amplitudes
    input_rate_weights: np.ndarray | None = None  # R_d on [u_rud, u_fe] changes; None: no such term
    actuator: ActuatorLag | None = None           # the actuator between command and joint; None: ideal

    @classmethod
    def from_settings(cls, settings) -> "QpSetup":
        state_lower, state_upper = settings.state_bounds
        torque_lower, torque_upper = settings.torque_bounds
        return cls(settings.horizon, settings.state_weights, settings.terminal_weights,
                   settings.input_weights, state_lower, state_upper, torque_lower, torque_upper,
                   float(settings.slack_penalty_linear), float(settings.slack_penalty_quadratic),
                   int(settings.max_iterations), settings.bmflc_regressors(), float(settings.bmflc_reg),
                   settings.input_rate_weights if np.any(settings.input_rate_weights) else None,
                   ActuatorLag.from_settings(settings))

    @property
    def n_model_states(self) -> int:
        """States of the prediction model: the wrist's 4, plus the actuator's with a lag."""
        return N_STATES + (0 if self.actuator is None else N_ACTUATOR_STATES)

    def augmented(self, A, B, x0, affine, previous_input, actuator_torque):
        """The prediction model on the sparse backends' states: ``(A, B, x0, affine)`` as given
        for the ideal actuator; with a lag, those of ``[x, a, p]`` (``ActuatorLag.augment``),
        ``a_0 = actuator_torque`` (zero when None) and ``p_0 = previous_input``."""
        if self.actuator is None:
            return A, B, np.asarray(x0, dtype=float), affine
        A_aug, B_aug = self.actuator.augment(A, B)
        torque = np.zeros(N_INPUTS) if actuator_torque is None else np.asarray(actuator_torque, dtype=float)
        x0_aug = np.concatenate([np.asarray(x0, dtype=float), torque, np.asarray(previous_input, dtype=float)])
        affine_aug = np.zeros((self.horizon, self.n_model_states))
        affine_aug[:, :N_STATES] = affine
        return A_aug, B_aug, x0_aug, affine_aug

    @property
    def n_amplitudes(self) -> int:
        """Number of BMFLC amplitudes phi in the QP (0 without the naive tremor model)."""
        return 0 if self.tremor_regressors is None else self.tremor_regressors.shape[2]

    def stage_weights(self) -> np.ndarray:
        """Weights of x_1..x_N, shape (N, 4): Q, ..., Q, P."""
        weights = np.tile(self.state_weights, (self.horizon, 1))
        weights[-1] = self.terminal_weights
        return weights

    def rate_hessian(self) -> np.ndarray | None:
        """The Hessian (in ``1/2 u'Pu``) of the input-rate term over the inputs ordered by
        axis, ``[u_rud,0..N-1, u_fe,0..N-1]``: per axis ``2 R_d D'D`` with D the first
        difference (u_{-1} fixed); None without the term."""
        if self.input_rate_weights is None:
            return None
        N = self.horizon
        D = np.eye(N) - np.eye(N, k=-1)
        return np.kron(np.diag(2.0 * self.input_rate_weights), D.T @ D)

    def rate_linear(self, previous_input) -> np.ndarray:
        """The linear cost of the input-rate term on u_0 = [rud, fe]: ``-2 R_d u_{-1}``."""
        return -2.0 * self.input_rate_weights * np.asarray(previous_input, dtype=float)

    def tremor_input(self, B: np.ndarray) -> np.ndarray:
        """``B J_phi,k^T`` of eq. 3.20 per stage, shape (N, 4, p): the amplitudes' effect on
        ``e_k`` (bmflc_naive only)."""
        return np.einsum("ij,kjp->kip", B, self.tremor_regressors)


@dataclass(frozen=True)
class QpSolution:
    """One QP solve: the plan (``u`` (N, 2) N*m, ``x`` = x_1..x_N (N, 4), ``slack`` (N, 4)
    in rad or rad/s, ``phi`` the BMFLC amplitudes (N*m) or None), the status, the iteration
    count and the wall time of update + solve (s). The arrays are None unless SOLVED."""

    u: np.ndarray | None
    x: np.ndarray | None
    slack: np.ndarray | None
    status: QpStatus
    iterations: int
    solve_time: float
    phi: np.ndarray | None = None


class PiqpSparseQP:
    """The sparse MPC QP on PIQP's own API, set up at the first solve, then updated in place."""

    def __init__(self, weights: QpSetup):
        import piqp
        import scipy.sparse as sp

        self.weights = w = weights
        # n model states (the wrist's, and the actuator's with a lag), slacks on the wrist's only
        N, n, m, n_phi = w.horizon, w.n_model_states, N_INPUTS, w.n_amplitudes
        stage = m + n + N_STATES
        nz = N * stage + n_phi  # the BMFLC amplitudes, if any, come last
        self._phi_idx = N * stage + np.arange(n_phi)
        self._u_idx = np.array([k * stage + np.arange(m) for k in range(N)])
        self._x_idx = np.array([k * stage + m + np.arange(n) for k in range(N)])
        self._wrist_idx = self._x_idx[:, :N_STATES]
        self._s_idx = self._x_idx[:, -1:] + 1 + np.arange(N_STATES)

        # cost: 1/2 z^T P z + c^T z, P diagonal but for the input-rate couplings of u_k, u_{k-1};
        # PIQP reads only its upper triangle (a full P gave the same solutions)
        p_diag = np.zeros(nz)
        p_diag[self._u_idx] = 2.0 * w.input_weights
        p_diag[self._wrist_idx] = 2.0 * w.stage_weights()
        p_diag[self._s_idx] = 2.0 * w.slack_quadratic
        p_diag[self._phi_idx] = 2.0 * w.tremor_regularisation
        self._cost_weights = w.stage_weights()
        self._c = np.zeros(nz)
        self._c[self._s_idx] = w.slack_linear

        # equality x_{k+1} - A x_k - B u_k - B J_k phi = e_k (+ A x0 for k = 0): a fixed
        # pattern whose values come from one vector
        # [1 (identities), -B (N copies), -A (N-1 copies), -B J_k (k = 0..N-1, bmflc_naive)]
        rows, cols = [], []
        eq_rows = np.arange(N * n).reshape(N, n)
        for k in range(N):
            rows.append(eq_rows[k]); cols.append(self._x_idx[k])
        for k in range(N):
            r, c = np.meshgrid(eq_rows[k], self._u_idx[k], indexing="ij")
            rows.append(r.ravel()); cols.append(c.ravel())
        for k in range(1, N):
            r, c = np.meshgrid(eq_rows[k], self._x_idx[k - 1], indexing="ij")
            rows.append(r.ravel()); cols.append(c.ravel())
        for k in range(N if n_phi else 0):
            r, c = np.meshgrid(eq_rows[k], self._phi_idx, indexing="ij")
            rows.append(r.ravel()); cols.append(c.ravel())
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        self._eq_order = np.lexsort((rows, cols))  # CSC order: by column, then row
        self._eq_values = np.empty(rows.size)
        self._eq_values[:N * n] = 1.0
        self._b_start, self._a_start = N * n, N * n + N * n * m
        self._phi_start = self._a_start + (N - 1) * n * n
        self._Aeq = sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(N * n, nz))
        self._Aeq.sort_indices()
        if self._Aeq.nnz != rows.size:  # the pattern must keep every structural entry
            raise AssertionError("equality pattern lost entries")

        # soft state bounds: x - s <= X_u and x + s >= X_l. (One two-sided row per state with
        # separate upper and lower slacks solved 24 % faster, but it reached the iteration
        # limit once in the 20 s closed loop and lost 3e-5 N*m of accuracy on the recorded
        # instances, so it was dropped.)
        g_rows, g_cols, g_vals = [], [], []
        nw = N_STATES
        for k in range(N):
            base = 2 * nw * k
            for i in range(nw):
                g_rows += [base + i, base + i, base + nw + i, base + nw + i]
                g_cols += [self._wrist_idx[k, i], self._s_idx[k, i], self._wrist_idx[k, i], self._s_idx[k, i]]
                g_vals += [1.0, -1.0, 1.0, 1.0]
        G = sp.csc_matrix((g_vals, (g_rows, g_cols)), shape=(2 * nw * N, nz))
        inf = np.full(nw, np.inf)
        h_u = np.tile(np.concatenate([w.state_upper, inf]), N)
        h_l = np.tile(np.concatenate([-inf, w.state_lower]), N)
        x_l, x_u = np.full(nz, -np.inf), np.full(nz, np.inf)
        x_l[self._u_idx], x_u[self._u_idx] = w.torque_lower, w.torque_upper
        x_l[self._s_idx] = 0.0

        self.solver = piqp.SparseSolver()
        self.solver.settings.max_iter = w.max_iterations
        self.solver.settings.eps_rel = PIQP_EPS_REL
        self.solver.settings.verbose = False
        # the default sparse LDL^T; PIQP's sparse_multistage measured ~40 % slower here
        self.solver.settings.kkt_solver = piqp.KKTSolver.sparse_ldlt
        # the Ruiz scaling is computed at setup from the first step's data and kept on
        # updates (A, B change little between steps; recomputing it cost ~40 us per step)
        self.solver.settings.preconditioner_reuse_on_update = True
        P = sp.diags(p_diag)
        rate = w.rate_hessian()
        if rate is not None:  # rows and columns of ``rate`` by axis, of z by stage
            by_axis = self._u_idx.T.ravel()
            r, c = np.nonzero(rate)
            P = P + sp.coo_matrix((rate[r, c], (by_axis[r], by_axis[c])), shape=(nz, nz))
        self._constant_data = (sp.csc_matrix(sp.triu(P)), G, h_l, h_u, x_l, x_u)
        self._is_setup = False
        self._status_map = {piqp.PIQP_SOLVED: QpStatus.SOLVED,
                            piqp.PIQP_MAX_ITER_REACHED: QpStatus.MAX_ITERATIONS,
                            piqp.PIQP_PRIMAL_INFEASIBLE: QpStatus.INFEASIBLE,
                            piqp.PIQP_DUAL_INFEASIBLE: QpStatus.INFEASIBLE}

    def _fill_equality(self, A: np.ndarray, B: np.ndarray, B_wrist: np.ndarray) -> None:
        values, N = self._eq_values, self.weights.horizon
        values[self._b_start:self._a_start] = np.tile(-B.ravel(), N)
        values[self._a_start:self._phi_start] = np.tile(-A.ravel(), N - 1)
        if self._phi_idx.size:  # the amplitudes act on the wrist's rows (tremor: not through the actuator)
            tremor = np.zeros((N, A.shape[0], self._phi_idx.size))
            tremor[:, :N_STATES] = self.weights.tremor_input(B_wrist)
            values[self._phi_start:] = -tremor.ravel()
        self._Aeq.data[:] = values[self._eq_order]

    def solve(self, A, B, x0, affine, reference, previous_input=(0.0, 0.0), actuator_torque=None) -> QpSolution:
        """Solve for the linear wrist model ``(A, B)``, initial state ``x0`` (4,), per-stage
        affine terms ``affine`` (N, 4), reference ``reference`` = r_1..r_N (N, 4), the
        command applied last ``previous_input`` = u_{-1} (N*m; used by the input-rate term and
        the actuator model) and, with an actuator lag in the set-up, the lag's torque now
        ``actuator_torque`` (N*m per axis; None: zero)."""
        start = time.perf_counter()
        B_wrist = B
        A, B, x0, affine = self.weights.augmented(A, B, x0, affine, previous_input, actuator_torque)
        self._fill_equality(A, B, B_wrist)
        b = np.array(affine, dtype=float)
        b[0] += A @ x0
        c = self._c
        c[self._wrist_idx] = -2.0 * self._cost_weights * reference
        if self.weights.input_rate_weights is not None:
            c[self._u_idx[0]] = self.weights.rate_linear(previous_input)
        if self._is_setup:
            self.solver.update(c=c, A=self._Aeq, b=b.ravel())
        else:
            P, G, h_l, h_u, x_l, x_u = self._constant_data
            self.solver.setup(P, c, self._Aeq, b.ravel(), G, h_l, h_u, x_l, x_u)
            self._is_setup = True
        status = self.solver.solve()
        solve_time = time.perf_counter() - start
        result = self.solver.result
        qp_status = self._status_map.get(status, QpStatus.NUMERICAL)
        if qp_status is not QpStatus.SOLVED:
            return QpSolution(None, None, None, qp_status, int(result.info.iter), solve_time)
        z = result.x
        return QpSolution(z[self._u_idx], z[self._wrist_idx], np.maximum(z[self._s_idx], 0.0),
                          qp_status, int(result.info.iter), solve_time,
                          z[self._phi_idx] if self._phi_idx.size else None)


class CvxpyQP:
    """The same QP in cvxpy (DPP: compiled once, parameters updated per solve)."""

    def __init__(self, weights: QpSetup, solver: str = "PIQP"):
        import cvxpy as cp

        self.weights = w = weights
        self.solver_name = solver
        # n model states (the wrist's, and the actuator's with a lag); cost and bounds on the wrist's
        N, n, nw, m = w.horizon, w.n_model_states, N_STATES, N_INPUTS
        self.A = cp.Parameter((n, n), name="A")
        self.B = cp.Parameter((n, m), name="B")
        self.x0 = cp.Parameter(n, name="x0")
        self.affine = cp.Parameter((n, N), name="affine")
        self.reference = cp.Parameter((nw, N), name="reference")
        self.X = cp.Variable((n, N + 1), name="x")
        self.U = cp.Variable((m, N), name="u")
        self.S = cp.Variable((nw, N), nonneg=True, name="slack")
        X1 = self.X[:nw, 1:]
        dynamics = self.A @ self.X[:, :-1] + self.B @ self.U + self.affine
        if w.n_amplitudes:
            # B J_k stacked by stage (n N x p): a parameter times the amplitude variable
            self.tremor_input = cp.Parameter((n * N, w.n_amplitudes), name="B_J_phi")
            self.phi = cp.Variable(w.n_amplitudes, name="phi")
            dynamics = dynamics + cp.reshape(self.tremor_input @ self.phi, (n, N), order="F")
        else:
            self.phi = None
        cost = (cp.sum_squares(cp.multiply(np.sqrt(w.stage_weights()).T, X1 - self.reference))
                + cp.sum_squares(cp.multiply(np.sqrt(w.input_weights)[:, None], self.U))
                + w.slack_linear * cp.sum(self.S) + w.slack_quadratic * cp.sum_squares(self.S))
        self.previous_input = cp.Parameter(m, name="u_previous")
        if w.input_rate_weights is not None:
            changes = self.U - cp.hstack([cp.reshape(self.previous_input, (m, 1), order="F"), self.U[:, :-1]])
            cost = cost + cp.sum_squares(cp.multiply(np.sqrt(w.input_rate_weights)[:, None], changes))
        if self.phi is not None:
            cost = cost + w.tremor_regularisation * cp.sum_squares(self.phi)
        constraints = [
            self.X[:, 0] == self.x0,
            self.X[:, 1:] == dynamics,
            self.U >= np.tile(w.torque_lower[:, None], (1, N)),
            self.U <= np.tile(w.torque_upper[:, None], (1, N)),
            X1 <= np.tile(w.state_upper[:, None], (1, N)) + self.S,
            X1 >= np.tile(w.state_lower[:, None], (1, N)) - self.S,
        ]
        self.problem = cp.Problem(cp.Minimize(cost), constraints)
        if not self.problem.is_dpp():
            raise AssertionError("the cvxpy MPC problem must be DPP")
        self._options = _cvxpy_options(solver, w.max_iterations)
        self._cp = cp

    def solve(self, A, B, x0, affine, reference, previous_input=(0.0, 0.0), actuator_torque=None) -> QpSolution:
        """Same arguments as ``PiqpSparseQP.solve``."""
        cp = self._cp
        start = time.perf_counter()
        w = self.weights
        if self.phi is not None:  # on the wrist's rows only (tremor: not through the actuator)
            tremor = np.zeros((w.horizon, w.n_model_states, w.n_amplitudes))
            tremor[:, :N_STATES] = w.tremor_input(B)
            self.tremor_input.value = tremor.reshape(-1, w.n_amplitudes)
        A, B, x0, affine = w.augmented(A, B, x0, affine, previous_input, actuator_torque)
        self.A.value, self.B.value, self.x0.value = A, B, x0
        self.previous_input.value = np.asarray(previous_input, dtype=float)
        self.affine.value = np.asarray(affine, dtype=float).T
        self.reference.value = np.asarray(reference, dtype=float).T
        try:
            self.problem.solve(solver=self.solver_name, **self._options)
            status = self.problem.status
        except cp.error.SolverError:
            status = "solver_error"
        solve_time = time.perf_counter() - start
        stats = self.problem.solver_stats
        iterations = int(stats.num_iters) if stats is not None and stats.num_iters is not None else 0
        if status != cp.OPTIMAL:
            qp_status = {cp.INFEASIBLE: QpStatus.INFEASIBLE, cp.UNBOUNDED: QpStatus.INFEASIBLE,
                         cp.USER_LIMIT: QpStatus.MAX_ITERATIONS}.get(status, QpStatus.NUMERICAL)
            return QpSolution(None, None, None, qp_status, iterations, solve_time)
        return QpSolution(self.U.value.T.copy(), self.X.value[:N_STATES, 1:].T.copy(),
                          np.maximum(self.S.value.T, 0.0), QpStatus.SOLVED, iterations, solve_time,
                          None if self.phi is None else self.phi.value.copy())


class DaqpCondensedQP:
    """The QP condensed onto the inputs (and the BMFLC amplitudes) and solved by DAQP.

    With ``e'_0 = e_0 + A x0`` and ``e'_k = e_k`` otherwise,
    ``x_{k+1} = sum_{j<=k} A^{k-j} (B u_j + e'_j)``, i.e. ``X = G z + c`` with ``T`` the block
    lower-triangular Toeplitz matrix of the powers ``A^{k-j}``, ``G = T [I_N (x) B, BJ]`` and
    ``c = T e'``. Substituting gives ``min 1/2 z'Hz + f'z`` with
    ``H = 2 (G'WG + diag(R, ..., R, S))`` and ``f = 2 G'W (c - r)``; the torque bounds stay
    hard and ``X_l - c <= G z <= X_u - c`` are soft rows. ``z`` holds the inputs by axis,
    ``[u_rud,0..N-1, u_fe,0..N-1, phi]``, so that the Toeplitz blocks copy in runs of N.

    DAQP gets the QP in its least-distance form: with ``H = L'L`` (Cholesky) and ``y = L z``,
    ``min 1/2 |y|^2 + (L^-T f)'y`` over the same bounds on ``[L^-1 (input rows); G L^-1] y``.
    DAQP would factorise H and form ``G L^-1`` itself, in plain loops; A and B change every
    step, so that work cannot be reused, and LAPACK and BLAS do it faster (timeit here: 84 us
    for DAQP's update with H and A against 33 us for Cholesky, inverse, product and DAQP's
    update of the least-distance form). DAQP's Hessian is then the identity, set up once with
    every index, weight, bound and flag; each step updates its linear cost, rows and bounds and
    starts from the previous working set.

    With ``kernels`` ``"c"`` (or ``"auto"`` where a C compiler is found) the condensing runs
    compiled (``controller_fmu.kernels``): the same quantities from forward and backward
    recursions over the stages instead of the Toeplitz products, ``_condense_numpy`` and
    ``_recover_numpy`` being the reference they are tested against; ``fuse`` and
    ``solve_from_state`` do the linearisation and discretisation of a tabulated model in the
    same compiled call.
    """

    def __init__(self, weights: QpSetup, kernels: str = "auto"):
        import daqp
        from scipy.linalg.lapack import dpotrf, dtrtri  # here, not in the first (timed) solve

        from controller_fmu.kernels import CondensingKernel, load as load_kernels

        self._dpotrf, self._dtrtri = dpotrf, dtrtri
        self.weights = w = weights
        N, n, m, n_phi = w.horizon, N_STATES, N_INPUTS, w.n_amplitudes
        self._n_inputs, n_z = N * m, N * m + n_phi
        # S_k = A^k [I, B] for k = 0..N-1, and in ``_blocks[a, c, t]`` the entry (a, c) of
        # S_{N-1-t} ahead of N - 1 zeros, so that block (k, j) of [T, I_N (x) B], which is
        # S_{k-j} (zero for j > k), is the strided view ``_toeplitz[k, a, c, j]``
        self._powers = np.zeros((N, n, n + m))
        self._powers[0, :, :n] = np.eye(n)
        self._blocks = np.zeros((n, n + m, 2 * N - 1))
        item = self._blocks.strides[2]
        self._toeplitz = np.lib.stride_tricks.as_strided(
            self._blocks[:, :, N - 1:], shape=(N, n, n + m, N),
            strides=(-item, *self._blocks.strides[:2], item), writeable=False)
        self._G = np.zeros((N * n, n_z))
        self._G_inputs = np.reshape(self._G[:, :N * m], (N, n, m, N), copy=False)
        self._T = np.zeros((N * n, n * N))  # columns by (state, stage), as e'.T.ravel()
        self._T_blocks = np.reshape(self._T, (N, n, n, N), copy=False)
        self._weights = 2.0 * w.stage_weights().ravel()  # the 2 of H and f folded in
        self._cost_inputs = 2.0 * np.concatenate([np.repeat(w.input_weights, N),
                                                  np.full(n_phi, w.tremor_regularisation)])
        self._rate_hessian = w.rate_hessian()   # on the inputs, by axis as z
        self._x_lower, self._x_upper = np.tile(w.state_lower, N), np.tile(w.state_upper, N)
        self._lower = np.concatenate([np.repeat(w.torque_lower, N), self._x_lower])
        self._upper = np.concatenate([np.repeat(w.torque_upper, N), self._x_upper])
        self._rows = np.zeros((N * (m + n), n_z))
        self._sense = np.concatenate([np.zeros(N * m), np.full(N * n, DAQP_SOFT)]).astype(np.int32)
        self.solver = daqp.Model()
        self.solver.settings = {"iter_limit": w.max_iterations}
        self._is_setup = False
        library = load_kernels(kernels)
        self._kernel = None if library is None else CondensingKernel(
            library, N, w.tremor_regressors, self._weights, self._cost_inputs, self._rate_hessian,
            np.zeros(2) if w.input_rate_weights is None else w.input_rate_weights,
            self._x_lower, self._x_upper, self._rows, self._lower, self._upper, w.actuator)
        # the actuator lag (numpy path): the commands' map onto the mean torques, by axis as z
        self._command_map = None if w.actuator is None else np.kron(np.eye(m), w.actuator.command_map(N))

    def _fill_blocks(self, A: np.ndarray, B: np.ndarray) -> None:
        """S_k for k = 0..N-1 by doubling, ceil(log2 N) batched products each filling f more
        from the f known ones as ``S_{f+i} = A^f S_i``; then into ``_blocks``."""
        S, N = self._powers, self.weights.horizon
        S[0, :, N_STATES:] = B
        filled, A_filled = 1, A
        while filled < N:
            count = min(filled, N - filled)
            np.matmul(A_filled, S[:count], out=S[filled:filled + count])
            filled += count
            if filled < N:
                A_filled = A_filled @ A_filled
        self._blocks[:, :, N - 1::-1] = S.transpose(1, 2, 0)

    def solve(self, A, B, x0, affine, reference, previous_input=(0.0, 0.0), actuator_torque=None) -> QpSolution:
        """Same arguments as ``PiqpSparseQP.solve``."""
        start = time.perf_counter()
        condense = self._condense_numpy if self._kernel is None else self._kernel.condense
        torque = (0.0, 0.0) if actuator_torque is None else actuator_torque
        if not condense(A, B, x0, affine, reference, previous_input, torque):  # H >= 2 R > 0: only broken data
            return QpSolution(None, None, None, QpStatus.NUMERICAL, 0, time.perf_counter() - start)
        return self._solve_condensed(start)

    def fuse(self, model, sample_time: float, tremor_hold: str, plausible_box) -> bool:
        """Let ``solve_from_state`` linearise ``model`` itself in the compiled condensing
        call (forward Euler over ``sample_time``, the tremor held as ``tremor_hold`` says, a
        state outside ``plausible_box`` = (lower, upper) refused): possible with the compiled
        kernels and a tabulated model with its compiled table; returns whether it is."""
        table = getattr(model, "compiled_table", None)
        if self._kernel is None or table is None:
            return False
        self._kernel.bind(table, sample_time, tremor_hold == FIRST_ORDER, *plausible_box)
        return True

    def solve_from_state(self, x0, previous_input, reference, tremor, bias, actuator_torque=(0.0, 0.0)) -> QpSolution:
        """The QP of one MPC step from its inputs (after ``fuse``): the state ``x0`` (4,),
        the command applied last (2,), the reference rows r_1..r_N (N, 4), the tremor
        forecast for t + h .. t + N h (N, 2) and the bias held over the horizon (2,), all in
        the SI units of ``controller.MpcCore.make_step``, and the actuator lag's torque now
        (2,; used with a lag in the set-up). The same QP as ``solve`` on
        ``model.discretize`` and ``controller.stage_tremor``; ``solve_time`` includes the
        linearisation. Status ``INVALID_STATE`` (nothing solved) for a state outside the
        plausible box; a non-finite preview or bias is a ValueError."""
        start = time.perf_counter()
        code = self._kernel.linearise_and_condense(x0, previous_input, reference, tremor, bias, actuator_torque)
        if code:
            if code == 3:
                raise ValueError("reference and tremor previews and the disturbance estimate must be finite "
                                 "(rad, rad/s, N*m)")
            status = QpStatus.INVALID_STATE if code == 4 else QpStatus.NUMERICAL
            return QpSolution(None, None, None, status, 0, time.perf_counter() - start)
        return self._solve_condensed(start)

    def _solve_condensed(self, start: float) -> QpSolution:
        """DAQP's update and solve of the least-distance form just condensed, and the plan."""
        linear, lower, upper = self._linear_form()
        if self._is_setup:
            # no sense given: DAQP starts from the working set of the previous solve
            self.solver.update(f=linear, A=self._rows, bupper=upper, blower=lower)
        else:
            self.solver.setup(np.eye(self._rows.shape[1]), linear, self._rows, upper, lower, self._sense)
            self._set_slack_penalty()
            self._is_setup = True
        y, _, exitflag, info = self.solver.solve()
        solve_time = time.perf_counter() - start
        iterations = int(info["iterations"])
        if exitflag <= 0:
            status = _DAQP_STATUS.get(exitflag, QpStatus.NUMERICAL)
            return QpSolution(None, None, None, status, iterations, solve_time)
        z, X, slack = self._recover_numpy(y) if self._kernel is None else self._kernel.recover(y)
        N, nu = self.weights.horizon, self._n_inputs
        return QpSolution(z[:nu].reshape(N_INPUTS, N).T, X.reshape(N, N_STATES), slack.reshape(N, N_STATES),
                          QpStatus.SOLVED, iterations, solve_time,
                          z[nu:] if self.weights.n_amplitudes else None)

    def _linear_form(self):
        """(linear cost, lower, upper) of the least-distance form just condensed."""
        linear = self._linear if self._kernel is None else self._kernel.linear
        return linear, self._lower, self._upper

    def _condense_numpy(self, A, B, x0, affine, reference, previous_input, actuator_torque=(0.0, 0.0)) -> bool:
        """The numpy reference of the compiled ``condense`` (controller_fmu/mpc_kernels.c):
        fills the least-distance rows and bounds, ``_linear``, ``_c`` and ``_L_inv``; False
        when the Hessian is not positive definite."""
        dpotrf, dtrtri = self._dpotrf, self._dtrtri
        w, nu, n = self.weights, self._n_inputs, N_STATES
        N = w.horizon
        self._fill_blocks(A, B)
        self._G_inputs[...] = self._toeplitz[:, :, n:]
        self._T_blocks[...] = self._toeplitz[:, :, :n]
        G = self._G
        if w.n_amplitudes:  # T times the B J_k stacked by (state, stage), as T's columns
            G[:, nu:] = self._T @ w.tremor_input(B).transpose(1, 0, 2).reshape(n * N, -1)
        e = np.array(affine, dtype=float)
        if self._command_map is not None:  # the wrist driven by the mean torques M u + v_free
            G[:, :nu] = G[:, :nu] @ self._command_map
            e += w.actuator.free_response(actuator_torque, previous_input, N) @ B.T
        e[0] += A @ x0
        c = self._T @ e.T.ravel()
        WG = self._weights[:, None] * G
        H = G.T @ WG
        H.flat[::H.shape[0] + 1] += self._cost_inputs
        linear = WG.T @ (c - np.ravel(reference))
        if self._rate_hessian is not None:
            H[:nu, :nu] += self._rate_hessian
            linear[[0, N]] += w.rate_linear(previous_input)   # u_rud,0 and u_fe,0
        L, failed = dpotrf(H, lower=0, clean=1, overwrite_a=1)  # upper: H = L'L
        if not failed:
            L_inv, failed = dtrtri(L, lower=0, overwrite_c=1)
        if failed:
            return False
        rows = self._rows
        rows[:nu] = L_inv[:nu]
        np.matmul(G, L_inv, out=rows[nu:])
        self._linear, self._c, self._L_inv = L_inv.T @ linear, c, L_inv
        self._lower[nu:] = self._x_lower - c
        self._upper[nu:] = self._x_upper - c
        return True

    def _recover_numpy(self, y):
        """The numpy reference of the compiled ``recover``: (z, X, slack) from DAQP's ``y``."""
        z = self._L_inv @ y
        X = self._rows[self._n_inputs:] @ y + self._c
        slack = np.maximum(np.maximum(X - self._x_upper, self._x_lower - X), 0.0)
        return z, X, slack

    def _set_slack_penalty(self) -> None:
        """DAQP penalises a soft row's violation v by ``w v + v^2 / (2 rho)`` in the units of
        the row (tests/unit/test_controller_daqp.py checks it against the sparse path's explicit
        slacks with an inexact penalty), so
        ``w = rho_linear`` and ``rho = 1 / (2 sigma)`` give the sparse path's penalty; the
        values on the hard torque rows are unused."""
        count = self._sense.size
        reciprocal = np.full(count, 0.5 / self.weights.slack_quadratic)
        linear = np.full(count, self.weights.slack_linear)
        self.solver.soft_weights(rho_l=reciprocal, rho_u=reciprocal, w_l=linear, w_u=linear)


def _cvxpy_options(solver: str, max_iterations: int) -> dict:
    """Solver options that make the cvxpy path as tight as the PIQP-direct one."""
    if solver == "PIQP":
        return {"max_iter": max_iterations, "eps_rel": PIQP_EPS_REL}
    if solver == "OSQP":  # first order: many cheap iterations, and only to about 1e-2 N*m here
        return {"max_iter": 200 * max_iterations, "eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True}
    if solver == "CLARABEL":
        return {"max_iter": max_iterations, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
    raise ValueError(f"cvxpy_solver must be one of 'PIQP', 'OSQP', 'CLARABEL', got {solver!r}")


def make_qp(settings):
    """The QP backend named by ``settings.solver`` (and ``cvxpy_solver``)."""
    weights = QpSetup.from_settings(settings)
    if settings.solver == "piqp":
        return PiqpSparseQP(weights)
    if settings.solver == "cvxpy":
        return CvxpyQP(weights, settings.cvxpy_solver)
    if settings.solver == "daqp":
        return DaqpCondensedQP(weights, settings.kernels)
    raise ValueError(f"solver must be one of 'piqp', 'cvxpy', 'daqp', got {settings.solver!r}")
