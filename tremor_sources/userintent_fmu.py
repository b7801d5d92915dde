"""UserIntent FMU facade: the weak user PD (thesis eq. 3.28) as an FMI 2.0 co-simulation slave.

The inputs set at t are the reference and the measured state at t. With
``output_timing = "feedthrough"`` (default) ``tau_user_*`` read at t is the PD torque from
them, computed on get, for the plant's step from t (the outputs depend directly on the
inputs). With ``"next_step"`` ``doStep(t, h)`` publishes the torque from the inputs at t
for the step from t + h: a user who reacts one sample (5 ms) late, the same under every
master; after initialisation the torque of the initial inputs. The FMU's script is ``tremorcosim_userintent.py`` (see
``plant_exudyn/tremorcosim_wristplant.py``).
"""
from cosim_common.contract import AXES, AXIS_WORDS
from cosim_common.fmi_facade import (CosimFacade, Var, output_timing_parameter, parameters_from_settings,
                                     settings_from_parameters)
from tremor_sources.user_intent import UserIntentCore, UserIntentSettings

INPUT_GROUPS = (("ref_q", "rad", "reference angle"), ("ref_dq", "rad/s", "reference rate"),
                ("q", "rad", "wrist angle"), ("dq", "rad/s", "wrist rate"))
INPUT_NAMES = tuple(tuple(f"{prefix}_{axis}" for axis in AXES) for prefix, _, _ in INPUT_GROUPS)


class UserIntentFacade(CosimFacade):
    """Reference and measured state in, voluntary torque out."""

    description = ("User intent: weak PD from the reference and the measured wrist state to "
                   "the voluntary torque (thesis eq. 3.28). tremor-cosim.")
    VARIABLES = (
        *(Var(f"{prefix}_{axis}", "input", 0.0, unit, f"{words} {AXIS_WORDS[axis]}")
          for prefix, unit, words in INPUT_GROUPS for axis in AXES),
        *(Var(f"tau_user_{axis}", "output", 0.0, "N.m", f"voluntary torque {AXIS_WORDS[axis]}",
              feedthrough=tuple(names[j] for names in INPUT_NAMES))
          for j, axis in enumerate(AXES)),
        *parameters_from_settings(UserIntentSettings),
        output_timing_parameter("doStep(t, h) publishes the torque from the inputs at t for the "
                                "step from t + h (the user reacts one sample late)"),
    )

    def make_core(self):
        return UserIntentCore(settings_from_parameters(UserIntentSettings, self.values))

    def publish_initial_outputs(self) -> None:
        if self.next_step_timing:
            self._publish(self.start_time)

    def evaluate(self, current_time: float) -> None:
        if not self.next_step_timing:
            self._publish(current_time)

    def _publish(self, t: float) -> None:
        v = self.values
        torque = self.core.make_step(t, *([v[name] for name in names] for names in INPUT_NAMES))
        v["tau_user_rud"], v["tau_user_fe"] = torque.tolist()

    def step(self, current_time: float, step_size: float) -> None:
        if self.next_step_timing:
            self._publish(current_time)
