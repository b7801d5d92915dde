"""ReferenceTrajectory FMU facade: the tracking reference and its preview over the MPC horizon.

Outputs are the values at the current communication point c (the start time after
initialisation, t + h after ``doStep(t, h)``): ``ref_q_*``, ``ref_dq_*`` at c (read by
UserIntent) and ``ref_q_*[k]``, ``ref_dq_*[k]`` at c + k h, k = 1..20 (the x_k^des of
eq. 3.12, read by the controller). No inputs. The FMU's script is
``tremorcosim_referencetrajectory.py`` (see ``plant_exudyn/tremorcosim_wristplant.py``).
"""
from cosim_common.contract import AXES, PREVIEW_STEPS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from tremor_sources.reference import ReferenceSettings, ReferenceTrajectoryCore

AXIS_WORDS = {"rud": "RUD (+ radial)", "fe": "FE (+ extension)"}
QUANTITIES = (("q", "rad", "angle"), ("dq", "rad/s", "rate"))


def _names(quantity: str, axis: str) -> tuple[str, ...]:
    return (f"ref_{quantity}_{axis}", *(f"ref_{quantity}_{axis}[{k}]" for k in range(1, PREVIEW_STEPS + 1)))


class ReferenceTrajectoryFacade(CosimFacade):
    """Quasi-periodic, constant or replayed reference with its preview."""

    description = ("Tracking reference for the wrist (quasi-periodic, constant or from a CSV "
                   f"file) and its preview over the next {PREVIEW_STEPS} steps. tremor-cosim.")
    VARIABLES = (
        *(Var(f"ref_{quantity}_{axis}", "output", 0.0, unit, f"reference {AXIS_WORDS[axis]} {word} now")
          for quantity, unit, word in QUANTITIES for axis in AXES),
        *(Var(f"ref_{quantity}_{axis}[{k}]", "output", 0.0, unit,
              f"reference {AXIS_WORDS[axis]} {word} at t + {k} h")
          for quantity, unit, word in QUANTITIES for axis in AXES for k in range(1, PREVIEW_STEPS + 1)),
        *parameters_from_settings(ReferenceSettings),
    )
    # (names of k = 0..N, column, angles or rates)
    COLUMNS = tuple((_names(quantity, axis), j, index)
                    for index, (quantity, _, _) in enumerate(QUANTITIES) for j, axis in enumerate(AXES))

    def make_core(self):
        return ReferenceTrajectoryCore(settings_from_parameters(ReferenceSettings, self.values))

    def publish_initial_outputs(self) -> None:
        self._publish(self.start_time)

    def _publish(self, t: float) -> None:
        preview = self.core.make_step(t)
        values = self.values
        for names, column, index in self.COLUMNS:
            for name, value in zip(names, preview[index][:, column].tolist()):
                values[name] = value

    def step(self, current_time: float, step_size: float) -> None:
        self._publish(current_time + step_size)
