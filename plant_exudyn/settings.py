"""Settings of the forearm-wrist plant (SI units; every problem reported at once).

Each field carries its FMI unit and a one-line description (``setting``); the plant FMU
turns the fields into its parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from cosim_common.contract import TREMOR_HOLDS, ZERO_ORDER
from cosim_common.settings import ProblemList, setting
from wrist_model.hand import DEFAULT_GRAVITY, HAND_PRESETS, WRIST_DAMPING
from wrist_model.wrist_kinematics import WRIST_KINEMATICS

MAX_INTERNAL_STEP = 1e-3  # s: the plant integrates at 1 ms or finer
MAX_EXO_INTERNAL_STEP = 5e-3  # s: with the TAWE (implicit, consistent accelerations at every load change)


@dataclass
class PlantSettings:
    """Forearm-wrist plant options; see ``wrist_model.hand`` for frames and signs.

    The end stops begin 5 deg beyond the thesis's range of motion (RUD -45..25 deg,
    FE -75..75 deg). Gravity is given in the forearm frame: the default is palm down with
    a horizontal forearm; ``(0, 9.80665, 0)`` hangs the hand from a forearm pointing down.
    """

    hand_preset: str = setting("cad", "", "hand preset: cad, mannequin, p5_female, p95_male")
    wrist_kinematics: str = setting("split", "", "split (the authors' wrist: rotation divided between two "
                                    "z-x joint pairs, q_* its Euler angles, body torques) or serial "
                                    "(one RUD then one FE joint, joint torques)")
    mass_scale: float = setting(1.0, "1", "factor on the preset's mass and inertia, (0, 10]")
    damping_rud: float = setting(WRIST_DAMPING, "N.m.s/rad", "wrist viscous damping about RUD, [0, 10]")
    damping_fe: float = setting(WRIST_DAMPING, "N.m.s/rad", "wrist viscous damping about FE, [0, 10]")
    damping_sup: float = setting(WRIST_DAMPING, "N.m.s/rad", "split wrist: viscous damping of the induced "
                                 "supination rate, [0, 10]")
    with_exoskeleton: bool = setting(False, "", "add the TAWE closed chain; tau_exo_* then act at w1, w2")
    exo_damping: float = setting(0.05, "N.m.s/rad", "viscous damping of each TAWE joint, [0, 10]")
    q0_rud: float = setting(0.0, "rad", "initial RUD angle (+ radial), inside the end stops")
    q0_fe: float = setting(0.0, "rad", "initial FE angle (+ extension), inside the end stops")
    dq0_rud: float = setting(0.0, "rad/s", "initial RUD rate, |.| <= 50")
    dq0_fe: float = setting(0.0, "rad/s", "initial FE rate, |.| <= 50")
    tremor_hold: str = setting(ZERO_ORDER, "", "tremor torque inside a step: zero_order (held) or first_order "
                               "(ramped with dtau_tremor_*, each internal step at its midpoint value)")
    internal_step: float = setting(MAX_INTERNAL_STEP, "s",
                              "largest RK4 step inside a macro step, (0, 1e-3] (a shorter macro step is one RK4 step)")
    exo_internal_step: float = setting(2.5e-3, "s", "split wrist or with_exoskeleton: largest "
                                       "generalized-alpha step inside a macro step, (0, 5e-3] (a shorter macro "
                                       "step is one step)")
    gravity_x: float = setting(DEFAULT_GRAVITY[0], "m/s2", "gravity along forearm x (across), [-100, 100]")
    gravity_y: float = setting(DEFAULT_GRAVITY[1], "m/s2", "gravity along forearm y (distal), [-100, 100]")
    gravity_z: float = setting(DEFAULT_GRAVITY[2], "m/s2", "gravity along forearm z (up), [-100, 100]")
    end_stops: bool = setting(True, "", "soft end stops beyond the range of motion")
    stop_rud_lower: float = setting(math.radians(-50.0), "rad", "ulnar end stop angle, [-pi, 0]")
    stop_rud_upper: float = setting(math.radians(30.0), "rad", "radial end stop angle, [0, pi]")
    stop_fe_lower: float = setting(math.radians(-80.0), "rad", "flexion end stop angle, [-pi, 0]")
    stop_fe_upper: float = setting(math.radians(80.0), "rad", "extension end stop angle, [0, pi]")
    stop_stiffness: float = setting(100.0, "N.m/rad", "end stop contact stiffness, (0, 1e4]")
    stop_damping: float = setting(0.5, "N.m.s/rad", "end stop contact damping, [0, 100]")

    @property
    def wrist_damping(self) -> tuple[float, float, float]:
        """Viscous damping of the Euler rates (RUD, FE, induced supination) (N*m*s/rad)."""
        return (self.damping_rud, self.damping_fe, self.damping_sup)

    @property
    def gravity(self) -> tuple[float, float, float]:
        """Gravity vector in the forearm frame (m/s^2)."""
        return (self.gravity_x, self.gravity_y, self.gravity_z)

    def validate(self) -> list[str]:
        """Return every problem found (empty when the settings are valid)."""
        p = ProblemList()
        p.check_choice("hand_preset", self.hand_preset, HAND_PRESETS)
        p.check_choice("wrist_kinematics", self.wrist_kinematics, WRIST_KINEMATICS)
        p.check_range("mass_scale", self.mass_scale, 0.0, 10.0, "(-)", low_open=True)
        p.check_choice("tremor_hold", self.tremor_hold, TREMOR_HOLDS)
        p.check_ranges(self, ("damping_rud", "damping_fe", "damping_sup"), 0.0, 10.0, "N*m*s/rad")
        p.check_bool("with_exoskeleton", self.with_exoskeleton)
        p.check_range("exo_damping", self.exo_damping, 0.0, 10.0, "N*m*s/rad")
        p.check_range("internal_step", self.internal_step, 0.0, MAX_INTERNAL_STEP, "s",
                      low_open=True)
        p.check_range("exo_internal_step", self.exo_internal_step, 0.0, MAX_EXO_INTERNAL_STEP, "s",
                      low_open=True)
        p.check_ranges(self, ("dq0_rud", "dq0_fe"), -50.0, 50.0, "rad/s")
        p.check_ranges(self, ("gravity_x", "gravity_y", "gravity_z"), -100.0, 100.0, "m/s^2")
        p.check_bool("end_stops", self.end_stops)
        for axis in ("rud", "fe"):
            lower = getattr(self, f"stop_{axis}_lower")
            upper = getattr(self, f"stop_{axis}_upper")
            p.check_range(f"stop_{axis}_lower", lower, -math.pi, 0.0, "rad")
            p.check_range(f"stop_{axis}_upper", upper, 0.0, math.pi, "rad")
            q0 = getattr(self, f"q0_{axis}")
            if self.end_stops is True and _finite(lower, upper):
                p.check_range(f"q0_{axis}", q0, lower, upper, "rad (inside the end stops)")
            else:
                p.check_range(f"q0_{axis}", q0, -math.pi, math.pi, "rad")
        p.check_range("stop_stiffness", self.stop_stiffness, 0.0, 1e4, "N*m/rad", low_open=True)
        p.check_range("stop_damping", self.stop_damping, 0.0, 100.0, "N*m*s/rad")
        return p

    def validate_or_raise(self) -> None:
        ProblemList(self.validate()).raise_if_any("plant settings")


def _finite(*values) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
               for v in values)
