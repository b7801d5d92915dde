"""The thesis's preprocessing (section 2.2, Fig. 2.1), from a raw record to signals on one
time base.

sEMG: high-pass (DC removal), low-pass 500 Hz, 60 Hz notch, each a zero-phase 5th-order
Butterworth IIR filter (forward-backward, so no delay), then the envelope as the RMS over a
centred 50 ms window (the thesis rectifies first; the RMS of a rectified signal is the RMS
of the signal, so the rectification needs no separate step).
Wrist angles: the gyroscope's FE (and RUD) rate integrated (trapezoid rule) and band-passed
1-20 Hz (zero-phase), which removes the gyroscope bias ramp, posture drift and noise.
Everything is then resampled onto one grid at ``rate_hz`` (1 kHz as in the thesis; 200 Hz
for the in-loop model): a zero-phase anti-alias low-pass at 0.45 x the new rate where the
rate goes down, then a cubic spline.

The filters see the whole record (as in the thesis); they use no statistic of the data, so
the train/test split in ``tremor_data.dataset`` can come afterwards without leaking scale.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim_common.settings import ProblemList, setting, settings_from_mapping
from tremor_data.record import TremorRecord

PROCESSED_CHANNELS = ("emg_flexor", "emg_extensor", "angle_fe", "angle_rud")
PROCESSED_UNITS = {"emg_flexor": "V", "emg_extensor": "V", "angle_fe": "rad", "angle_rud": "rad"}
ANTI_ALIAS_FRACTION = 0.45  # of the new rate: below its Nyquist frequency with a margin


@dataclass
class PreprocessSettings:
    """Options of the section-2.2 preprocessing (SI units)."""

    emg_highpass_hz: float = setting(10.0, "Hz", "sEMG high-pass corner (DC and motion artefact removal), (0, 100]")
    emg_lowpass_hz: float = setting(500.0, "Hz", "sEMG low-pass corner, below the sEMG Nyquist frequency")
    notch_hz: float = setting(60.0, "Hz", "power-line frequency removed from the sEMG (50 or 60), [20, 500]")
    notch_width_hz: float = setting(2.0, "Hz", "width of the band-stop around notch_hz, (0, 10]")
    filter_order: int = setting(5, "", "order of each Butterworth filter (zero-phase: applied twice), 1..10")
    envelope_window_s: float = setting(0.050, "s", "centred moving-RMS window of the envelope, [0.005, 1]")
    angle_low_hz: float = setting(1.0, "Hz", "angle band-pass lower corner, (0, angle_high_hz)")
    angle_high_hz: float = setting(20.0, "Hz", "angle band-pass upper corner, below the IMU Nyquist frequency")
    rate_hz: float = setting(1000.0, "Hz", "rate of the common output grid, [50, 5000]")

    @classmethod
    def from_mapping(cls, options: dict) -> "PreprocessSettings":
        """Build from a dict; unknown keys are an error."""
        return settings_from_mapping(cls, options, "preprocessing settings")

    def validate(self, record: TremorRecord | None = None) -> list[str]:
        """Every problem at once; with ``record``, also the corners against its rates."""
        p = ProblemList()
        p.check_range("emg_highpass_hz", self.emg_highpass_hz, 0.0, 100.0, "Hz", low_open=True)
        p.check_range("emg_lowpass_hz", self.emg_lowpass_hz, 0.0, None, "Hz", low_open=True)
        p.check_range("notch_hz", self.notch_hz, 20.0, 500.0, "Hz")
        p.check_range("notch_width_hz", self.notch_width_hz, 0.0, 10.0, "Hz", low_open=True)
        p.check_integer("filter_order", self.filter_order, 1, 10)
        p.check_range("envelope_window_s", self.envelope_window_s, 0.005, 1.0, "s")
        p.check_range("angle_high_hz", self.angle_high_hz, 0.0, None, "Hz", low_open=True)
        if p.check_finite("angle_high_hz", self.angle_high_hz, "Hz"):
            p.check_range("angle_low_hz", self.angle_low_hz, 0.0, self.angle_high_hz, "Hz",
                          low_open=True, high_open=True)
        p.check_range("rate_hz", self.rate_hz, 50.0, 5000.0, "Hz")
        if record is not None and not p:
            p.check_range("emg_lowpass_hz", self.emg_lowpass_hz, self.emg_highpass_hz,
                          record.emg_rate_hz / 2, f"Hz (between the high-pass corner and the "
                          f"sEMG Nyquist frequency of {record.source.name})", high_open=True)
            p.check_range("notch_hz", self.notch_hz, 0.0, record.emg_rate_hz / 2 - self.notch_width_hz,
                          "Hz (below the sEMG Nyquist frequency)", low_open=True)
            p.check_range("angle_high_hz", self.angle_high_hz, self.angle_low_hz, record.imu_rate_hz / 2,
                          f"Hz (below the IMU Nyquist frequency of {record.source.name})",
                          low_open=True, high_open=True)
        return p


@dataclass
class ProcessedRecord:
    """Preprocessed signals of one record on a common grid.

    Attributes:
        subject, condition, source: from the raw record.
        rate_hz: grid rate (Hz); ``t`` the grid times (s, the record's clock).
        channels: ``emg_flexor``, ``emg_extensor`` (RMS envelopes, V), ``angle_fe``,
            ``angle_rud`` (tremor angles, rad; positive = extension / radial deviation).
        settings: the preprocessing options used.
    """

    subject: str
    condition: str
    source: Path
    rate_hz: float
    t: np.ndarray
    channels: dict[str, np.ndarray]
    settings: PreprocessSettings = field(default_factory=PreprocessSettings)

    @property
    def units(self) -> dict[str, str]:
        return dict(PROCESSED_UNITS)


# --- filters (each usable on its own) ------------------------------------------------------

def emg_filter_sos(fs: float, settings: PreprocessSettings) -> np.ndarray:
    """Second-order sections of high-pass, low-pass and notch in one cascade (at ``fs`` Hz)."""
    from scipy.signal import butter

    order = settings.filter_order
    half = settings.notch_width_hz / 2
    return np.vstack([
        butter(order, settings.emg_highpass_hz, "highpass", fs=fs, output="sos"),
        butter(order, settings.emg_lowpass_hz, "lowpass", fs=fs, output="sos"),
        butter(order, [settings.notch_hz - half, settings.notch_hz + half], "bandstop", fs=fs,
               output="sos"),
    ])


def zero_phase(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Forward-backward filtering: the squared magnitude response and no phase shift."""
    from scipy.signal import sosfiltfilt

    return sosfiltfilt(sos, x)


def filter_emg(x: np.ndarray, fs: float, settings: PreprocessSettings) -> np.ndarray:
    """Band-limited, notch-filtered sEMG (V) from raw sEMG ``x`` (V) sampled at ``fs`` (Hz)."""
    return zero_phase(emg_filter_sos(fs, settings), np.asarray(x, dtype=float))


def moving_rms(x: np.ndarray, fs: float, window_s: float) -> np.ndarray:
    """RMS over a centred window of ``window_s`` (s), an odd number of samples at ``fs``;
    the window shrinks at the ends to the samples available."""
    x = np.asarray(x, dtype=float)
    half = max(1, int(round(window_s * fs))) // 2
    cumulative = np.concatenate([[0.0], np.cumsum(x * x)])
    idx = np.arange(x.size)
    lo = np.maximum(idx - half, 0)
    hi = np.minimum(idx + half + 1, x.size)
    mean_square = (cumulative[hi] - cumulative[lo]) / (hi - lo)
    return np.sqrt(np.maximum(mean_square, 0.0))  # cumsum rounding can dip below 0


def emg_envelope(x: np.ndarray, fs: float, settings: PreprocessSettings) -> np.ndarray:
    """The thesis's sEMG envelope (V): filtered, rectified, moving RMS."""
    return moving_rms(filter_emg(x, fs, settings), fs, settings.envelope_window_s)


def bandpass(x: np.ndarray, fs: float, low_hz: float, high_hz: float, order: int) -> np.ndarray:
    """Zero-phase Butterworth band-pass ``[low_hz, high_hz]`` at ``fs`` (Hz)."""
    from scipy.signal import butter

    return zero_phase(butter(order, [low_hz, high_hz], "bandpass", fs=fs, output="sos"), x)


def angle_from_rate(t: np.ndarray, rate: np.ndarray, fs: float, settings: PreprocessSettings) -> np.ndarray:
    """Tremor angle (rad) from an angular rate (rad/s) at times ``t`` (s): trapezoid
    integral, then the zero-phase band-pass of ``settings``."""
    from scipy.integrate import cumulative_trapezoid

    angle = cumulative_trapezoid(rate, t, initial=0.0)
    return bandpass(angle, fs, settings.angle_low_hz, settings.angle_high_hz, settings.filter_order)


def resample(t_src: np.ndarray, x: np.ndarray, fs_src: float, t_new: np.ndarray, fs_new: float) -> np.ndarray:
    """``x`` sampled at ``t_src`` (rate ``fs_src``) onto ``t_new`` (rate ``fs_new``): anti-alias
    low-pass (zero-phase, 8th order) when the rate goes down, then a cubic spline."""
    from scipy.interpolate import CubicSpline
    from scipy.signal import butter

    if fs_new < fs_src:
        x = zero_phase(butter(8, ANTI_ALIAS_FRACTION * fs_new, "lowpass", fs=fs_src, output="sos"), x)
    return CubicSpline(t_src, x)(t_new)


def common_grid(record: TremorRecord, rate_hz: float) -> np.ndarray:
    """Grid times (s) at ``rate_hz`` covering the span both sensors recorded."""
    start = max(record.t_emg[0], record.t_imu[0])
    stop = min(record.t_emg[-1], record.t_imu[-1])
    return start + np.arange(int(np.floor((stop - start) * rate_hz)) + 1) / rate_hz


def preprocess(record: TremorRecord, settings: PreprocessSettings | None = None) -> ProcessedRecord:
    """The section-2.2 pipeline: envelopes and tremor angles on one grid at ``settings.rate_hz``."""
    settings = settings or PreprocessSettings()
    ProblemList(settings.validate(record)).raise_if_any(f"preprocessing settings for {record.source}")
    t = common_grid(record, settings.rate_hz)
    channels = {}
    for name in ("emg_flexor", "emg_extensor"):
        envelope = emg_envelope(getattr(record, name), record.emg_rate_hz, settings)
        channels[name] = resample(record.t_emg, envelope, record.emg_rate_hz, t, settings.rate_hz)
    for joint, rate in (("fe", record.gyro_fe), ("rud", record.gyro_rud)):
        angle = angle_from_rate(record.t_imu, rate, record.imu_rate_hz, settings)
        channels[f"angle_{joint}"] = resample(record.t_imu, angle, record.imu_rate_hz, t, settings.rate_hz)
    return ProcessedRecord(subject=record.subject, condition=record.condition, source=record.source,
                           rate_hz=settings.rate_hz, t=t, channels=channels, settings=settings)
