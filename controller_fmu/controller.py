"""The wrist controllers: successive-linearisation MPC (thesis 3.1.2-3.2.1) and PD + gravity
feed-forward (3.2.3), each set up once and then stepped with ``make_step`` (do-mpc style).

Safety rules that hold in every mode and on every path:

* the command is always clipped to the torque limits;
* a non-finite state, or one no wrist can be in (outside the settings'
  ``plausible_state_box``: a sensor fault), holds the last command (status ``INVALID_STATE``, ``fallback_active``);
* a QP that returns a non-finite plan counts as a numerical failure, and the QP is set up
  afresh (its warm start may hold the bad data), so one bad sample never poisons later steps;
* MPC: if the QP fails or its solution comes later than ``time_budget``, the previous plan,
  shifted by the number of samples since it was computed, is applied (``fallback_active``);
  with no plan yet, the last command is held.

Timing convention of the previews (``docs/signals.md``): row ``k-1`` of ``reference`` and
``tremor`` is the value at ``t + k h``, k = 1..N. The reference rows are x_1^des..x_N^des of
eq. 3.12. The stage j covers the step t+jh -> t+(j+1)h, over which the plant holds the tremor
torque as ``tremor_hold`` says: its start value (``zero_order``) or the mean of its start and end
values (``first``, a ramp). The contract has no sample for t itself, so it is extrapolated
linearly from the first two forecasts (``stage_tremor``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from controller_fmu.actuator_model import ActuatorLag
from controller_fmu.model import N_INPUTS, N_STATES
from cosim_common.contract import FIRST_ORDER
from controller_fmu.nominal_model import nominal_model_from_settings
from controller_fmu.qp import QpSolution, QpStatus, make_qp
from controller_fmu.settings import ControllerSettings




@dataclass(frozen=True)
class ControlStep:
    """The result of one controller step.

    Attributes:
        u: torque command [RUD, FE] (N*m), inside the torque limits.
        status: ``QpStatus`` of this step.
        iterations: QP iterations (0 without a QP).
        solve_time: wall time of the QP update + solve (s; 0 without a QP); in the fused
            step (``MpcCore``'s ``fuse_step``) the linearisation is part of it.
        slack_max: largest state-bound violation in the plan (rad or rad/s; 0 without one).
        fallback_active: True when the command is not this step's optimal solution.
        plan: this step's QP solution (MPC mode), for diagnostics and tests.
        warning: a message for the log when the step had to fall back, else "".
    """

    u: np.ndarray
    status: QpStatus
    iterations: int = 0
    solve_time: float = 0.0
    slack_max: float = 0.0
    fallback_active: bool = False
    plan: QpSolution | None = None
    warning: str = ""


class _SafeCommand:
    """Clipping and the last applied command, shared by both controllers."""

    def __init__(self, settings: ControllerSettings):
        self.lower, self.upper = settings.torque_bounds
        self.plausible_lower, self.plausible_upper = settings.plausible_state_box
        self.last = np.zeros(N_INPUTS)

    def state_fault(self, x0: np.ndarray) -> bool:
        """True when ``x0`` is not a usable wrist state (wrong shape, non-finite, implausible):
        beyond the plausible box the soft-bounded QP needs ever more active-set changes and
        interior-point solvers report it infeasible."""
        # one reduction: NaN fails both comparisons, and the box is finite
        return x0.shape != (N_STATES,) or not ((x0 >= self.plausible_lower) & (x0 <= self.plausible_upper)).all()

    def apply(self, u) -> np.ndarray:
        self.last = np.minimum(np.maximum(np.asarray(u, dtype=float), self.lower), self.upper)
        return self.last

    def hold_for_invalid_state(self, t: float, x0) -> ControlStep:
        return ControlStep(self.last.copy(), QpStatus.INVALID_STATE, fallback_active=True,
                           warning=f"t={t:g} s: state {np.asarray(x0).tolist()} (rad, rad/s) is non-finite "
                                   f"or outside the plausible box {np.round(self.plausible_lower, 3).tolist()} .. "
                                   f"{np.round(self.plausible_upper, 3).tolist()}: holding the last command "
                                   f"{self.last.tolist()} N*m")


def stage_tremor(tremor: np.ndarray, hold: str) -> np.ndarray:
    """The tremor torque (N*m) each stage j = 0..N-1 of the prediction should carry, from
    the forecast rows for t + h .. t + N h: the value at t + j h (``hold = "zero_order"``), or the
    mean over the step of a ramp through t + j h and t + (j+1) h (``"first_order"``). The value at
    t is extrapolated linearly; a quadratic extrapolation would be exact to a higher order on
    a smooth forecast but amplifies a noisy one (a network's) 4.4-fold rather than 2.2-fold."""
    tremor = np.asarray(tremor, dtype=float)
    start = 2.0 * tremor[0] - tremor[1] if len(tremor) > 1 else tremor[0]
    stages = np.empty_like(tremor)                # the samples t, t + h, .., t + (N-1) h
    stages[0], stages[1:] = start, tremor[:-1]
    if hold == FIRST_ORDER:
        stages += tremor                          # + t + h, .., t + N h: the mean of each ramp
        stages *= 0.5
    return stages


def predict_state(model, x0, u, tremor: np.ndarray, h: float, hold: str, now=None) -> np.ndarray:
    """The state at t + h predicted from ``x0`` at t with the nominal ``model`` (RK4, one
    step): the command ``u`` held, the tremor torque as the plant holds it over the step
    (``hold``): from ``now`` (the forecast of t made one step earlier, N*m) to the forecast
    row for t + h; without ``now``, the value at t is extrapolated (see ``stage_tremor``)."""
    start = now if now is not None else (2.0 * tremor[0] - tremor[1] if len(tremor) > 1 else tremor[0])
    end = tremor[0] if hold == FIRST_ORDER else start
    x0 = np.asarray(x0, dtype=float)
    k1 = model.dynamics(x0, u, start)
    k2 = model.dynamics(x0 + 0.5 * h * k1, u, 0.5 * (start + end))
    k3 = model.dynamics(x0 + 0.5 * h * k2, u, 0.5 * (start + end))
    k4 = model.dynamics(x0 + h * k3, u, end)
    return x0 + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def shift_preview(preview: np.ndarray) -> np.ndarray:
    """A preview for t + h .. t + N h as seen one step later (rows for t + 2h .. t + N h,
    the last row held for t + (N + 1) h, which is not known yet)."""
    return np.vstack([preview[1:], preview[-1:]])


def _check_previews(reference: np.ndarray, tremor: np.ndarray, horizon: int) -> None:
    if reference.shape != (horizon, N_STATES):
        raise ValueError(f"reference preview must have shape ({horizon}, {N_STATES}), got {reference.shape}")
    if tremor.shape != (horizon, N_INPUTS):
        raise ValueError(f"tremor preview must have shape ({horizon}, {N_INPUTS}), got {tremor.shape}")
    if not (np.isfinite(reference).all() and np.isfinite(tremor).all()):
        raise ValueError("reference and tremor previews must be finite (rad, rad/s, N*m)")


def _finite_bias(bias) -> np.ndarray:
    bias = np.asarray(bias, dtype=float)
    if bias.shape != (N_INPUTS,) or not np.isfinite(bias).all():
        raise ValueError(f"the disturbance estimate must be 2 finite torques [RUD, FE] (N*m), got {bias.tolist()}")
    return bias


class MpcCore:
    """Successive-linearisation MPC: linearise at the current state and the last command,
    discretise (Euler or ZOH), solve the soft-bounded QP, apply its first input.

    Args:
        settings: the controller's settings (``mode = "mpc"``).
        fuse_step: where the step allows it (the DAQP path with compiled kernels, a tabulated
            nominal model, forward Euler), linearise, discretise, add the tremor and condense
            in one compiled call (``DaqpCondensedQP.solve_from_state``); False: the step in
            separate parts (``NominalModel.discretize``, ``stage_tremor``,
            ``DaqpCondensedQP.solve``), the same QP, which the tests compare it with.
    """

    def __init__(self, settings: ControllerSettings | None = None, fuse_step: bool = True):
        self.settings = settings if settings is not None else ControllerSettings()
        self.settings.validate_or_raise()
        if self.settings.mode != "mpc":
            raise ValueError(f"MpcCore needs mode 'mpc', got {self.settings.mode!r}")
        self.model = nominal_model_from_settings(self.settings)
        self.command = _SafeCommand(self.settings)
        self._fuse_step = fuse_step
        self.qp, self.fused = self._make_qp()
        self._plan: np.ndarray | None = None   # last optimal input sequence (N, 2)
        self._plan_age = 0                     # samples since it was computed
        # with actuator_model = "lag": the lag's torque at the next step's time, run open-loop
        # on the commands this controller applied (the model the QP predicts with); and the
        # joint torque the model expects over the step of the last command (its mean; the
        # command itself with the ideal actuator)
        self.actuator = ActuatorLag.from_settings(self.settings)
        self.actuator_torque = np.zeros(N_INPUTS)
        self.applied_torque = np.zeros(N_INPUTS)

    def _make_qp(self):
        """A fresh QP of the settings' backend, and whether its step is fused (``fuse_step``)."""
        s = self.settings
        qp = make_qp(s)
        fused = (self._fuse_step and s.discretisation == "euler" and hasattr(qp, "fuse")
                 and qp.fuse(self.model, s.sample_time, s.tremor_hold, s.plausible_state_box))
        return qp, fused

    def checkpoint(self):
        """What ``make_step`` changes, for ``restore`` (to redo a step at the same time)."""
        return (self.command.last.copy(), self._plan, self._plan_age, self.actuator_torque.copy(),
                self.applied_torque.copy())

    def restore(self, checkpoint) -> None:
        last, self._plan, self._plan_age, torque, applied = checkpoint
        self.command.last = last.copy()
        self.actuator_torque, self.applied_torque = torque.copy(), applied.copy()

    def warm_up(self) -> float:
        """Import, allocate and run every part of a step once on a throwaway QP of the same
        backend (this controller's QP keeps its first set-up for real data and its warm
        start), so that the first real step costs what the others do; returns the seconds
        spent. Call it before a real-time clock starts (the FMU does, at initialisation)."""
        start = time.perf_counter()
        s = self.settings
        x0, tremor, reference = np.zeros(N_STATES), np.zeros((s.horizon, N_INPUTS)), np.zeros((s.horizon, N_STATES))
        qp, fused = self._make_qp()
        if fused:
            qp.solve_from_state(x0, self.command.last, reference, tremor, np.zeros(N_INPUTS), self.actuator_torque)
        else:
            lin = self.model.discretize(x0, self.command.last, s.sample_time, s.discretisation)
            affine = lin.K + stage_tremor(tremor, s.tremor_hold) @ lin.E.T
            qp.solve(lin.A, lin.B, x0, affine, reference, self.command.last, self.actuator_torque)
        return time.perf_counter() - start

    def make_step(self, t: float, x0, reference, tremor=None, bias=None) -> ControlStep:
        """The command at time ``t`` (s) from the state ``x0`` = [q_rud, q_fe, dq_rud, dq_fe]
        (rad, rad/s) at t, ``reference`` (N, 4) = x_1^des..x_N^des, the predicted tremor
        torque ``tremor`` (N, 2) N*m (None: no predictor, zero) for t + h .. t + N h and the
        estimated slow disturbance torque ``bias`` [RUD, FE] (N*m at the wrist joints; used
        with ``disturbance_compensation``, held over the horizon: the offset-free model).
        The actuator's model then advances by the step with the command returned
        (``applied_torque``, and with ``actuator_model = "lag"`` ``actuator_torque``)."""
        previous = self.command.last.copy()
        result = self._make_step(t, x0, reference, tremor, bias)
        if self.actuator is not None:
            self.actuator_torque, self.applied_torque = self.actuator.step(self.actuator_torque, previous, result.u)
        else:
            self.applied_torque = result.u.copy()
        return result

    def _make_step(self, t: float, x0, reference, tremor, bias) -> ControlStep:
        s = self.settings
        N = s.horizon
        x0 = np.asarray(x0, dtype=float)
        reference = np.asarray(reference, dtype=float)
        tremor = np.zeros((N, N_INPUTS)) if tremor is None else np.asarray(tremor, dtype=float)
        if self.fused:
            solution = self._fused_solve(x0, reference, tremor, bias)
            if solution.status is QpStatus.INVALID_STATE:
                return self.command.hold_for_invalid_state(t, x0)
        else:
            _check_previews(reference, tremor, N)
            if self.command.state_fault(x0):
                return self.command.hold_for_invalid_state(t, x0)
            lin = self.model.discretize(x0, self.command.last, s.sample_time, s.discretisation)
            disturbance = stage_tremor(tremor, s.tremor_hold)
            if s.disturbance_compensation and bias is not None:
                disturbance = disturbance + _finite_bias(bias)
            affine = lin.K + disturbance @ lin.E.T
            solution = self.qp.solve(lin.A, lin.B, x0, affine, reference, self.command.last, self.actuator_torque)
        if solution.status is QpStatus.SOLVED and not np.isfinite(solution.u).all():
            solution = replace(solution, u=None, x=None, slack=None, phi=None, status=QpStatus.NUMERICAL)
            self.qp, self.fused = self._make_qp()
        late = solution.solve_time > s.time_budget
        if solution.status is QpStatus.SOLVED and not late:
            self._plan, self._plan_age = solution.u, 0
            u = self.command.apply(solution.u[0])
            return ControlStep(u, QpStatus.SOLVED, solution.iterations, solution.solve_time,
                               float(solution.slack.max()), False, solution)
        status = QpStatus.TIME_BUDGET if solution.status is QpStatus.SOLVED else solution.status
        if self._plan is not None:
            self._plan_age += 1
            u = self.command.apply(self._plan[min(self._plan_age, N - 1)])
            held = f"the previous plan shifted by {self._plan_age} sample(s)"
        else:
            u = self.command.apply(self.command.last)
            held = "the last command (no plan yet)"
        return ControlStep(u, status, solution.iterations, solution.solve_time, 0.0, True, solution,
                           warning=f"t={t:g} s: QP {status.name.lower()} after {solution.solve_time * 1e3:.3f} ms "
                                   f"({solution.iterations} iterations): applying {held}")

    def _fused_solve(self, x0, reference, tremor, bias) -> QpSolution:
        """The fused step's QP (``fuse_step``), with the checks of the separate one in its
        order: previews, state, bias."""
        N = self.settings.horizon
        if reference.shape != (N, N_STATES) or tremor.shape != (N, N_INPUTS):
            _check_previews(reference, tremor, N)   # raises, naming the shapes
        if x0.shape != (N_STATES,):
            return QpSolution(None, None, None, QpStatus.INVALID_STATE, 0, 0.0)
        if self.settings.disturbance_compensation and bias is not None:
            bias = np.asarray(bias, dtype=float)
            if bias.shape != (N_INPUTS,):
                _finite_bias(bias)   # raises
        else:
            bias = _NO_BIAS
        try:
            return self.qp.solve_from_state(x0, self.command.last, reference, tremor, bias, self.actuator_torque)
        except ValueError:
            _check_previews(reference, tremor, N)   # raises the message of the separate step
            if self.command.state_fault(x0):
                return QpSolution(None, None, None, QpStatus.INVALID_STATE, 0, 0.0)
            _finite_bias(bias)
            raise


_NO_BIAS = np.zeros(N_INPUTS)


class PdCore:
    """PD + gravity feed-forward (thesis 3.2.3; the authors' kp = kd = 0.1):
    ``u = kp (r_q - q) + kd (r_dq - dq) - tau_g(q)``, with ``r`` the first preview row."""

    def __init__(self, settings: ControllerSettings | None = None):
        self.settings = settings if settings is not None else ControllerSettings(mode="pd")
        self.settings.validate_or_raise()
        if self.settings.mode != "pd":
            raise ValueError(f"PdCore needs mode 'pd', got {self.settings.mode!r}")
        self.model = nominal_model_from_settings(self.settings)
        self.kp, self.kd = self.settings.pd_gains
        self.command = _SafeCommand(self.settings)

    @property
    def applied_torque(self) -> np.ndarray:
        """The joint torque this controller expects over the step (N*m): its last command
        (no actuator model)."""
        return self.command.last

    def checkpoint(self):
        """What ``make_step`` changes, for ``restore`` (to redo a step at the same time)."""
        return self.command.last.copy()

    def restore(self, checkpoint) -> None:
        self.command.last = checkpoint.copy()

    def warm_up(self) -> float:
        """Nothing to warm (no QP): 0 s."""
        return 0.0

    def make_step(self, t: float, x0, reference, tremor=None, bias=None) -> ControlStep:
        """Same arguments as ``MpcCore.make_step``; the tremor preview is not used, the
        ``bias`` (with ``disturbance_compensation``) is cancelled by the command."""
        x0 = np.asarray(x0, dtype=float)
        reference = np.asarray(reference, dtype=float)
        N = self.settings.horizon
        tremor = np.zeros((N, N_INPUTS)) if tremor is None else np.asarray(tremor, dtype=float)
        _check_previews(reference, tremor, N)
        if self.command.state_fault(x0):
            return self.command.hold_for_invalid_state(t, x0)
        target = reference[0]
        u = self.kp * (target[:2] - x0[:2]) + self.kd * (target[2:] - x0[2:])
        if self.settings.pd_gravity_feedforward:
            u = u - self.model.gravity_torque(x0[:2])
        if self.settings.disturbance_compensation and bias is not None:
            u = u - _finite_bias(bias)
        return ControlStep(self.command.apply(u), QpStatus.NO_QP)


def make_controller(settings: ControllerSettings):
    """The controller for ``settings.mode``."""
    settings.validate_or_raise()
    return MpcCore(settings) if settings.mode == "mpc" else PdCore(settings)
