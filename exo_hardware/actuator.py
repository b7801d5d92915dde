"""The exoskeleton's actuators: from the commanded torque to the torque at the joint.

Per axis, the command ``tau_cmd`` (held over each communication step, as a DAC holds it)
passes through

1. a dead time ``dead_time`` (driver, bus and computation latency);
2. the motor and transmission dynamics, a first-order lag of bandwidth ``bandwidth``
   (-3 dB, Hz) whose output is saturated in rate (``torque_rate_max``) and in value
   (``torque_max``, symmetric);
3. friction in the transmission, opposing the joint rate ``dq``: Coulomb friction
   ``coulomb_friction * tanh(dq / friction_velocity)`` (regularised so it is smooth at
   rest) plus viscous friction ``viscous_friction * dq``.

Friction compensation (``friction_compensation``, off by default), as drives without a
joint torque sensor do it: the drive adds ``friction_compensation *
tanh(dq_meas / friction_compensation_velocity)`` to its torque reference (after the dead
time, before the lag), with ``dq_meas`` the joint rate it reads (a measurement or an
estimate, never the plant's true rate) and ``friction_compensation`` its nominal Coulomb
friction (a datasheet or identified value, not the friction the model applies); the band
is wider than the rate reading's noise, so that the compensation does not chatter at rest.

``tau_exo`` is the torque that reaches the joint, averaged over the coming step (so a
plant that holds its input over the step integrates the same impulse as the continuous
actuator); the lag is integrated on ``substeps`` sub-steps per communication step.

Presets (the numbers are the order of magnitude of each class, not one device's data):

* ``direct_drive``: a frameless brushless torque motor at the joint, no gearbox
  (the stiff end of wearable actuators): torque bandwidth 50 Hz (current loops close at
  kHz; the structure and the sensor filters limit the torque loop), 1 ms dead time (a
  1 kHz fieldbus cycle), 12 N.m peak (the thesis's flexion limit), 2000 N.m/s, bearing
  and cogging friction 0.02 N.m, viscous 0.002 N.m.s/rad;
* ``cable_drive``: a motor with a gearbox driving the joint through Bowden cables (the
  light, remote-actuated end, as in cable-driven wrist and hand exoskeletons): 10 Hz,
  3 ms, 12 N.m, 300 N.m/s, cable friction 0.15 N.m Coulomb (sheath friction of the order
  of 10 % of the working torque) and 0.02 N.m.s/rad viscous;
* ``ideal``: no actuator dynamics at all, tau_exo = tau_cmd (the ideal loop's assumption);
* ``custom``: the fields below.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, fields

import numpy as np

from cosim_common.settings import ProblemList, setting

N_AXES = 2
PRESET_FIELDS = ("bandwidth", "dead_time", "torque_max", "torque_rate_max", "coulomb_friction", "viscous_friction")
ACTUATOR_PRESETS = {
    "direct_drive": (50.0, 0.001, 12.0, 2000.0, 0.02, 0.002),
    "cable_drive": (10.0, 0.003, 12.0, 300.0, 0.15, 0.02),
}
PRESETS = (*ACTUATOR_PRESETS, "ideal", "custom")


@dataclass
class ActuatorSettings:
    """Actuator options (SI units). A named preset fixes the six dynamic fields, which must
    then stay at their defaults; ``preset = "custom"`` uses them."""

    preset: str = setting("direct_drive", "", "direct_drive, cable_drive, ideal or custom (the fields below)")
    bandwidth: float = setting(50.0, "Hz", "custom: motor and transmission torque bandwidth (-3 dB), (0, 1e5]")
    dead_time: float = setting(0.001, "s", "custom: dead time from command to torque, [0, 0.1]")
    torque_max: float = setting(12.0, "N.m", "custom: torque saturation (symmetric), (0, 1e3]")
    torque_rate_max: float = setting(2000.0, "N.m/s", "custom: torque-rate saturation, (0, 1e9]")
    coulomb_friction: float = setting(0.02, "N.m", "custom: Coulomb friction torque, [0, 10]")
    viscous_friction: float = setting(0.002, "N.m.s/rad", "custom: viscous friction, [0, 10]")
    friction_velocity: float = setting(0.01, "rad/s", "rate over which Coulomb friction builds up (tanh), (0, 10]")
    friction_compensation: float = setting(0.0, "N.m", "nominal Coulomb friction the drive adds to its torque "
                                           "reference in the direction of the rate it reads (dq_meas; 0: no "
                                           "compensation), [0, 10]; not with preset ideal")
    friction_compensation_velocity: float = setting(0.05, "rad/s", "rate over which the compensation builds "
                                                    "up (tanh), (0, 10]")
    sample_time: float = setting(0.005, "s", "communication step (the command is held over it), (0, 0.1]")
    substeps: int = setting(10, "", "integration sub-steps per communication step, [1, 1000]")

    def dynamics(self) -> tuple[float, ...]:
        """The six dynamic parameters in ``PRESET_FIELDS`` order, from the preset or the fields."""
        if self.preset in ACTUATOR_PRESETS:
            return ACTUATOR_PRESETS[self.preset]
        if self.preset == "ideal":
            return (math.inf, 0.0, math.inf, math.inf, 0.0, 0.0)
        return tuple(getattr(self, name) for name in PRESET_FIELDS)

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("preset", self.preset, PRESETS)
        p.check_range("bandwidth", self.bandwidth, 0.0, 1e5, "Hz", low_open=True)
        p.check_range("dead_time", self.dead_time, 0.0, 0.1, "s")
        p.check_range("torque_max", self.torque_max, 0.0, 1e3, "N*m", low_open=True)
        p.check_range("torque_rate_max", self.torque_rate_max, 0.0, 1e9, "N*m/s", low_open=True)
        p.check_range("coulomb_friction", self.coulomb_friction, 0.0, 10.0, "N*m")
        p.check_range("viscous_friction", self.viscous_friction, 0.0, 10.0, "N*m*s/rad")
        p.check_range("friction_velocity", self.friction_velocity, 0.0, 10.0, "rad/s", low_open=True)
        p.check_range("friction_compensation", self.friction_compensation, 0.0, 10.0, "N*m")
        p.check_range("friction_compensation_velocity", self.friction_compensation_velocity, 0.0, 10.0, "rad/s",
                      low_open=True)
        if self.preset == "ideal" and self.friction_compensation != 0:
            p.append(f"friction_compensation must be 0 with preset 'ideal' (it has no friction), "
                     f"got {self.friction_compensation!r}")
        p.check_range("sample_time", self.sample_time, 0.0, 0.1, "s", low_open=True)
        p.check_integer("substeps", self.substeps, 1, 1000)
        if self.preset != "custom":
            defaults = ActuatorSettings()
            for f in fields(self):
                if f.name in PRESET_FIELDS and getattr(self, f.name) != getattr(defaults, f.name):
                    p.append(f"{f.name} is set to {getattr(self, f.name)!r} but preset {self.preset!r} "
                             f"fixes it; use preset = 'custom' or leave it at {getattr(defaults, f.name)!r}")
        return p


class ActuatorCore:
    """``make_step(t, tau_cmd, dq, dq_meas)`` -> the mean joint torque [RUD, FE] (N*m) over
    [t, t + sample_time), for the command ``tau_cmd`` set at t, the joint rate ``dq``
    (rad/s) at t and the rate ``dq_meas`` (rad/s) the friction compensation reads at t;
    then the actuator's state is at t + sample_time. Call once per step."""

    def __init__(self, settings: ActuatorSettings, start_time: float = 0.0):
        ProblemList(settings.validate()).raise_if_any("actuator settings")
        self.settings = s = settings
        (bandwidth, self.dead_time, self.torque_max, self.rate_max,
         self.coulomb, self.viscous) = s.dynamics()
        self.ideal = s.preset == "ideal"
        self.dt = s.sample_time / s.substeps
        # exact first-order lag over one sub-step with its input held: the end value decays
        # by ``decay`` towards the input, the mean over the sub-step by ``mean_decay``
        time_constant = 1.0 / (2.0 * math.pi * bandwidth)
        self.decay = math.exp(-self.dt / time_constant) if time_constant > 0 else 0.0
        self.mean_decay = (1.0 - self.decay) * time_constant / self.dt
        self.motor = np.zeros(N_AXES)       # motor torque at the current time (N*m)
        # commands issued (time, value); the one in force at s is the last issued at or before s - dead_time
        self._commands: deque = deque([(float(start_time) - 1.0, (0.0, 0.0))])

    def checkpoint(self):
        """What ``make_step`` changes, for ``restore`` (to redo a step at the same time)."""
        return self.motor.copy(), tuple(self._commands)

    def restore(self, checkpoint) -> None:
        motor, commands = checkpoint
        self.motor, self._commands = motor.copy(), deque(commands)

    def _command_at(self, time_s: float) -> tuple[float, float]:
        commands = self._commands
        while len(commands) > 1 and commands[1][0] <= time_s + 1e-12:
            commands.popleft()
        return commands[0][1]

    def make_step(self, t: float, tau_cmd, dq, dq_meas=(0.0, 0.0)) -> np.ndarray:
        s = self.settings
        if self.ideal:
            return np.array(tau_cmd, dtype=float)
        self._commands.append((float(t), tuple(float(v) for v in tau_cmd)))
        dt, decay, mean_decay = self.dt, self.decay, self.mean_decay
        max_change, limit = self.rate_max * dt, self.torque_max
        motor = [float(v) for v in self.motor]
        total = [0.0, 0.0]
        compensation = [s.friction_compensation * math.tanh(float(v) / s.friction_compensation_velocity)
                        for v in dq_meas] if s.friction_compensation else (0.0, 0.0)
        # plain floats: two axes and a few sub-steps are cheaper than small numpy arrays
        for i in range(s.substeps):
            targets = self._command_at(t + i * dt - self.dead_time)
            for a in range(2):
                m, target = motor[a], targets[a] + compensation[a]
                lagged = target + (m - target) * decay
                nxt = min(max(lagged, m - max_change), m + max_change)
                nxt = min(max(nxt, -limit), limit)
                # the lag's exact mean where it is free, the trapezoid (a ramp) where it is saturated
                total[a] += target + (m - target) * mean_decay if nxt == lagged else 0.5 * (m + nxt)
                motor[a] = nxt
        self.motor = np.array(motor)
        dq = np.asarray(dq, dtype=float)
        friction = self.coulomb * np.tanh(dq / s.friction_velocity) + self.viscous * dq
        return np.array(total) / s.substeps - friction
