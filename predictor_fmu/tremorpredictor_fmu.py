"""TremorPredictor FMU facade: the tremor predictor core as an FMI 2.0 co-simulation slave.

Timing: the inputs set at t are the observed sample available at t (connect the
TremorSource's ``tau_tremor_obs_*``, measured ``tremor_delay`` s earlier, never its true
``tau_tremor_*``, which the plant integrates over this very step). With
``output_timing = "feedthrough"`` (default) ``pred_tremor_*[k]`` read at t is the forecast
for t + k h (k = 1..20) from the samples up to t, computed on get: ready for the
controller's command at t under a Gauss-Seidel master; the outputs are declared with
direct feedthrough. With ``"next_step"`` ``doStep(t, h)`` takes the sample at t and
publishes the forecast for the step being entered, t + h + k h: what a Jacobi master
hands the controller at t + h. The ``oracle`` backend reads the true future tremor
``tau_tremor_future_*[k]`` (TremorSource with ``oracle_preview``): an upper bound that only
simulations have; the other backends ignore those inputs. The FMU's script is
``tremorcosim_tremorpredictor.py``, which only subclasses this class (see
``plant_exudyn/tremorcosim_wristplant.py`` for why).
"""
import operator

import numpy as np

from cosim_common.contract import AXES, AXIS_WORDS, PREVIEW_STEPS
from cosim_common.fmi_facade import (CosimFacade, Var, output_timing_parameter, parameters_from_settings,
                                     settings_from_parameters)
from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.predictor import BMFLC_PREFIX, PredictorSettings, TremorPredictorCore, bmflc_settings_from

TREMOR_INPUTS = tuple(f"tau_tremor_obs_{axis}" for axis in AXES)
READ_TREMOR = operator.itemgetter(*TREMOR_INPUTS)   # values -> the observed sample [RUD, FE]
# row k-1, column axis: the true tremor at t + k h (the TremorSource's names, so one
# wildcard connection "source.tau_tremor_future_*" -> "predictor.tau_tremor_future_*" fits)
FUTURE_INPUTS = tuple(tuple(f"tau_tremor_future_{axis}[{k}]" for axis in AXES) for k in range(1, PREVIEW_STEPS + 1))


def _bmflc_parameters() -> tuple[Var, ...]:
    return tuple(Var(BMFLC_PREFIX + var.name, "parameter", var.start, var.unit, f"BMFLC {var.description}")
                 for var in parameters_from_settings(BmflcSettings))


def _preview_name(axis: str, k: int) -> str:
    return f"pred_tremor_{axis}[{k}]"


class TremorPredictorFacade(CosimFacade):
    """Observed tremor torque in, forecast over the MPC horizon out; backend none | hold | bmflc | oracle."""

    description = ("Tremor predictor: observed wrist tremor torque in, forecast over the next "
                   f"{PREVIEW_STEPS} samples out (backend none, hold, BMFLC, or oracle: the true future, "
                   "an upper bound only simulations have). tremor-cosim.")
    VARIABLE_STEP = False  # the previews and delays are sampled at sample_time
    VARIABLES = (
        *(Var(name, "input", 0.0, "N.m", f"observed tremor torque {AXIS_WORDS[axis]} available at t "
              "(TremorSource tau_tremor_obs_*, measured tremor_delay s earlier)")
          for name, axis in zip(TREMOR_INPUTS, AXES)),
        *(Var(name, "input", 0.0, "N.m", f"true tremor torque {AXIS_WORDS[axis]} at t + {k} h (TremorSource "
              "tau_tremor_future_*; oracle backend only: an upper bound only simulations have)")
          for k, row in enumerate(FUTURE_INPUTS, 1) for name, axis in zip(row, AXES)),
        *(Var(_preview_name(axis, k), "output", 0.0, "N.m",
              f"forecast tremor torque {AXIS_WORDS[axis]} at t + {k} h",
              feedthrough=TREMOR_INPUTS + tuple(n for row in FUTURE_INPUTS for n in row))
          for axis in AXES for k in range(1, PREVIEW_STEPS + 1)),
        Var("prediction_ready", "output", False, "",
            "True once the backend forecasts from data (bmflc: after bmflc_window samples)",
            feedthrough=TREMOR_INPUTS),
        *(Var(f"guard_tripped_{axis}", "output", False, "", f"the forecast guard hands the controller the hold "
              f"{AXIS_WORDS[axis]} (guard_frequency > 0; predictor_fmu.forecast_guard)", feedthrough=TREMOR_INPUTS)
          for axis in AXES),
        *parameters_from_settings(PredictorSettings),
        *_bmflc_parameters(),
        output_timing_parameter("doStep(t, h) takes the sample at t and publishes the forecast for "
                                "t + h + k h, the preview of the step being entered"),
    )
    PREVIEW_NAMES = tuple(tuple(_preview_name(axis, k) for k in range(1, PREVIEW_STEPS + 1)) for axis in AXES)
    PREVIEW_ORDER = tuple(name for names in PREVIEW_NAMES for name in names)   # the forecast's columns in turn

    def make_core(self):
        self.next_time = self.start_time
        self.evaluated = False  # a sample of the current time is in the history
        return TremorPredictorCore(settings_from_parameters(PredictorSettings, self.values),
                                   bmflc_settings_from(self.values), lead_samples=int(self.next_step_timing),
                                   start_time=self.start_time)

    def evaluate(self, current_time: float) -> None:
        if not self.next_step_timing:
            self._forecast(current_time)

    def step(self, current_time: float, step_size: float) -> None:
        sample_time = self.core.settings.sample_time
        if abs(step_size - sample_time) > 1e-9 * sample_time:
            raise ValueError(f"communicationStepSize must equal sample_time ({sample_time:g} s), "
                             f"got {step_size:.9g} s")
        if abs(current_time - self.next_time) > 1e-9 * max(1.0, abs(current_time)):
            raise ValueError(f"currentCommunicationPoint must be {self.next_time:.9g} s (one sample "
                             f"after the last, no jumps), got {current_time:.9g} s")
        if self.next_step_timing:
            self._forecast(current_time)
        self.evaluated = False
        self.next_time = current_time + step_size

    def _forecast(self, current_time: float) -> None:
        core, v = self.core, self.values
        future = (np.array([[v[name] for name in row] for row in FUTURE_INPUTS]) if core.needs_future
                  else None)
        preview = core.make_step(current_time, READ_TREMOR(v), future, replace=self.evaluated)
        self.evaluated = True
        v.update(zip(self.PREVIEW_ORDER, preview.T.ravel().tolist()))
        v["prediction_ready"] = core.ready
        v["guard_tripped_rud"], v["guard_tripped_fe"] = (bool(b) for b in core.guard_tripped)
