"""TremorSource FMU facade: the tremor torque (synthetic or replayed) as an FMI 2.0 co-simulation slave.

Outputs are the values at the current communication point: at the start time after
initialisation, at t + h after ``doStep(t, h)`` (a source: no input, no feedthrough). The
FMU's script is ``tremorcosim_tremorsource.py`` (see ``plant_exudyn/tremorcosim_wristplant.py``
for why it only subclasses this class).
"""
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

AXIS_WORDS = {"rud": "about RUD (+ radial)", "fe": "about FE (+ extension)"}
OUTPUT_NAMES = ("tau_tremor_rud", "tau_tremor_fe", "emg_flexor", "emg_extensor")


class TremorSourceFacade(CosimFacade):
    """Synthetic (Parkinsonian / essential / custom) or replayed tremor torque at the wrist joints."""

    description = ("Tremor source: tremor torque at the wrist joints, synthetic (Parkinsonian, "
                   "essential or custom band; seeded) or replayed from a recording. tremor-cosim.")
    VARIABLES = (
        *(Var(f"tau_tremor_{axis}", "output", 0.0, "N.m", f"tremor torque {words}")
          for axis, words in AXIS_WORDS.items()),
        *(Var(f"emg_{muscle}", "output", 0.0, "V", f"{muscle} EMG envelope (replay; zero in synthetic mode)")
          for muscle in ("flexor", "extensor")),
        *parameters_from_settings(TremorSourceSettings),
    )

    def make_core(self):
        return TremorSourceCore(settings_from_parameters(TremorSourceSettings, self.values))

    def publish_initial_outputs(self) -> None:
        self._publish(self.start_time)

    def _publish(self, t: float) -> None:
        sample = self.core.make_step(t)
        values = self.values
        for name, value in zip(OUTPUT_NAMES, (*sample.torque.tolist(), *sample.emg.tolist())):
            values[name] = value

    def step(self, current_time: float, step_size: float) -> None:
        self._publish(current_time + step_size)
