"""Metrics of recorded runs (thesis chapter 3): tracking, tremor suppression, effort,
limits, fallbacks and timing.

Runs are read by signal names: ``plant.q_*`` (wrist angles), ``reference.ref_q_*`` (the
reference; the zero posture when there is none), ``controller.tau_exo_*`` and
``controller.fallback_active``, and every ``*.dostep_time`` plus ``master.step_time``. All
angle metrics skip the first ``settle`` seconds (default 1 s, as the thesis's tracking
bound).

A run whose scenario has no ``tremor`` instance has no tremor-band RMS (None): band-passing
a slow reference's tracking gives a number, but no tremor. Limits and the tremor band come
from the run's own parameters (``run.json``): the torque
limits and the range of motion are the ``controller`` instance's (``ControllerSettings``
fields, its defaults where the scenario sets none), the band is ``ANALYSIS_BAND`` widened
to hold the ``tremor`` instance's synthetic tremor band (``TremorSourceSettings.band``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from cosim_common.contract import AXES
from orchestrator.recorder import RunData

ANALYSIS_BAND = (2.0, 8.0)  # Hz: holds the Parkinsonian 3-6 Hz tremor, far above the 0.2-0.4 Hz references


def _instance_settings(run: RunData, instance: str, settings_class):
    """``settings_class`` with the parameters the run's scenario set on ``instance`` (the
    defaults of the class elsewhere, and for a run without metadata)."""
    given = run.metadata.get("fmus", {}).get(instance, {}).get("parameters", {})
    names = {f.name for f in fields(settings_class)}
    return settings_class(**{k: v for k, v in given.items() if k in names})


def run_limits(run: RunData) -> tuple[dict, dict]:
    """Range of motion (rad) and torque limits (N*m) per axis, ``{axis: (low, high)}``, of
    the run's controller."""
    from controller_fmu.settings import ControllerSettings

    s = _instance_settings(run, "controller", ControllerSettings)
    rom = {a: (getattr(s, f"q_{a}_min"), getattr(s, f"q_{a}_max")) for a in AXES}
    torque = {a: (getattr(s, f"tau_{a}_min"), getattr(s, f"tau_{a}_max")) for a in AXES}
    return rom, torque


def tremor_band(run: RunData) -> tuple[float, float]:
    """The band (Hz) the tremor-band RMS is taken in: ``ANALYSIS_BAND``, widened to the
    synthetic tremor band of the run's ``tremor`` instance (a replayed record: unchanged)."""
    from tremor_sources.tremor_source import TremorSourceSettings

    source = run.metadata.get("fmus", {}).get("tremor")
    if source is None:
        return ANALYSIS_BAND
    s = _instance_settings(run, "tremor", TremorSourceSettings)
    if s.mode != "synthetic":
        return ANALYSIS_BAND
    band = s.band()
    return (min(ANALYSIS_BAND[0], band.f_low), max(ANALYSIS_BAND[1], band.f_high))


@dataclass
class RunMetrics:
    """Per axis [RUD, FE] where it says so; angles in rad, torques in N*m, times in s."""

    name: str
    duration: float
    tracking_rms: tuple[float, float]
    tracking_max: tuple[float, float]
    tremor_band_rms: tuple[float, float] | None   # None: the run has no tremor source
    torque_rms: tuple[float, float] | None
    torque_peak: tuple[float, float] | None
    samples_outside_rom: int
    samples_outside_torque_limits: int | None
    fallbacks: int | None
    step_time: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # p50, p99, max
    real_time_factor: float | None = None
    tremor_band: tuple[float, float] = ANALYSIS_BAND  # Hz, of tremor_band_rms
    suppression_vs: dict[str, tuple[float, float]] = field(default_factory=dict)  # band RMS ratios


def band_rms(t: np.ndarray, x: np.ndarray, band=ANALYSIS_BAND) -> float:
    """RMS of ``x`` band-passed to ``band`` (Hz) with a zero-phase 4th-order Butterworth."""
    from scipy.signal import butter, sosfiltfilt

    rate = 1.0 / np.median(np.diff(t))
    sos = butter(4, [band[0], min(band[1], 0.45 * rate)], btype="bandpass", fs=rate, output="sos")
    return float(np.sqrt(np.mean(sosfiltfilt(sos, x) ** 2)))


def compute_metrics(run: RunData, settle: float = 1.0) -> RunMetrics:
    signals = run.signals
    t = run.time
    keep = t >= t[0] + settle
    if np.count_nonzero(keep) < 10:
        raise ValueError(f"{run.path}: the run is too short for metrics after the first {settle:g} s")
    fmus = run.metadata.get("fmus")
    has_tremor = fmus is None or "tremor" in fmus
    rom, limits = run_limits(run)
    frequencies = tremor_band(run)
    tracking_rms, tracking_max, band, outside_rom = [], [], [], 0
    for axis in AXES:
        q = run[f"plant.q_{axis}"]
        reference = signals.get(f"reference.ref_q_{axis}", np.zeros_like(q))
        error = (reference - q)[keep]
        tracking_rms.append(float(np.sqrt(np.mean(error ** 2))))
        tracking_max.append(float(np.max(np.abs(error))))
        band.append(band_rms(t[keep], q[keep], frequencies))
        low, high = rom[axis]
        outside_rom += int(np.count_nonzero((q < low) | (q > high)))
    torque_rms = torque_peak = outside_torque = None
    if all(f"controller.tau_exo_{a}" in signals for a in AXES):
        torques = [signals[f"controller.tau_exo_{a}"] for a in AXES]
        torque_rms = tuple(float(np.sqrt(np.mean(u[keep] ** 2))) for u in torques)
        torque_peak = tuple(float(np.max(np.abs(u))) for u in torques)
        outside_torque = int(sum(np.count_nonzero((u < limits[a][0] - 1e-9) | (u > limits[a][1] + 1e-9))
                                 for a, u in zip(AXES, torques)))
    fallbacks = int(np.count_nonzero(signals["controller.fallback_active"])) \
        if "controller.fallback_active" in signals else None
    step_time = {name.rsplit(".", 1)[0] if name != "master.step_time" else "master":
                 (float(np.percentile(v, 50)), float(np.percentile(v, 99)), float(np.max(v)))
                 for name, v in signals.items() if name.endswith(".dostep_time") or name == "master.step_time"}
    h = float(np.median(np.diff(t)))
    rtf = run.metadata.get("real_time_factor") or (h / step_time["master"][0] if "master" in step_time else None)
    return RunMetrics(run.path.name, float(t[-1] - t[0] + h), tuple(tracking_rms), tuple(tracking_max),
                      tuple(band) if has_tremor else None, torque_rms, torque_peak, outside_rom, outside_torque, fallbacks,
                      step_time, rtf, frequencies)


def suppression_ratio(metrics: RunMetrics, baseline: RunMetrics) -> tuple[float, float]:
    """Tremor-band RMS of ``metrics`` over that of ``baseline`` per axis (< 1: suppressed;
    NaN where the baseline has none)."""
    if metrics.tremor_band_rms is None or baseline.tremor_band_rms is None:
        return (math.nan, math.nan)
    return tuple(m / b if b > 0 else math.nan for m, b in zip(metrics.tremor_band_rms, baseline.tremor_band_rms))


def add_suppression(metrics: RunMetrics, baseline: RunMetrics, label: str) -> None:
    """Record ``suppression_ratio(metrics, baseline)`` under ``label``."""
    metrics.suppression_vs[label] = suppression_ratio(metrics, baseline)


def format_table(rows: list[RunMetrics]) -> str:
    """One row per run; angles in degrees, RUD / FE."""
    def pair(values, scale=1.0, fmt="{:.3f}"):
        return "-" if values is None else " / ".join(fmt.format(v * scale) for v in values)

    labels = list(dict.fromkeys(label for r in rows for label in r.suppression_vs))
    header = ["run", "track RMS (deg)", "track max (deg)", "tremor-band RMS (deg)",
              *[f"ratio vs {label}" for label in labels], "torque RMS (N.m)", "torque peak (N.m)",
              "out ROM", "out torque", "fallbacks", "step p50/p99 (ms)", "RTF"]
    body = []
    for r in rows:
        master = r.step_time.get("master")
        body.append([r.name, pair(r.tracking_rms, 180 / math.pi), pair(r.tracking_max, 180 / math.pi),
                     pair(r.tremor_band_rms, 180 / math.pi),
                     *[pair(r.suppression_vs.get(label), fmt="{:.2f}") for label in labels],
                     pair(r.torque_rms), pair(r.torque_peak), str(r.samples_outside_rom),
                     "-" if r.samples_outside_torque_limits is None else str(r.samples_outside_torque_limits),
                     "-" if r.fallbacks is None else str(r.fallbacks),
                     "-" if master is None else f"{master[0] * 1e3:.3f} / {master[1] * 1e3:.3f}",
                     "-" if r.real_time_factor is None else f"{r.real_time_factor:.0f}x"])
    widths = [max(len(str(row[i])) for row in [header] + body) for i in range(len(header))]
    lines = [" | ".join(h.ljust(w) for h, w in zip(header, widths)),
             "-|-".join("-" * w for w in widths)]
    lines += [" | ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in body]
    return "\n".join(lines)
