"""Metrics of recorded runs (thesis chapter 3): tracking, tremor suppression, effort,
limits, fallbacks and timing.

Runs are read by signal names: ``plant.q_*`` (wrist angles), ``reference.ref_q_*`` (the
reference; the zero posture when there is none), ``controller.tau_exo_*`` and
``controller.fallback_active``, and every ``*.dostep_time`` plus ``master.step_time``. Every
signal metric (angles, torques, limits, fallbacks) covers one window: from ``settle`` seconds
after the start (default 1 s, as the thesis's tracking bound) to the end. The exoskeleton
torque is split into its static part (below the tremor band: gravity compensation) and its
tremor-band part (the counter-tremor effort); an axis the tremor source does not drive (a
replayed record drives FE only) gets no suppression ratio.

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
    """Per axis [RUD, FE] where it says so; angles in rad, torques in N*m, times in s. Every
    signal metric is taken over ``window`` (from ``settle`` s after the start to the end)."""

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
    window: tuple[float, float] = (0.0, 0.0)        # s: the span every signal metric covers
    tremor_axes: tuple[bool, bool] | None = None    # which axes the tremor source drives (None: no source)
    tremor_torque_rms: tuple[float, float] | None = None   # the true tremor torque, band-passed
    torque_static_rms: tuple[float, float] | None = None   # the command below the band (gravity, posture)
    torque_tremor_rms: tuple[float, float] | None = None   # the command in the band (the counter-tremor effort)


def band_rms(t: np.ndarray, x: np.ndarray, band=ANALYSIS_BAND) -> float:
    """RMS of ``x`` band-passed to ``band`` (Hz) with a zero-phase 4th-order Butterworth."""
    from scipy.signal import butter, sosfiltfilt

    rate = 1.0 / np.median(np.diff(t))
    sos = butter(4, [band[0], min(band[1], 0.45 * rate)], btype="bandpass", fs=rate, output="sos")
    return float(np.sqrt(np.mean(sosfiltfilt(sos, x) ** 2)))


def below_band_rms(t: np.ndarray, x: np.ndarray, band=ANALYSIS_BAND) -> float:
    """RMS of ``x`` low-passed below ``band`` (Hz; zero-phase 4th-order Butterworth at its
    lower edge): the static and slow part of a torque (gravity compensation, posture)."""
    from scipy.signal import butter, sosfiltfilt

    rate = 1.0 / np.median(np.diff(t))
    sos = butter(4, band[0], btype="lowpass", fs=rate, output="sos")
    return float(np.sqrt(np.mean(sosfiltfilt(sos, x) ** 2)))


# an axis whose true tremor torque in the band is below this fraction of the strongest axis's
# has no tremor of its own (a record replayed on FE only gives RUD about 2 % of FE's torque:
# the coupling that holds RUD still)
TREMOR_AXIS_FRACTION = 0.05


def tremor_axes(run: RunData, band, keep) -> tuple[tuple[bool, bool] | None, tuple[float, float] | None]:
    """(which axes the tremor source drives, the true tremor torque's band RMS per axis where
    recorded): a replay of FE only (``replay_axes = "fe"``) drives FE; otherwise the axes whose
    recorded ``tremor.tau_tremor_*`` reaches ``TREMOR_AXIS_FRACTION`` of the strongest; (None,
    None) for a run without a source."""
    from tremor_sources.tremor_source import TremorSourceSettings

    fmus = run.metadata.get("fmus")
    if fmus is not None and "tremor" not in fmus:
        return None, None
    names = [f"tremor.tau_tremor_{a}" for a in AXES]
    rms = tuple(band_rms(run.time[keep], run[n][keep], band) for n in names) \
        if all(n in run.signals for n in names) else None
    s = _instance_settings(run, "tremor", TremorSourceSettings)
    if s.mode == "replay" and s.replay_axes == "fe":
        return (False, True), rms
    if rms is not None:
        return tuple(r > 0 and r >= TREMOR_AXIS_FRACTION * max(rms) for r in rms), rms
    return (True, True), rms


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
        outside_rom += int(np.count_nonzero(((q < low) | (q > high))[keep]))
    torque_rms = torque_peak = outside_torque = static = counter = None
    if all(f"controller.tau_exo_{a}" in signals for a in AXES):
        torques = [signals[f"controller.tau_exo_{a}"][keep] for a in AXES]
        torque_rms = tuple(float(np.sqrt(np.mean(u ** 2))) for u in torques)
        torque_peak = tuple(float(np.max(np.abs(u))) for u in torques)
        static = tuple(below_band_rms(t[keep], u, frequencies) for u in torques)
        counter = tuple(band_rms(t[keep], u, frequencies) for u in torques)
        outside_torque = int(sum(np.count_nonzero((u < limits[a][0] - 1e-9) | (u > limits[a][1] + 1e-9))
                                 for a, u in zip(AXES, torques)))
    fallbacks = int(np.count_nonzero(signals["controller.fallback_active"][keep])) \
        if "controller.fallback_active" in signals else None
    step_time = {name.rsplit(".", 1)[0] if name != "master.step_time" else "master":
                 (float(np.percentile(v, 50)), float(np.percentile(v, 99)), float(np.max(v)))
                 for name, v in signals.items() if name.endswith(".dostep_time") or name == "master.step_time"}
    h = float(np.median(np.diff(t)))
    rtf = run.metadata.get("real_time_factor") or (h / step_time["master"][0] if "master" in step_time else None)
    axes, tremor_torque = tremor_axes(run, frequencies, keep) if has_tremor else (None, None)
    return RunMetrics(run.path.name, float(t[-1] - t[0] + h), tuple(tracking_rms), tuple(tracking_max),
                      tuple(band) if has_tremor else None, torque_rms, torque_peak, outside_rom, outside_torque, fallbacks,
                      step_time, rtf, frequencies, window=(float(t[keep][0]), float(t[-1] + h)),
                      tremor_axes=axes, tremor_torque_rms=tremor_torque, torque_static_rms=static,
                      torque_tremor_rms=counter)


def suppression_ratio(metrics: RunMetrics, baseline: RunMetrics) -> tuple[float, float]:
    """Tremor-band RMS of ``metrics`` over that of ``baseline`` per axis (< 1: suppressed;
    NaN on an axis without tremor, or where the baseline has none)."""
    if metrics.tremor_band_rms is None or baseline.tremor_band_rms is None:
        return (math.nan, math.nan)
    driven = baseline.tremor_axes or (True, True)
    return tuple(m / b if b > 0 and d else math.nan
                 for m, b, d in zip(metrics.tremor_band_rms, baseline.tremor_band_rms, driven))


def add_suppression(metrics: RunMetrics, baseline: RunMetrics, label: str) -> None:
    """Record ``suppression_ratio(metrics, baseline)`` under ``label``."""
    metrics.suppression_vs[label] = suppression_ratio(metrics, baseline)


# the table's columns and what each means (the reports print these definitions)
COLUMNS = {
    "run": "the run folder's name",
    "track RMS (deg)": "RMS of reference - angle (the zero posture where there is no reference)",
    "track max (deg)": "largest |reference - angle|",
    "tremor-band RMS (deg)": "RMS of the wrist angle band-passed to the tremor band (zero-phase 4th-order Butterworth)",
    "ratio vs {label}": "tremor-band RMS over that of the baseline run {label} (below 1: suppressed); "
                        "none on an axis without tremor",
    "counter-torque RMS (N.m)": "RMS of the exoskeleton command tau_exo band-passed to the tremor band: the "
                                "effort spent against the tremor",
    "static torque RMS (N.m)": "RMS of tau_exo low-passed below the tremor band: gravity compensation and "
                               "posture, the same for every controller",
    "torque peak (N.m)": "largest |tau_exo|",
    "outside ROM": "samples with an angle outside the controller's range of motion (q_*_min, q_*_max)",
    "over torque limit": "samples with tau_exo outside the controller's limits (tau_*_min, tau_*_max)",
    "fallbacks": "steps on which the MPC used its fallback (an unsolved QP); - for a run without MPC",
    "step p50/p99 (ms)": "median and 99th percentile wall time of one 5 ms step under the master, on this "
                         "machine under its load",
    "RTF": "real-time factor: simulated time over wall time of the whole run",
}


def format_pair(values, scale: float = 1.0, fmt: str = "{:.3f}") -> str:
    """``RUD / FE`` of per-axis ``values`` times ``scale``; ``-`` for None or a NaN axis."""
    if values is None:
        return "-"
    return " / ".join("-" if math.isnan(v) else fmt.format(v * scale) for v in values)


def table_rows(rows: list[RunMetrics]) -> tuple[list[str], list[list[str]]]:
    """(header, body) of the metrics table: one row per run; angles in degrees, RUD / FE
    (``COLUMNS`` defines each column). A ratio on an axis without tremor shows as ``-``."""
    labels = list(dict.fromkeys(label for r in rows for label in r.suppression_vs))
    header = ["run", "track RMS (deg)", "track max (deg)", "tremor-band RMS (deg)",
              *[f"ratio vs {label}" for label in labels], "counter-torque RMS (N.m)", "static torque RMS (N.m)",
              "torque peak (N.m)", "outside ROM", "over torque limit", "fallbacks", "step p50/p99 (ms)", "RTF"]
    body = []
    for r in rows:
        master = r.step_time.get("master")
        body.append([r.name, format_pair(r.tracking_rms, 180 / math.pi), format_pair(r.tracking_max, 180 / math.pi),
                     format_pair(r.tremor_band_rms, 180 / math.pi),
                     *[format_pair(r.suppression_vs.get(label), fmt="{:.2f}") for label in labels],
                     format_pair(r.torque_tremor_rms), format_pair(r.torque_static_rms), format_pair(r.torque_peak),
                     str(r.samples_outside_rom),
                     "-" if r.samples_outside_torque_limits is None else str(r.samples_outside_torque_limits),
                     "-" if r.fallbacks is None else str(r.fallbacks),
                     "-" if master is None else f"{master[0] * 1e3:.3f} / {master[1] * 1e3:.3f}",
                     "-" if r.real_time_factor is None else f"{r.real_time_factor:.1f}x"])
    return header, body


def format_table(rows: list[RunMetrics]) -> str:
    """``table_rows`` as aligned text."""
    header, body = table_rows(rows)
    widths = [max(len(str(row[i])) for row in [header] + body) for i in range(len(header))]
    lines = [" | ".join(h.ljust(w) for h, w in zip(header, widths)),
             "-|-".join("-" * w for w in widths)]
    lines += [" | ".join(str(c).ljust(w) for c, w in zip(row, widths)) for row in body]
    return "\n".join(lines)


def summary_lines(m: RunMetrics) -> list[str]:
    """A few lines on one run, for the end of ``tremorsim run``: angles in degrees, RUD / FE."""
    deg = 180 / math.pi

    def pair(values, scale=1.0, fmt="{:.3f}"):
        return " / ".join(fmt.format(v * scale) for v in values)

    lines = [f"metrics over t = {m.window[0]:g}-{m.window[1]:g} s, RUD / FE:",
             f"  tracking error     RMS {pair(m.tracking_rms, deg)} deg, max {pair(m.tracking_max, deg)} deg"]
    if m.tremor_band_rms is not None:
        axes = m.tremor_axes or (True, True)
        quiet = [a.upper() for a, driven in zip(AXES, axes) if not driven]
        lines.append(f"  tremor band        {m.tremor_band[0]:g}-{m.tremor_band[1]:g} Hz: angle RMS "
                     f"{pair(m.tremor_band_rms, deg)} deg" + (f" ({', '.join(quiet)}: no tremor)" if quiet else ""))
        if m.tremor_torque_rms is not None:
            lines.append(f"  tremor torque      RMS {pair(m.tremor_torque_rms)} N.m (true, in the band)")
    if m.torque_rms is not None:
        lines.append(f"  exoskeleton torque static {pair(m.torque_static_rms)} N.m, counter-tremor "
                     f"{pair(m.torque_tremor_rms)} N.m (RMS), peak {pair(m.torque_peak)} N.m")
    limits = [f"{m.samples_outside_rom} sample(s) outside the range of motion"]
    if m.samples_outside_torque_limits is not None:
        limits.append(f"{m.samples_outside_torque_limits} over the torque limits")
    if m.fallbacks is not None:
        limits.append(f"{m.fallbacks} MPC fallback step(s)")
    lines.append("  limits             " + ", ".join(limits))
    master = m.step_time.get("master")
    if master is not None:
        lines.append(f"  step wall time     median {master[0] * 1e3:.2f} ms, p99 {master[1] * 1e3:.2f} ms"
                     + ("" if m.real_time_factor is None else f"; {m.real_time_factor:.1f}x real time"))
    return lines
