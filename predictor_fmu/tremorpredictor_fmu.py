"""TremorPredictor FMU facade: the tremor predictor core as an FMI 2.0 co-simulation slave.

Timing: the inputs set before ``doStep(t, h)`` are the observed sample available at t
(connect the TremorSource's ``tau_tremor_obs_*``, measured ``tremor_delay`` s earlier, never
its true ``tau_tremor_*``, which the plant integrates over this very step); after that
step ``pred_tremor_*[k]`` is the forecast for t + k h (k = 1..20), ready for the
controller's step at t (Gauss-Seidel order of the loop). Hence the outputs are declared
with direct feedthrough. The ``oracle`` backend reads the true future tremor
``tau_tremor_future_*[k]`` (TremorSource with ``oracle_preview``): an upper bound that only
simulations have; the other backends ignore those inputs. The FMU's script is
``tremorcosim_tremorpredictor.py``, which only subclasses this class (see
``plant_exudyn/tremorcosim_wristplant.py`` for why).
"""
import numpy as np

from cosim_common.contract import AXES, AXIS_WORDS, PREVIEW_STEPS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.predictor import BMFLC_PREFIX, PredictorSettings, TremorPredictorCore, bmflc_settings_from

TREMOR_INPUTS = tuple(f"tau_tremor_obs_{axis}" for axis in AXES)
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
            "True once the backend forecasts from data (bmflc: after bmflc_window samples)"),
        *parameters_from_settings(PredictorSettings),
        *_bmflc_parameters(),
    )
    PREVIEW_NAMES = tuple(tuple(_preview_name(axis, k) for k in range(1, PREVIEW_STEPS + 1)) for axis in AXES)

    def make_core(self):
        return TremorPredictorCore(settings_from_parameters(PredictorSettings, self.values),
                                   bmflc_settings_from(self.values), self.start_time)

    def step(self, current_time: float, step_size: float) -> None:
        core, v = self.core, self.values
        sample_time = core.settings.sample_time
        if abs(step_size - sample_time) > 1e-9 * sample_time:
            raise ValueError(f"communicationStepSize must equal sample_time ({sample_time:g} s), "
                             f"got {step_size:.9g} s")
        future = (np.array([[v[name] for name in row] for row in FUTURE_INPUTS]) if core.needs_future
                  else None)
        preview = core.make_step(current_time, tuple(v[name] for name in TREMOR_INPUTS), future)
        for column, names in enumerate(self.PREVIEW_NAMES):
            v.update(zip(names, preview[:, column].tolist()))
        v["prediction_ready"] = core.ready
