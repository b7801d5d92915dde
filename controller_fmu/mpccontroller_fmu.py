"""MPCController FMU facade: the wrist controller as an FMI 2.0 co-simulation slave.

Variables follow ``docs/signals.md``: the plant state and the N = 20 sample previews of the
reference and of the predicted tremor torque in, the exoskeleton torques and the QP
diagnostics out. With ``output_timing = "feedthrough"`` (default) every output depends
directly on the inputs: the command read at t_k is computed, on get, from the state and
previews set at t_k (zero delay under a Gauss-Seidel master). With ``"next_step"``
(delay-compensated command timing, for Jacobi masters): ``doStep(t_k, h)`` predicts the
state at t_k+1 with the nominal model (the command being applied, the tremor forecast) and
publishes the command for t_k+1 from it and from the previews shifted by one sample, as an
embedded MPC does whose computation takes a sample. Parameters mirror ``ControllerSettings``.
The FMU's script is ``tremorcosim_mpccontroller.py``, which only subclasses this class (see
plant_exudyn/tremorcosim_wristplant.py for why).
"""
import math
import operator

import numpy as np
from pythonfmu.enums import Fmi2Status

from controller_fmu.settings import ControllerSettings
from cosim_common.contract import AXES, AXIS_WORDS
from cosim_common.contract import PREVIEW_STEPS as PREVIEW_LENGTH
from cosim_common.contract import STATE_NAMES as STATE_INPUTS
from cosim_common.fmi_facade import (CosimFacade, Var, output_timing_parameter, parameters_from_settings,
                                     settings_from_parameters)

# one row per preview sample, ordered as the state [q_rud, q_fe, dq_rud, dq_fe]
REFERENCE_INPUTS = tuple(tuple(f"{prefix}_{axis}[{k}]" for prefix in ("ref_q", "ref_dq") for axis in AXES)
                         for k in range(1, PREVIEW_LENGTH + 1))
BIAS_INPUTS = tuple(f"tau_bias_est_{axis}" for axis in AXES)
TREMOR_INPUTS = tuple(tuple(f"pred_tremor_{axis}[{k}]" for axis in AXES)
                      for k in range(1, PREVIEW_LENGTH + 1))


def _preview_vars():
    for k in range(1, PREVIEW_LENGTH + 1):
        for axis in AXES:
            yield Var(f"ref_q_{axis}[{k}]", "input", 0.0, "rad",
                      f"reference angle {AXIS_WORDS[axis]} at t + {k} h")
        for axis in AXES:
            yield Var(f"ref_dq_{axis}[{k}]", "input", 0.0, "rad/s",
                      f"reference rate {AXIS_WORDS[axis]} at t + {k} h")
        for axis in AXES:
            yield Var(f"pred_tremor_{axis}[{k}]", "input", 0.0, "N.m",
                      f"predicted tremor torque {AXIS_WORDS[axis]} at t + {k} h (0 when unconnected)")


class MPCControllerFacade(CosimFacade):
    """Wrist MPC (PIQP, cvxpy or DAQP) or PD + gravity controller; one command per step."""

    description = ("Successive-linearisation MPC of the 2-DOF wrist (thesis 3.1.2-3.2) with soft "
                   "state bounds and hard torque limits, or PD + gravity feed-forward. tremor-cosim.")
    VARIABLE_STEP = False  # the previews and delays are sampled at sample_time
    VARIABLES = (
        *(Var(f"q_{axis}", "input", 0.0, "rad", f"measured wrist angle {AXIS_WORDS[axis]}") for axis in AXES),
        *(Var(f"dq_{axis}", "input", 0.0, "rad/s", f"measured wrist rate {AXIS_WORDS[axis]}") for axis in AXES),
        *_preview_vars(),
        *(Var(name, "input", 0.0, "N.m", f"estimated slow disturbance torque {AXIS_WORDS[axis]} (used with "
              "disturbance_compensation; 0 when unconnected)") for name, axis in zip(BIAS_INPUTS, AXES)),
        *(Var(f"tau_exo_{axis}", "output", 0.0, "N.m",
              f"exoskeleton torque command {AXIS_WORDS[axis]}, inside the torque limits", feedthrough=None)
          for axis in AXES),
        *(Var(f"tau_exo_pred_{axis}", "output", 0.0, "N.m", f"the joint torque {AXIS_WORDS[axis]} the "
              "controller's actuator model expects over the coming step (its mean; tau_exo itself with "
              "actuator_model = ideal)", feedthrough=None) for axis in AXES),
        Var("solve_time", "output", 0.0, "s", "wall time of this step's QP set-up and solve (the "
            "linearisation included in the compiled fused step)",
            feedthrough=None),
        Var("qp_status", "output", -1, "", "QP status: -1 no QP (pd), 0 solved, 1 iteration limit, "
            "2 infeasible, 3 numerical failure, 4 over the time budget, 5 non-finite state",
            feedthrough=None),
        Var("qp_iterations", "output", 0, "", "QP iterations of this step", feedthrough=None),
        Var("slack_max", "output", 0.0, "", "largest planned state-bound violation (rad or rad/s)",
            feedthrough=None),
        Var("fallback_active", "output", False, "", "the command is not this step's optimal solution "
            "(shifted previous plan or held command)", feedthrough=None),
        *parameters_from_settings(ControllerSettings),
        output_timing_parameter("doStep(t, h) publishes the command for t + h, computed from the state "
                                "predicted at t + h with the nominal model (delay-compensated command timing)"),
    )
    # a non-finite plant state is a measurement fault the controller rides through: it holds
    # its last command and warns; any other non-finite input is an fmi2Error
    NON_FINITE_INPUTS = frozenset(STATE_INPUTS)

    def make_core(self):
        from controller_fmu.controller import make_controller

        settings = settings_from_parameters(ControllerSettings, self.values)
        settings.validate_or_raise()
        if settings.horizon > PREVIEW_LENGTH:
            raise ValueError(f"horizon must be in [1, {PREVIEW_LENGTH}] samples (the preview "
                             f"length of this FMU), got {settings.horizon!r}")
        n = settings.horizon
        # the state and both previews read in one C call (124 values per step) into one array
        self.read_inputs = operator.itemgetter(*STATE_INPUTS, *(name for row in REFERENCE_INPUTS[:n] for name in row),
                                               *(name for row in TREMOR_INPUTS[:n] for name in row))
        controller = make_controller(settings)
        controller.warm_up()  # at initialisation, before any real-time clock starts
        return controller

    def _inputs(self):
        n = self.core.settings.horizon
        inputs = np.fromiter(self.read_inputs(self.values), float, 4 + 6 * n)
        return inputs[:4], inputs[4:4 + 4 * n].reshape(n, 4), inputs[4 + 4 * n:].reshape(n, 2)

    def publish_initial_outputs(self) -> None:
        self.before = None  # the core's state before this time's command, once computed
        self.tremor_now = None  # next_step: the forecast of the current time, from the last step
        self.model_now = None   # next_step: the nominal model's prediction of the current state
        if self.next_step_timing:  # the first command, from the initial inputs
            self._command(self.start_time, *self._inputs())

    def evaluate(self, current_time: float) -> None:
        if self.next_step_timing:
            return
        if self.before is None:
            self.before = self.core.checkpoint()
        else:  # the inputs changed at the same time: redo this time's command
            self.core.restore(self.before)
        self._command(current_time, *self._inputs())

    def step(self, current_time: float, step_size: float) -> None:
        core = self.core
        h = core.settings.sample_time
        if not math.isclose(step_size, h, rel_tol=1e-9):
            raise ValueError(f"communicationStepSize must equal sample_time = {h:g} s (the "
                             f"previews are sampled at it), got {step_size!r}")
        self.before = None
        if self.next_step_timing:
            from controller_fmu.controller import predict_state, shift_preview

            x0, reference, tremor = self._inputs()
            x0 = np.asarray(x0, dtype=float)
            predicted = predict_state(core.model, x0, core.applied_torque, tremor, h, core.settings.tremor_hold,
                                      self.tremor_now)
            # what the model missed over the last step (an unforecast tremor, the user's
            # torque) is assumed to act over the next one as well
            missed = x0 - self.model_now if self.model_now is not None else 0.0
            self.model_now, self.tremor_now = predicted, tremor[0].copy()
            if np.all(np.isfinite(missed)):
                predicted = predicted + missed
            self._command(current_time + h, predicted, shift_preview(reference), shift_preview(tremor))

    def _command(self, t: float, x0, reference, tremor) -> None:
        v = self.values
        result = self.core.make_step(t, x0, reference, tremor, [v[name] for name in BIAS_INPUTS])
        v["tau_exo_rud"], v["tau_exo_fe"] = float(result.u[0]), float(result.u[1])
        applied = self.core.applied_torque
        v["tau_exo_pred_rud"], v["tau_exo_pred_fe"] = float(applied[0]), float(applied[1])
        v["solve_time"] = result.solve_time
        v["qp_status"] = int(result.status)
        v["qp_iterations"] = result.iterations
        v["slack_max"] = result.slack_max
        v["fallback_active"] = result.fallback_active
        if result.warning:
            self.log(result.warning, Fmi2Status.warning, "logStatusWarning")  # it starts with the time
