"""Actuator FMU facade: motor, transmission and friction as an FMI 2.0 co-simulation slave.

The inputs set before ``doStep(t, h)`` are the command at t, the joint rate at t and the rate
the drive reads at t (``dq_meas_*``, for its friction compensation); after
it ``tau_exo_*`` is the torque that reaches the joint, averaged over [t, t + h), for the
plant's step from t (it depends directly on the command, through the part of the lag that
acts within the step). After initialisation the outputs are 0 (nothing commanded yet).
The FMU's script is ``tremorcosim_actuator.py`` (see ``plant_exudyn/tremorcosim_wristplant.py``).
"""
import math

from cosim_common.contract import AXES, AXIS_WORDS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from exo_hardware.actuator import ActuatorCore, ActuatorSettings

COMMANDS = tuple(f"tau_cmd_{axis}" for axis in AXES)
RATES = tuple(f"dq_{axis}" for axis in AXES)
READ_RATES = tuple(f"dq_meas_{axis}" for axis in AXES)


class ActuatorFacade(CosimFacade):
    """Commanded torque in, applied joint torque out."""

    description = ("Actuator: commanded to applied exoskeleton torque through a dead time, a "
                   "first-order motor and transmission lag with torque and torque-rate saturation, "
                   "and Coulomb and viscous friction; direct-drive and cable-drive presets. tremor-cosim.")
    VARIABLE_STEP = False  # the command is held over sample_time
    VARIABLES = (
        *(Var(name, "input", 0.0, "N.m", f"commanded torque {AXIS_WORDS[axis]}") for name, axis in zip(COMMANDS, AXES)),
        *(Var(name, "input", 0.0, "rad/s", f"joint rate {AXIS_WORDS[axis]} (for the friction)")
          for name, axis in zip(RATES, AXES)),
        *(Var(name, "input", 0.0, "rad/s", f"joint rate {AXIS_WORDS[axis]} as the drive reads it (a "
              "measurement or an estimate), for its friction compensation; 0 when unconnected")
          for name, axis in zip(READ_RATES, AXES)),
        *(Var(f"tau_exo_{axis}", "output", 0.0, "N.m", f"applied torque {AXIS_WORDS[axis]}, mean over the "
              "coming step", feedthrough=(command, rate, read))
          for command, rate, read, axis in zip(COMMANDS, RATES, READ_RATES, AXES)),
        *parameters_from_settings(ActuatorSettings),
    )

    def make_core(self):
        return ActuatorCore(settings_from_parameters(ActuatorSettings, self.values), self.start_time)

    def evaluate(self, current_time: float) -> None:
        self.redo_safely(current_time, lambda: self._apply(current_time))

    def _apply(self, current_time: float) -> None:
        v = self.values
        torque = self.core.make_step(current_time, [v[n] for n in COMMANDS], [v[n] for n in RATES],
                                     [v[n] for n in READ_RATES])
        v["tau_exo_rud"], v["tau_exo_fe"] = torque.tolist()

    def step(self, current_time: float, step_size: float) -> None:
        h = self.core.settings.sample_time
        if not math.isclose(step_size, h, rel_tol=1e-9):
            raise ValueError(f"communicationStepSize must equal sample_time = {h:g} s (the "
                             f"command is held over it), got {step_size!r}")
