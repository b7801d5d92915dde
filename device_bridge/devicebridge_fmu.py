"""DeviceBridge FMU facade: a device that stands in for the plant, reached over UDP.

Its torques in and angles and rates out are the WristPlant's (the same names, units and
causalities), so a scenario swaps the simulated plant for the device by changing one
``fmu = ...`` line. After ``doStep(t, h)`` the outputs are the device's state at t + h
(no direct feedthrough); the link's counters are outputs too. The FMU's script is
``tremorcosim_devicebridge.py`` (see plant_exudyn/tremorcosim_wristplant.py for why it is
a one-method subclass).
"""
from cosim_common import device_protocol as proto
from cosim_common.contract import AXES, AXIS_WORDS, STATE_NAMES
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from device_bridge.bridge import BridgeSettings

TORQUE_INPUTS = proto.COMMAND_NAMES  # the packet's order


class DeviceBridgeFacade(CosimFacade):
    """The plant's variables exchanged with a device, one UDP datagram each way per step."""

    description = ("Hardware-in-the-loop bridge: the WristPlant's torques sent to a device over UDP, its "
                   "joint angles and rates back, one datagram each way per step (sequence numbers, "
                   "timestamps, watchdog). tremor-cosim.")
    VARIABLE_STEP = False  # the device is told one step size
    PROVISIONAL_OUTPUTS = False  # building the core connects to the device
    VARIABLES = (
        *(Var(f"tau_exo_{axis}", "input", 0.0, "N.m", f"exoskeleton torque command {AXIS_WORDS[axis]}")
          for axis in AXES),
        *(Var(f"tau_tremor_{axis}", "input", 0.0, "N.m", f"tremor torque {AXIS_WORDS[axis]} (an emulated "
              "patient's; a real device ignores it)") for axis in AXES),
        *(Var(f"tau_user_{axis}", "input", 0.0, "N.m", f"voluntary torque {AXIS_WORDS[axis]} (emulation "
              "only)") for axis in AXES),
        *(Var(f"dtau_tremor_{axis}", "input", 0.0, "N.m/s", f"slope of the tremor torque {AXIS_WORDS[axis]} "
              "(emulation only)") for axis in AXES),
        *(Var(f"q_{axis}", "output", 0.0, "rad", f"wrist angle {AXIS_WORDS[axis]} (the device's)") for axis in AXES),
        *(Var(f"dq_{axis}", "output", 0.0, "rad/s", f"wrist rate {AXIS_WORDS[axis]} (the device's)") for axis in AXES),
        Var("lost_packets", "output", 0, "", "tries without an answer within timeout since initialisation "
            "(each resent the command)"),
        Var("late_packets", "output", 0, "", "answers whose round trip exceeded late_threshold"),
        Var("stale_packets", "output", 0, "", "answers to older steps dropped (late answers to resends, reordering)"),
        Var("round_trip_time", "output", 0.0, "s", "round trip of this step's exchange (host clock)"),
        Var("device_time", "output", 0.0, "s", "the device's clock at its answer (since the device started)"),
        Var("device_status", "output", 0, "", "the device's status bits (2: a command reached it late)"),
        *parameters_from_settings(BridgeSettings),
    )

    def make_core(self):
        from device_bridge.bridge import DeviceBridgeCore

        settings = settings_from_parameters(BridgeSettings, self.values)
        bridge = DeviceBridgeCore(settings)
        try:
            self._state = bridge.connect(self.start_time)
        except Exception:
            bridge.close()
            raise
        return bridge

    def publish_initial_outputs(self) -> None:
        self._publish(self._state)

    def _publish(self, state) -> None:
        v, core = self.values, self.core
        for name, value in zip(STATE_NAMES, state):
            v[name] = value
        v["lost_packets"], v["late_packets"], v["stale_packets"] = core.lost, core.late, core.stale
        v["round_trip_time"], v["device_time"], v["device_status"] = (core.round_trip, core.device_time,
                                                                     core.device_status)

    def step(self, current_time: float, step_size: float) -> None:
        v = self.values
        self._publish(self.core.make_step(current_time + step_size, [v[name] for name in TORQUE_INPUTS]))

    def terminate(self):
        super().terminate()
        if self.core is not None:
            self.core.close()
