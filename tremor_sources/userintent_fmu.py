"""UserIntent FMU facade: the weak user PD (thesis eq. 3.28) as an FMI 2.0 co-simulation slave.

The inputs set before ``doStep(t, h)`` are the reference and the measured state at t; after
it ``tau_user_*`` is the PD torque from them, for the plant's step from t (the outputs
depend directly on the inputs). After initialisation the outputs are the torque of the
initial inputs. The FMU's script is ``tremorcosim_userintent.py`` (see
``plant_exudyn/tremorcosim_wristplant.py``).
"""
from cosim_common.contract import AXES, AXIS_WORDS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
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
    )

    def make_core(self):
        return UserIntentCore(settings_from_parameters(UserIntentSettings, self.values))

    def publish_initial_outputs(self) -> None:
        self._publish(self.start_time)

    def _publish(self, t: float) -> None:
        v = self.values
        torque = self.core.make_step(t, *([v[name] for name in names] for names in INPUT_NAMES))
        v["tau_user_rud"], v["tau_user_fe"] = torque.tolist()

    def step(self, current_time: float, step_size: float) -> None:
        self._publish(current_time)
