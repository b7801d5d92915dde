"""WristPlant FMU facade: the Exudyn forearm-wrist plant as an FMI 2.0 co-simulation slave.

The FMU's script is ``tremorcosim_wristplant.py``, which only imports this class (see there
for why).
"""
from cosim_common.contract import AXES, AXIS_WORDS, STATE_NAMES
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from plant_exudyn.settings import PlantSettings

TORQUE_CHANNELS = {
    "exo": "exoskeleton torque (on the hand; with the TAWE about its joint w1 / w2)",
    "tremor": "involuntary (tremor) torque on the hand",
    "user": "voluntary torque on the hand",
}


class WristPlantFacade(CosimFacade):
    """Forearm-wrist plant (Exudyn); inputs held over each step.

    Torques on the hand are body torques (split wrist: RUD about the wrist base's z axis, FE
    about the hand's x axis; serial: its joint torques); the angles are the Euler angles of
    the hand's rotation (split) or the joint angles (serial)."""

    description = ("Fixed forearm and 2-DOF wrist (RUD, FE; split radiocarpal/midcarpal or serial) in "
                   "Exudyn, optionally with the TAWE exoskeleton (closed chain); torques in, wrist "
                   "angles and rates out. tremor-cosim.")
    VARIABLES = (
        *(Var(f"tau_{channel}_{axis}", "input", 0.0, "N.m", f"{text} {AXIS_WORDS[axis]}")
          for channel, text in TORQUE_CHANNELS.items() for axis in AXES),
        *(Var(f"dtau_tremor_{axis}", "input", 0.0, "N.m/s", f"slope of the tremor torque {AXIS_WORDS[axis]} "
              "over the step (used with tremor_hold = first_order)") for axis in AXES),
        *(Var(f"q_{axis}", "output", 0.0, "rad", f"wrist angle {AXIS_WORDS[axis]}") for axis in AXES),
        *(Var(f"dq_{axis}", "output", 0.0, "rad/s", f"wrist rate {AXIS_WORDS[axis]}") for axis in AXES),
        Var("q_sup", "output", 0.0, "rad", "induced supination of the split wrist (0 for the serial)"),
        *(Var(f"q_exo_{i}", "output", 0.0, "rad", f"TAWE joint w{i} angle (0 without the exoskeleton)")
          for i in range(1, 7)),
        Var("closure_residual", "output", 0.0, "m", "largest TAWE loop-closure error, position (m) or "
            "orientation (rad) (0 without the exoskeleton)"),
        *parameters_from_settings(PlantSettings),
    )
    OUTPUT_NAMES = STATE_NAMES
    # a wrist never turns at 1000 rad/s: past it the integration has diverged
    OUTPUT_BOUNDS = {"dq_rud": 1e3, "dq_fe": 1e3}
    EXO_NAMES = tuple(f"q_exo_{i}" for i in range(1, 7))

    def make_core(self):
        from plant_exudyn.simulator import WristPlantSimulator

        settings = settings_from_parameters(PlantSettings, self.values)
        return WristPlantSimulator(settings, start_time=self.start_time)

    def publish_initial_outputs(self) -> None:
        self._publish(self.core.state)

    def _publish(self, state) -> None:
        values = self.values
        values.update(zip(self.OUTPUT_NAMES, state.tolist()))
        values["q_sup"] = float(self.core.supination)
        if self.core.with_exoskeleton:
            for name, value in zip(self.EXO_NAMES, self.core.exo_angles):
                values[name] = float(value)
            values["closure_residual"] = self.core.closure_error()

    def step(self, current_time: float, step_size: float) -> None:
        core = self.core
        if abs(current_time - core.time) > 1e-9 * max(1.0, abs(current_time)):
            raise ValueError(f"currentCommunicationPoint must equal the plant time "
                             f"{core.time:.9g} s (no jumps), got {current_time:.9g} s")
        v = self.values
        self._publish(core.make_step(current_time + step_size,
                                     (v["tau_exo_rud"], v["tau_exo_fe"]),
                                     (v["tau_tremor_rud"], v["tau_tremor_fe"]),
                                     (v["tau_user_rud"], v["tau_user_fe"]),
                                     (v["dtau_tremor_rud"], v["dtau_tremor_fe"])))
