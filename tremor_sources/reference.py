"""Tracking references [RUD, FE] (rad) with their rates (rad/s) and the MPC preview.

Modes:

* ``quasi_periodic``: the authors' generator (thesis 3.2.2): ``components`` harmonics
  evenly spaced over [f_low, f_high] Hz, amplitudes uniform in +-``amplitude`` rad, RUD
  scaled by ``rud_scale``, an axis that would leave the range of motion (``q_rud_min`` ..
  ``q_fe_max``, the controller's bounds) scaled down to fit it
  (``tremor_sources.harmonics.quasi_periodic_reference``);
* ``constant``: a fixed posture (``constant_rud``, ``constant_fe``; zero by default, the
  thesis's stationary case), zero rate;
* ``file``: replay of a CSV file with a header row and the columns ``time_s``,
  ``q_rud_rad``, ``q_fe_rad`` and optionally ``dq_rud_rad_s``, ``dq_fe_rad_s`` (the layout
  ``tremorsim plant-demo`` writes). Angles are interpolated linearly; rates too when given,
  otherwise they are the central differences of the angles. Outside the file's time span
  the reference holds the first / last posture at zero rate. A missing file or column,
a NaN gap or a time column that does not increase raise ``TableFileError`` naming the
file and the column.

``preview(t)`` gives the reference at t, t + h, .., t + N h (h = ``sample_time``).
"""
from __future__ import annotations

from dataclasses import dataclass
import numpy as np

from cosim_common.contract import PREVIEW_STEPS, SAMPLE_TIME  # N: ref_*[k], k = 1..N, at t + k h
from cosim_common.settings import ProblemList, setting
from tremor_sources.harmonics import quasi_periodic_reference
from tremor_sources.csv_table import read_columns
from tremor_sources.options import check_unused_fields
from wrist_model.hand import RANGE_OF_MOTION

MODES = ("quasi_periodic", "constant", "file")
MODE_FIELDS = {
    "quasi_periodic": {"seed", "components", "f_low", "f_high", "amplitude", "rud_scale",
                       "q_rud_min", "q_rud_max", "q_fe_min", "q_fe_max"},
    "constant": {"constant_rud", "constant_fe"},
    "file": {"file"},
}
ANGLE_COLUMNS = ("q_rud_rad", "q_fe_rad")
RATE_COLUMNS = ("dq_rud_rad_s", "dq_fe_rad_s")


@dataclass
class ReferenceSettings:
    """Reference options; fields of the other modes must stay at their defaults."""

    mode: str = setting("quasi_periodic", "", "quasi_periodic, constant or file")
    sample_time: float = setting(SAMPLE_TIME, "s", "preview spacing h = communication step, (0, 1]")
    seed: int = setting(0, "", "seed of the random amplitudes (quasi_periodic; other modes draw nothing), [0, 2**31-1]")
    components: int = setting(10, "", "quasi_periodic: harmonics per axis, [1, 100]")
    f_low: float = setting(0.2, "Hz", "quasi_periodic: lowest harmonic, (0, 5]")
    f_high: float = setting(0.4, "Hz", "quasi_periodic: highest harmonic, [f_low, 5]")
    amplitude: float = setting(0.2, "rad", "quasi_periodic: amplitudes uniform in +-this, [0, 1]")
    rud_scale: float = setting(0.5, "1", "quasi_periodic: factor on the RUD reference, [0, 10]")
    q_rud_min: float = setting(RANGE_OF_MOTION["rud"][0], "rad", "quasi_periodic: range of motion, ulnar "
                               "(the reference stays above), [-pi, 0]")
    q_rud_max: float = setting(RANGE_OF_MOTION["rud"][1], "rad", "quasi_periodic: range of motion, radial "
                               "(the reference stays below), [0, pi]")
    q_fe_min: float = setting(RANGE_OF_MOTION["fe"][0], "rad", "quasi_periodic: range of motion, flexion "
                              "(the reference stays above), [-pi, 0]")
    q_fe_max: float = setting(RANGE_OF_MOTION["fe"][1], "rad", "quasi_periodic: range of motion, extension "
                              "(the reference stays below), [0, pi]")
    constant_rud: float = setting(0.0, "rad", "constant: RUD posture (+ radial), [-pi, pi]")
    constant_fe: float = setting(0.0, "rad", "constant: FE posture (+ extension), [-pi, pi]")
    file: str = setting("", "", "file: CSV with time_s, q_rud_rad, q_fe_rad [, dq_rud_rad_s, dq_fe_rad_s]")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("mode", self.mode, MODES)
        p.check_range("sample_time", self.sample_time, 0.0, 1.0, "s", low_open=True)
        if self.mode not in MODES:
            return p
        # every mode accepts a seed: the master gives each FMU that has one the scenario's seed
        check_unused_fields(p, self, MODE_FIELDS[self.mode] | {"mode", "sample_time", "seed"},
                            f"mode {self.mode!r} uses only {', '.join(sorted(MODE_FIELDS[self.mode]))}")
        p.check_integer("seed", self.seed, 0, 2**31 - 1)
        if self.mode == "quasi_periodic":
            p.check_integer("components", self.components, 1, 100)
            p.check_range("f_low", self.f_low, 0.0, 5.0, "Hz", low_open=True)
            p.check_range("f_high", self.f_high, self.f_low if p.check_finite("f_low", self.f_low) else 0.0,
                          5.0, "Hz")
            p.check_range("amplitude", self.amplitude, 0.0, 1.0, "rad")
            p.check_range("rud_scale", self.rud_scale, 0.0, 10.0, "(-)")
            p.check_ranges(self, ("q_rud_min", "q_fe_min"), -np.pi, 0.0, "rad")
            p.check_ranges(self, ("q_rud_max", "q_fe_max"), 0.0, np.pi, "rad")
        elif self.mode == "constant":
            p.check_range("constant_rud", self.constant_rud, -np.pi, np.pi, "rad")
            p.check_range("constant_fe", self.constant_fe, -np.pi, np.pi, "rad")
        elif not self.file:
            p.append("file must name a CSV file in mode 'file', got ''")
        return p


class ReferenceTrajectoryCore:
    """The reference of ``settings``; ``preview(t)`` gives angles and rates at t + k h."""

    def __init__(self, settings: ReferenceSettings):
        ProblemList(settings.validate()).raise_if_any("reference settings")
        self.settings = settings
        self.offsets = settings.sample_time * np.arange(PREVIEW_STEPS + 1)
        if settings.mode == "quasi_periodic":
            signal = quasi_periodic_reference(settings.seed, settings.components, settings.f_low,
                                              settings.f_high, settings.amplitude, settings.rud_scale,
                                              ((settings.q_rud_min, settings.q_rud_max),
                                               (settings.q_fe_min, settings.q_fe_max)))
            self._evaluate = lambda times: (signal.value(times), signal.rate(times))
        elif settings.mode == "constant":
            posture = np.array([settings.constant_rud, settings.constant_fe])
            self._evaluate = lambda times: (np.tile(posture, (len(times), 1)), np.zeros((len(times), 2)))
        else:
            table = read_columns(settings.file, ANGLE_COLUMNS, RATE_COLUMNS, kind="reference file")
            self._time = table["time_s"]
            self._angles = np.column_stack([table[c] for c in ANGLE_COLUMNS])
            self._rates = (np.column_stack([table[c] for c in RATE_COLUMNS]) if RATE_COLUMNS[0] in table
                           else np.gradient(self._angles, self._time, axis=0))
            self._evaluate = self._replay

    def _replay(self, times: np.ndarray):
        angles = np.column_stack([np.interp(times, self._time, self._angles[:, j]) for j in range(2)])
        rates = np.column_stack([np.interp(times, self._time, self._rates[:, j]) for j in range(2)])
        rates[(times < self._time[0]) | (times > self._time[-1])] = 0.0
        return angles, rates

    def make_step(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The reference at time ``t`` (s) and its preview: angles (N + 1, 2) rad and rates
        (N + 1, 2) rad/s at t + k h, k = 0..N."""
        return self._evaluate(t + self.offsets)
