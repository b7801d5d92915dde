"""The tremor source: its settings (synthetic or replayed tremor) and its core.

* ``mode='synthetic'``: ``tremor_sources.synthetic_tremor`` (Parkinsonian, essential or
  custom band; seeded); EMG envelopes zero.
* ``mode='replay'``: ``tremor_sources.recorded_tremor``: a subject recording's tremor
  angles turned into a torque by inverse dynamics of the nominal hand, and its EMG
  envelopes, on the loop's clock.

Besides the true tremor (to the plant) the source gives what a sensor would report, for
the predictor (``tremor_sources.observation``): the tremor torque ``tremor_delay`` s late
(default one step, 5 ms) with optional white noise ``tremor_noise``, and the EMG envelopes
``emg_delay`` s late. ``tremor_delay`` is at least one communication step, or 0 on purpose:
then the predictor sees the very sample the plant integrates in the same step (an
unrealisable, perfect cancellation), and ``warnings`` says so. With ``oracle_preview`` the
source also gives the true tremor at t + k h, k = 1..N, for the predictor's ``oracle``
backend: an upper bound that only simulations have.

Fields that the chosen mode (or preset) does not use must stay at their defaults, so no
option is silently ignored; ``seed`` is accepted in every mode because the master gives
the scenario's seed to every FMU that has one, and the observation fields apply to every
mode.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim_common.contract import PREVIEW_STEPS, SAMPLE_TIME, TREMOR_DELAY
from cosim_common.settings import ProblemList, setting
from tremor_sources.grid_table import GridTable
from tremor_sources.observation import DelayedSensor
from tremor_sources.options import check_unused_fields
from tremor_sources.synthetic_tremor import TREMOR_PRESETS, SyntheticTremor, TremorPreset

MODES = ("synthetic", "replay")
BAND_FIELDS = ("f_low", "f_high", "components", "amplitude", "modulation_depth", "modulation_frequency")
REPLAY_FIELDS = ("record_file", "replay_start", "replay_axes", "hand_preset", "replay_damping")
REPLAY_AXES = ("fe", "both")
# used in every mode: the scenario's seed, and how the predictor observes the tremor
COMMON_FIELDS = ("mode", "seed", "sample_time", "tremor_delay", "tremor_noise", "emg_delay", "oracle_preview")
MAX_DELAY = 1.0  # s
# the observation noise has its own stream ([seed, 1] is the envelope phase), so adding
# noise never changes the true tremor
NOISE_STREAM = 2


@dataclass
class TremorSourceSettings:
    """Tremor source options. With a named preset the band fields must stay at their
    defaults (the preset fixes them); ``preset='custom'`` uses them."""

    mode: str = setting("synthetic", "", "synthetic or replay (of a subject recording)")
    seed: int = setting(0, "", "synthetic: seed of the random amplitudes and envelope phase, [0, 2**31-1]")
    preset: str = setting("parkinsonian", "", "synthetic: parkinsonian, essential or custom (band fields below)")
    f_low: float = setting(3.0, "Hz", "custom: lowest component frequency, (0, 50)")
    f_high: float = setting(6.0, "Hz", "custom: highest component frequency, [f_low, 50)")
    components: int = setting(7, "", "custom: sinusoids per axis, [1, 200]")
    amplitude: float = setting(0.1, "N.m", "custom: sine and cosine amplitudes uniform in +-this, [0, 10]")
    modulation_depth: float = setting(0.0, "1", "custom: amplitude envelope depth, [0, 1)")
    modulation_frequency: float = setting(0.0, "Hz", "custom: amplitude envelope frequency, [0, 2]")
    record_file: str = setting("", "", "replay: tremor record (tremor_data CSV + sidecar, or dataset .mat)")
    replay_start: float = setting(0.0, "s", "replay: record time replayed at loop time 0, [0, 1e5]")
    replay_axes: str = setting("fe", "", "replay: fe (recorded FE motion, RUD held at 0, as the thesis) or both")
    hand_preset: str = setting("cad", "", "replay: nominal hand of the inverse dynamics (wrist_model preset)")
    replay_damping: float = setting(0.1, "N.m.s/rad", "replay: wrist damping of the inverse dynamics, [0, 10]")
    sample_time: float = setting(SAMPLE_TIME, "s", "communication step h (doStep must use it): spacing of the "
                                 "oracle preview, and the shortest non-zero tremor_delay, (0, 1]")
    tremor_delay: float = setting(TREMOR_DELAY, "s", "age of the observed tremor tau_tremor_obs_* (sensor delay): 0 "
                                  "(on purpose; the predictor then sees the sample the plant integrates) or "
                                  "[sample_time, 1]; not a whole number of steps: the tremor at t - delay "
                                  "(interpolated)")
    tremor_noise: float = setting(0.0, "N.m", "standard deviation of white noise on tau_tremor_obs_* (seeded), [0, 10]")
    emg_delay: float = setting(0.005, "s", "age of the observed EMG envelopes emg_obs_*, [0, 1]")
    oracle_preview: bool = setting(False, "", "output the true tremor at t + k h, k = 1..20 "
                                   "(tau_tremor_future_*), for the predictor's oracle backend: an upper bound "
                                   "only simulations have (replay: the record must reach 20 steps past the run)")

    def band(self) -> TremorPreset:
        """The preset's values, or the band fields for ``custom``."""
        if self.preset in TREMOR_PRESETS:
            return TREMOR_PRESETS[self.preset]
        return TremorPreset(*(getattr(self, name) for name in BAND_FIELDS))

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("mode", self.mode, MODES)
        p.check_integer("seed", self.seed, 0, 2**31 - 1)
        self._validate_observation(p)
        if self.mode == "replay":
            self._validate_replay(p)
        elif self.mode == "synthetic":
            self._validate_synthetic(p)
        return p

    def _validate_observation(self, p: ProblemList) -> None:
        p.check_range("sample_time", self.sample_time, 0.0, 1.0, "s", low_open=True)
        if p.check_finite("tremor_delay", self.tremor_delay, "s") and _finite(self.sample_time) \
                and self.tremor_delay != 0.0 and not self.sample_time <= self.tremor_delay <= MAX_DELAY:
            p.append(f"tremor_delay must be 0 (on purpose) or in [{self.sample_time:g}, {MAX_DELAY:g}] s "
                     f"(at least one communication step, sample_time), got {self.tremor_delay!r}")
        p.check_range("tremor_noise", self.tremor_noise, 0.0, 10.0, "N*m")
        p.check_range("emg_delay", self.emg_delay, 0.0, MAX_DELAY, "s")
        p.check_bool("oracle_preview", self.oracle_preview)

    def _validate_replay(self, p: ProblemList) -> None:
        from wrist_model.hand import HAND_PRESETS

        check_unused_fields(p, self, {*COMMON_FIELDS, *REPLAY_FIELDS},
                            f"mode 'replay' uses only {', '.join(REPLAY_FIELDS)}")
        if not self.record_file:
            p.append("record_file must name a tremor record in mode 'replay', got ''")
        p.check_range("replay_start", self.replay_start, 0.0, 1e5, "s")
        p.check_choice("replay_axes", self.replay_axes, REPLAY_AXES)
        p.check_choice("hand_preset", self.hand_preset, HAND_PRESETS)
        p.check_range("replay_damping", self.replay_damping, 0.0, 10.0, "N*m*s/rad")

    def _validate_synthetic(self, p: ProblemList) -> None:
        p.check_choice("preset", self.preset, (*TREMOR_PRESETS, "custom"))
        if self.preset != "custom":
            check_unused_fields(p, self, {*COMMON_FIELDS, "preset"},
                                f"preset {self.preset!r} fixes the band and amplitude (use preset 'custom') "
                                f"and replay fields need mode 'replay'")
            return
        check_unused_fields(p, self, {*COMMON_FIELDS, "preset", *BAND_FIELDS}, "replay fields need mode 'replay'")
        p.check_range("f_low", self.f_low, 0.0, 50.0, "Hz", low_open=True, high_open=True)
        p.check_range("f_high", self.f_high, self.f_low if _finite(self.f_low) else 0.0, 50.0, "Hz",
                      high_open=True)
        p.check_integer("components", self.components, 1, 200)
        p.check_range("amplitude", self.amplitude, 0.0, 10.0, "N*m")
        p.check_range("modulation_depth", self.modulation_depth, 0.0, 1.0, "(-)", high_open=True)
        p.check_range("modulation_frequency", self.modulation_frequency, 0.0, 2.0, "Hz")
        if not p and self.modulation_depth > 0 and 2 * self.modulation_frequency > self.f_high - self.f_low:
            p.append(f"modulation_frequency must be <= (f_high - f_low) / 2 = "
                     f"{(self.f_high - self.f_low) / 2:g} Hz so the envelope's sidebands stay in "
                     f"the band, got {self.modulation_frequency!r}")
        if not p and self.components == 1 and self.f_low != self.f_high:
            p.append(f"f_high must equal f_low with one component, got {self.f_low!r} and {self.f_high!r} Hz")


def _whole_steps(delay: float, h: float) -> int | None:
    """``delay`` (s) in steps of ``h`` (s) when it is a whole number of them, else None."""
    steps = round(delay / h)
    return steps if abs(delay - steps * h) <= 1e-12 * h else None


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and np.isfinite(value)


@dataclass(frozen=True)
class TremorSample:
    """Outputs of the tremor source at one time t.

    Attributes:
        torque: true tremor torque [RUD, FE] (N*m), for the plant.
        emg: true EMG envelopes [flexor, extensor] (V).
        torque_obs: the observed torque, ``tremor_delay`` s late, with noise (N*m).
        emg_obs: the observed envelopes, ``emg_delay`` s late (V).
        future: the true torque at t + k h, k = 1..N, shape (N, 2) (N*m); zeros without
            ``oracle_preview``.
        torque_rate: (torque(t + h) - torque(t)) / h (N*m/s): the slope of the torque over
            the coming step, for a plant that ramps it (first-order hold) instead of holding it.
    """

    torque: np.ndarray
    emg: np.ndarray
    torque_obs: np.ndarray
    emg_obs: np.ndarray
    future: np.ndarray
    torque_rate: np.ndarray


class TremorSourceCore:
    """The tremor source of ``settings``, started at ``start_time`` (s); ``make_step(t)``
    gives the outputs at time ``t`` (s). Call it once per communication point, in order:
    each call draws the next observation noise sample.

    ``signal`` is the ``SyntheticTremor`` or ``RecordedTremor`` behind it; ``warnings``
    lists what a run log should flag (a zero tremor delay)."""

    def __init__(self, settings: TremorSourceSettings, start_time: float = 0.0):
        ProblemList(settings.validate()).raise_if_any("tremor source settings")
        self.settings = settings
        if settings.mode == "replay":
            from tremor_sources.recorded_tremor import RecordedTremor

            self.signal = RecordedTremor(settings.record_file, settings.hand_preset, settings.replay_damping,
                                         settings.replay_axes, settings.replay_start)
        else:
            self.signal = SyntheticTremor(settings.band(), settings.seed)
        rng = np.random.default_rng([settings.seed, NOISE_STREAM])
        self.tremor_sensor = DelayedSensor(self.signal.torque, 2, settings.tremor_delay, start_time,
                                           settings.tremor_noise, rng)
        self.emg_sensor = DelayedSensor(self.signal.envelopes, 2, settings.emg_delay, start_time)
        self.preview_offsets = settings.sample_time * np.arange(1, PREVIEW_STEPS + 1)
        # the signal tabulated on the loop's grid (tremor_sources.grid_table); a sensor delay of
        # whole steps reads rows behind the current one, any other is evaluated when read
        self._tremor_lag = _whole_steps(settings.tremor_delay, settings.sample_time)
        self._emg_lag = _whole_steps(settings.emg_delay, settings.sample_time)
        limit = self.signal.duration if settings.mode == "replay" else None
        self._torque_table = GridTable(self.signal.torque, start_time, settings.sample_time, limit=limit)
        self._emg_table = GridTable(self.signal.envelopes, start_time, settings.sample_time, limit=limit)
        self._no_preview = np.zeros((PREVIEW_STEPS, 2))
        self.warnings = [] if settings.tremor_delay > 0 else [
            "tremor_delay = 0: tau_tremor_obs_* is the very sample the plant integrates over the same step, so a "
            "predictor reading it cancels the tremor perfectly, which no sensor allows; set tremor_delay >= "
            f"sample_time ({settings.sample_time:g} s) for an honest loop"]

    def make_step(self, t: float) -> TremorSample:
        h, sensor = self.settings.sample_time, self.tremor_sensor
        preview = self.settings.oracle_preview
        # every time this step needs the signal at: now, one step ahead (the slope), where the
        # sensor reads it and the oracle's preview; on the grid, rows of the tabulated signal
        rows = self._grid_rows(self._torque_table, t, self._tremor_lag, PREVIEW_STEPS if preview else 1)
        if rows is not None:
            torque, ahead, measured = rows
            future = ahead[:PREVIEW_STEPS] if preview else self._no_preview
        else:   # off the grid (or past a replayed record's end): one evaluation for all the times
            times = [t, t + h, sensor.measured_time(t)]
            if preview:
                torques = self.signal.torque(np.concatenate([times, t + self.preview_offsets]))
                future = torques[3:]
            else:
                torques, future = self.signal.torque(np.array(times)), self._no_preview
            torque, ahead, measured = torques[0], torques[1:2], torques[2]
        rows = self._grid_rows(self._emg_table, t, self._emg_lag, 0)
        if rows is not None:
            emg, _, emg_measured = rows
        else:
            emg, emg_measured = self.signal.envelopes(t), None
        return TremorSample(torque, emg, sensor.read(t, measured), self.emg_sensor.read(t, emg_measured), future,
                            (ahead[0] - torque) / h)

    @staticmethod
    def _grid_rows(table: GridTable, t: float, lag: int | None, ahead: int):
        """``(value at t, values at t + h .. t + ahead h, value where a sensor lag steps late
        reads it)`` from ``table``, or None off the grid (or where the table cannot give
        them); a ``lag`` of None (a delay that is not a whole number of steps) is off the grid."""
        k = table.index(t) if lag is not None else None
        if k is None:
            return None
        low = max(k - lag, 0)   # before the first measurement the sensor reads the start time
        rows = table.rows(low, k + ahead)
        if rows is None:
            return None
        return rows[k - low], rows[k - low + 1:], rows[0]
