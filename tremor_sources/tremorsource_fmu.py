"""TremorSource FMU facade: the tremor torque (synthetic or replayed) as an FMI 2.0 co-simulation slave.

Outputs are the values at the current communication point: at the start time after
initialisation, at t + h after ``doStep(t, h)`` (a source: no input, no feedthrough):

* ``tau_tremor_*``: the true tremor torque, for the plant (it holds it over the step);
* ``dtau_tremor_*``: its slope over the coming step, (tau(t + h) - tau(t)) / h, for a plant
  with a first-order hold (``WristPlant`` with ``tremor_hold = "first_order"``);
* ``tau_tremor_obs_*``, ``emg_obs_*``: what a sensor reports, for the predictor: the torque
  ``tremor_delay`` s late with optional noise, the EMG envelopes ``emg_delay`` s late;
* ``emg_*``: the true EMG envelopes (for recording);
* ``tau_tremor_future_*[k]`` (with ``oracle_preview``): the true torque at t + k h, for
  the predictor's oracle backend, an upper bound that only simulations have.

A zero ``tremor_delay`` is logged as a warning at initialisation (it shows in the run log).
The FMU's script is ``tremorcosim_tremorsource.py`` (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it only subclasses this class).
"""
import numpy as np
from pythonfmu.enums import Fmi2Status

from cosim_common.contract import AXES, AXIS_WORDS, PREVIEW_STEPS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

MUSCLES = ("flexor", "extensor")
TORQUE_NAMES = tuple(f"tau_tremor_{axis}" for axis in AXES)
EMG_NAMES = tuple(f"emg_{muscle}" for muscle in MUSCLES)
TORQUE_RATE_NAMES = tuple(f"dtau_tremor_{axis}" for axis in AXES)
TORQUE_OBS_NAMES = tuple(f"tau_tremor_obs_{axis}" for axis in AXES)
EMG_OBS_NAMES = tuple(f"emg_obs_{muscle}" for muscle in MUSCLES)
# the outputs of every step, in TremorSample's order (torque, rate, EMG, observed torque and EMG)
SAMPLE_NAMES = TORQUE_NAMES + TORQUE_RATE_NAMES + EMG_NAMES + TORQUE_OBS_NAMES + EMG_OBS_NAMES
# (axis, k) -> name; columns of TremorSample.future
FUTURE_NAMES = tuple(tuple(f"tau_tremor_future_{axis}[{k}]" for k in range(1, PREVIEW_STEPS + 1)) for axis in AXES)


class TremorSourceFacade(CosimFacade):
    """Synthetic (Parkinsonian / essential / custom) or replayed tremor torque at the wrist joints."""

    description = ("Tremor source: tremor torque at the wrist joints, synthetic (Parkinsonian, "
                   "essential or custom band; seeded) or replayed from a recording, and its "
                   "observation by a delayed, noisy sensor for the predictor. tremor-cosim.")
    VARIABLE_STEP = False  # the previews and delays are sampled at sample_time
    VARIABLES = (
        *(Var(name, "output", 0.0, "N.m", f"true tremor torque {AXIS_WORDS[axis]} (for the plant)")
          for name, axis in zip(TORQUE_NAMES, AXES)),
        *(Var(name, "output", 0.0, "N.m/s", f"slope of the true tremor torque {AXIS_WORDS[axis]} over the "
              "coming step (for a plant with a first-order hold)")
          for name, axis in zip(TORQUE_RATE_NAMES, AXES)),
        *(Var(name, "output", 0.0, "V", f"true {muscle} EMG envelope (replay; zero in synthetic mode)")
          for name, muscle in zip(EMG_NAMES, MUSCLES)),
        *(Var(name, "output", 0.0, "N.m", f"observed tremor torque {AXIS_WORDS[axis]}: the true torque "
              "tremor_delay s earlier plus noise (for the predictor; 0 before the first measurement)")
          for name, axis in zip(TORQUE_OBS_NAMES, AXES)),
        *(Var(name, "output", 0.0, "V", f"observed {muscle} EMG envelope: the true one emg_delay s earlier "
              "(for the predictor; 0 before the first measurement)")
          for name, muscle in zip(EMG_OBS_NAMES, MUSCLES)),
        *(Var(name, "output", 0.0, "N.m", f"true tremor torque {AXIS_WORDS[axis]} at t + {k} h, for the "
              "predictor's oracle backend: an upper bound only simulations have (0 without oracle_preview)")
          for axis, names in zip(AXES, FUTURE_NAMES) for k, name in enumerate(names, 1)),
        *parameters_from_settings(TremorSourceSettings),
    )

    def make_core(self):
        return TremorSourceCore(settings_from_parameters(TremorSourceSettings, self.values), self.start_time)

    def publish_initial_outputs(self) -> None:
        for warning in self.core.warnings:
            self.log(warning, Fmi2Status.warning, "logStatusWarning")
        self._publish(self.start_time)

    def _publish(self, t: float) -> None:
        sample = self.core.make_step(t)
        values = self.values
        values.update(zip(SAMPLE_NAMES, np.concatenate((sample.torque, sample.torque_rate, sample.emg,
                                                        sample.torque_obs, sample.emg_obs)).tolist()))
        if self.core.settings.oracle_preview:
            for names, column in zip(FUTURE_NAMES, sample.future.T):
                values.update(zip(names, column.tolist()))

    def step(self, current_time: float, step_size: float) -> None:
        sample_time = self.core.settings.sample_time
        # the oracle preview and the shortest tremor delay are in units of this step
        if abs(step_size - sample_time) > 1e-9 * sample_time:
            raise ValueError(f"communicationStepSize must equal sample_time ({sample_time:g} s), "
                             f"got {step_size:.9g} s")
        self._publish(current_time + step_size)
