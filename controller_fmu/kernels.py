"""The controller's compiled kernels: ``mpc_kernels.c`` built with the system's C compiler at
first use, cached by the hash of its source, and called through ctypes.

What runs in C (each the form of a numpy reference kept beside it and compared with it by
tests/unit/test_controller_kernels.py): the tabulated models' terms and Jacobians, the
condensing of the DAQP backend, and both in one call with the discretisation and the stage
tremor (``CondensingKernel.linearise_and_condense``, the controller's fused step). A controller step's own arithmetic is small (about 0.1 M
multiply-adds with N = 20); in numpy it costs some forty array operations of a few
microseconds each, mostly the cost of the calls themselves.

``kernels`` (the controller setting of that name) picks the implementation:

* ``"c"``: compiled; an error if that is impossible (no compiler, a failing build);
* ``"numpy"``: the numpy references;
* ``"auto"`` (default): compiled when a C compiler is found, else numpy with a warning.

The library is built and cached by ``cosim_common.compiled.build_library`` (keyed by the
hash of the source and of the compiler command).
"""
from __future__ import annotations

import ctypes
import functools
import warnings
from pathlib import Path

import numpy as np

from controller_fmu.settings import KERNELS
from cosim_common.compiled import SHARED_FLAGS, build_library

SOURCE = Path(__file__).with_name("mpc_kernels.c")
_P = ctypes.c_void_p
_D = ctypes.c_double


class KernelBuildError(RuntimeError):
    """The compiled kernels could not be built or loaded (``kernels = "c"``)."""


@functools.lru_cache(maxsize=1)
def _build() -> ctypes.CDLL:
    """The loaded library, built first if this source has no cached build; raises
    ``KernelBuildError``."""
    library = build_library(SOURCE, SHARED_FLAGS, KernelBuildError)
    library.tabulated_terms.argtypes = [_P, *([_D] * 8), ctypes.c_int, _P]
    library.tabulated_terms.restype = ctypes.c_int
    library.condense.argtypes = [_P, _P]
    library.condense.restype = ctypes.c_int
    library.recover.argtypes = [_P, _P]
    library.recover.restype = None
    library.linearise_and_condense.argtypes = [_P, _P, _P, _P]
    library.linearise_and_condense.restype = ctypes.c_int
    return library


def load(kernels: str) -> ctypes.CDLL | None:
    """The compiled library for the setting ``kernels`` (see the module docstring), or None
    for the numpy references."""
    if kernels not in KERNELS:
        raise ValueError(f"kernels must be one of {', '.join(map(repr, KERNELS))}, got {kernels!r}")
    if kernels == "numpy":
        return None
    try:
        return _build()
    except KernelBuildError as exc:
        if kernels == "c":
            raise
        warnings.warn(f"the controller runs its numpy kernels (slower): {exc}", RuntimeWarning, stacklevel=2)
        return None


def address(array: np.ndarray) -> int:
    """The data address of a C-contiguous float64 or int32 buffer (checked: the kernels
    read it as such for the buffer's lifetime)."""
    if not array.flags.c_contiguous or array.dtype not in (np.float64, np.int32):
        raise ValueError("kernel buffers must be C-contiguous float64 or int32 arrays")
    return array.ctypes.data


class TableKernel:
    """``tabulated_terms`` bound to one ``PatchedSurface`` (packed once; see the C file for
    the layout)."""

    def __init__(self, library: ctypes.CDLL, table):
        ex, ey = table.edges
        points = table.surfaces[0][0].coefficients.shape[0]
        patches = [surface.coefficients for row in table.surfaces for surface in row]
        if any(c.shape != (points, points, 16) for c in patches):
            raise ValueError("the compiled kernel needs sixteen terms and one node count on every patch")
        self._table = np.concatenate([[len(ex), len(ey), points], ex, ey, *(c.ravel() for c in patches)])
        self._out = np.zeros(36)
        self.address = address(self._table)   # of the packed table, for ``CondensingKernel.bind``
        self._function = functools.partial(library.tabulated_terms, self.address)
        self._out_address = address(self._out)

    def __call__(self, x, u, tau, jacobians: bool) -> np.ndarray:
        """``TabulatedModel._evaluate``: f (4,), or with ``jacobians`` the flat [A, B, E, K]."""
        if self._function(float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(u[0]), float(u[1]),
                          float(tau[0]), float(tau[1]), int(jacobians), self._out_address):
            raise ValueError("broken Chebyshev table")
        return self._out[:36 if jacobians else 4].copy()

    def terms(self, q) -> np.ndarray:
        """The sixteen configuration terms at the wrist angles ``q`` (the table's order)."""
        if self._function(float(q[0]), float(q[1]), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2, self._out_address):
            raise ValueError("broken Chebyshev table")
        return self._out[:16].copy()


class CondensingKernel:
    """``condense``, ``linearise_and_condense`` and ``recover`` of the C file on buffers
    allocated once for one QP (the DAQP backend's least-distance form,
    ``controller_fmu.qp.DaqpCondensedQP``).

    Args:
        library: the compiled kernels (``load``).
        horizon: N; ``regressors``: the BMFLC regressors (N, 2, p) or None.
        weights: 2 x the stage weights (N * 4,); ``cost``: the diagonal added to H (N * 2 + p,).
        rate_hessian: the input-rate term's Hessian on the inputs (N * 2, N * 2) or None,
            ``rate_weights`` its R_d (2,).
        state_lower, state_upper: the soft state bounds (N * 4,).
        rows, lower, upper: the least-distance rows (N * 6, N * 2 + p) and their bounds (N * 6,),
            which ``condense`` fills (the torque bounds' entries of lower, upper are left as set).
        actuator: the ``ActuatorLag`` between the commands and the wrist, or None (ideal).

    The weights must be those of ``QpSetup.stage_weights`` (Q at every stage but the last):
    the inputs' Hessian block is summed along its Toeplitz diagonals.
    """

    def __init__(self, library: ctypes.CDLL, horizon: int, regressors, weights, cost, rate_hessian, rate_weights,
                 state_lower, state_upper, rows, lower, upper, actuator=None):
        N, n_phi = horizon, 0 if regressors is None else regressors.shape[2]
        nz, nx = 2 * N + n_phi, 4 * N
        f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)
        self.A, self.B, self.x0 = np.zeros((4, 4)), np.zeros((4, 2)), np.zeros(4)
        self.affine, self.reference, self.previous = np.zeros((N, 4)), np.zeros((N, 4)), np.zeros(2)
        self.G_transposed, self.c, self.linear = np.zeros((nz, nx)), np.zeros(nx), np.zeros(nz)
        self.H, self.R, self.R_inverse = np.zeros((nz, nz)), np.zeros((nz, nz)), np.zeros((nz, nz))
        self.y, self.z, self.X, self.slack = np.zeros(nz), np.zeros(nz), np.zeros(nx), np.zeros(nx)
        self.rows, self.lower, self.upper = rows, lower, upper
        scratch = [np.zeros(N * 4 * max(n_phi, 1)), np.zeros(N * 4)]  # B J_k, the backward recursion
        constants = [f64(weights), f64(cost), f64(np.zeros(1) if rate_hessian is None else rate_hessian),
                     f64(rate_weights), f64(np.zeros(1) if regressors is None else regressors),
                     f64(state_lower), f64(state_upper)]
        if rows.shape != (N * 6, nz) or lower.shape != (N * 6,) or upper.shape != (N * 6,):
            raise ValueError("least-distance buffers of the wrong shape")
        stage_weights = np.reshape(weights, (N, 4))
        if not (stage_weights[:-1] == stage_weights[0]).all():
            raise ValueError("the condensing kernel needs one weight vector for stages 1..N-1")
        # linearise_and_condense: the tremor preview, the bias, the plausible state box, the
        # continuous linearisation and [x0, u_{-1}, h]
        self.tremor, self.bias, self.continuous = np.zeros((N, 2)), np.zeros(2), np.zeros(36)
        self.box_lower, self.box_upper = np.full(4, -np.inf), np.full(4, np.inf)
        self.state = np.zeros(7)
        # the actuator lag: its six coefficients, the mean torques after a unit command and a_0
        lag = np.zeros(6) if actuator is None else f64([actuator.decay, actuator.from_previous,
                                                        actuator.from_command, actuator.mean_torque,
                                                        actuator.mean_previous, actuator.mean_command])
        lag_response = np.zeros(N) if actuator is None else f64(actuator.impulse_response(N))
        self.actuator_torque = np.zeros(2)
        buffers = [self.A, self.B, self.x0, self.affine, self.reference, self.previous, *constants,
                   self.G_transposed, self.c, self.H, self.R, self.R_inverse, rows, self.linear, lower, upper,
                   self.y, self.z, self.X, self.slack, *scratch,
                   self.tremor, self.bias, self.box_lower, self.box_upper, self.continuous,
                   lag, lag_response, self.actuator_torque]
        self._keep = buffers  # the C side holds their addresses
        self._pointers = np.array([address(b) for b in buffers], dtype=np.uintp)
        self._dims = np.array([N, n_phi, rate_hessian is not None, 0, actuator is not None], dtype=np.int32)
        self._library = library
        self._condense = functools.partial(library.condense, self._pointers.ctypes.data, address(self._dims))
        self._recover = functools.partial(library.recover, self._pointers.ctypes.data, address(self._dims))
        self._linearise_and_condense = None

    def condense(self, A, B, x0, affine, reference, previous_input, actuator_torque=(0.0, 0.0)) -> bool:
        """Fill rows, linear, lower, upper (and c, R_inverse) for one step; False when the
        Hessian is not positive definite. ``actuator_torque``: the lag's a_0 (used with one)."""
        self.actuator_torque[...] = actuator_torque
        self.A[...] = A
        self.B[...] = B
        self.x0[...] = x0
        self.affine[...] = affine
        self.reference[...] = reference
        self.previous[...] = previous_input
        return self._condense() == 0

    def bind(self, table: TableKernel, sample_time: float, first_order_hold: bool, state_lower, state_upper) -> None:
        """Prepare ``linearise_and_condense`` for the tabulated model of ``table``, forward
        Euler over ``sample_time`` (s), the tremor held as a ramp (``first_order_hold``) or
        not, and the plausible state box ``state_lower`` .. ``state_upper``."""
        self._dims[3] = bool(first_order_hold)
        self.box_lower[...], self.box_upper[...] = state_lower, state_upper
        self.state[6] = sample_time
        self._table = table   # its packed table must live as long as this binding
        self._linearise_and_condense = functools.partial(
            self._library.linearise_and_condense, self._pointers.ctypes.data, address(self._dims), table.address,
            address(self.state))

    def linearise_and_condense(self, x0, previous_input, reference, tremor, bias, actuator_torque=(0.0, 0.0)) -> int:
        """Linearise, discretise and condense for one step (after ``bind``): fills what
        ``condense`` fills. Returns 0, or the C function's failure code: 1 H not positive
        definite, 2 a broken table, 3 a non-finite preview or bias, 4 a state outside the
        plausible box."""
        self.actuator_torque[...] = actuator_torque
        state = self.state
        state[:4] = x0
        state[4:6] = previous_input
        self.reference[...] = reference
        self.tremor[...] = tremor
        self.bias[...] = bias
        return self._linearise_and_condense()

    def recover(self, y):
        """(z, X, slack) of DAQP's solution ``y``: the decision variables, the planned states
        (N * 4,) and their bound violations, as new arrays."""
        self.y[...] = y
        self._recover()
        return self.z.copy(), self.X.copy(), self.slack.copy()
