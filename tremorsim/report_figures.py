"""The reports' figures (PNG, matplotlib): small multiples, one panel per run, so that runs
of a 4-6 Hz oscillation never overlay into solid bands; each time figure beside a zoomed
window; the true tremor torque against the exoskeleton's counter-torque; spectra with
limits set by their peaks; step times as box plots; the spread over several tremors."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from cosim_common.contract import AXES

AXIS_NAMES = {"rud": "RUD (deg, + radial)", "fe": "FE (deg, + extension)"}
DEADLINE = 0.005  # s: one communication step at 200 Hz
ZOOM_S = 1.0      # s shown in the zoomed windows


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path: Path, title: str, bottom: float = 0.0) -> Path:
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, bottom, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def zoom_window(run, settle: float = 1.0) -> tuple[float, float]:
    """``ZOOM_S`` seconds in the middle of the metrics window."""
    start, end = run.time[0] + settle, run.time[-1]
    middle = 0.5 * (start + end)
    low = max(start, middle - 0.5 * ZOOM_S)
    return low, min(end, low + ZOOM_S)


def angle_grid(runs, labels, path: Path, axis: str = "fe", settle: float = 1.0) -> Path:
    """One row per run: the whole run on the left (the settling time shaded), a zoomed window
    on the right; the same angle scale in every panel."""
    plt = _pyplot()
    n = len(runs)
    fig, grid = plt.subplots(n, 2, figsize=(11, 1.25 * n + 0.9), sharey=True, squeeze=False,
                             gridspec_kw={"width_ratios": (3, 1.2)})
    for row, (run, label) in enumerate(zip(runs, labels)):
        q = np.degrees(run[f"plant.q_{axis}"])
        ref = run.signals.get(f"reference.ref_q_{axis}")
        low, high = zoom_window(run, settle)
        zoom = (run.time >= low) & (run.time <= high)
        for ax, keep in ((grid[row, 0], slice(None)), (grid[row, 1], zoom)):
            if ref is not None:
                ax.plot(run.time[keep], np.degrees(ref)[keep], color="0.4", ls="--", lw=0.8)
            ax.plot(run.time[keep], q[keep], color="C0", lw=0.7)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
        grid[row, 0].axvspan(run.time[0], run.time[0] + settle, color="0.85", lw=0)
        grid[row, 0].axvspan(low, high, color="orange", alpha=0.2, lw=0)
        grid[row, 0].set_ylabel(label, fontsize=8, rotation=0, ha="right", va="center")
    grid[0, 0].set_title(f"{AXIS_NAMES[axis]}, whole run (grey: settling, not in the metrics; orange: zoom)",
                         fontsize=9)
    grid[0, 1].set_title(f"zoom, {ZOOM_S:g} s", fontsize=9)
    grid[-1, 0].set_xlabel("time (s)", fontsize=8)
    grid[-1, 1].set_xlabel("time (s)", fontsize=8)
    return _save(plt, fig, path, f"Wrist angle {axis.upper()} per run (deg)")


def counter_torque_grid(runs, labels, path: Path, band, axis: str = "fe", settle: float = 1.0) -> Path | None:
    """Per run with an exoskeleton torque and a recorded tremor torque, over the zoomed window:
    minus the true tremor torque (what would cancel it) against the exoskeleton command's
    tremor-band part (band-passed like the metrics), and their sum (what is left; its RMS over
    the metrics window in each panel's title)."""
    from scipy.signal import butter, sosfiltfilt

    shown = [(r, lab) for r, lab in zip(runs, labels)
             if f"controller.tau_exo_{axis}" in r.signals and f"tremor.tau_tremor_{axis}" in r.signals]
    if not shown:
        return None
    plt = _pyplot()
    cols = 2 if len(shown) > 3 else 1
    rows = math.ceil(len(shown) / cols)
    fig, grid = plt.subplots(rows, cols, figsize=(11, 1.6 * rows + 1.0), sharey=True, squeeze=False)
    for ax in grid.flat[len(shown):]:
        ax.set_visible(False)
    for ax, (run, label) in zip(grid.flat, shown):
        rate = 1.0 / np.median(np.diff(run.time))
        sos = butter(4, [band[0], min(band[1], 0.45 * rate)], btype="bandpass", fs=rate, output="sos")
        keep = run.time >= run.time[0] + settle
        counter = np.full_like(run.time, np.nan)
        counter[keep] = sosfiltfilt(sos, run[f"controller.tau_exo_{axis}"][keep])
        low, high = zoom_window(run, settle)
        zoom = (run.time >= low) & (run.time <= high)
        ax.plot(run.time[zoom], -run[f"tremor.tau_tremor_{axis}"][zoom], color="0.35", lw=1.2,
                label="- true tremor torque")
        ax.plot(run.time[zoom], counter[zoom], color="C3", lw=1.0, label="exoskeleton, tremor band")
        left = np.full_like(run.time, np.nan)   # what is left to move the wrist, in the band
        left[keep] = sosfiltfilt(sos, run[f"tremor.tau_tremor_{axis}"][keep]) + counter[keep]
        ax.plot(run.time[zoom], left[zoom], color="C0", lw=0.8, label="what is left (their sum, in the band)")
        ax.set_title(f"{label}: left {np.sqrt(np.nanmean(left[keep] ** 2)):.4f} N.m RMS", fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    grid[0, 0].set_ylabel("N.m", fontsize=8)
    handles, names = grid[0, 0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=3, fontsize=8, frameon=False)
    return _save(plt, fig, path, f"{axis.upper()}: minus the true tremor torque against the exoskeleton's "
                 f"counter-torque ({band[0]:g}-{band[1]:g} Hz part), {ZOOM_S:g} s window", bottom=0.5 / (1.6 * rows + 1.0))


def spectra(runs, labels, path: Path, band, axes=AXES, settle: float = 1.0) -> Path:
    """Welch spectra of the wrist angles over the metrics window, one panel per axis, 0-15 Hz,
    the vertical range set by the highest peak (six decades below it)."""
    from scipy.signal import welch

    plt = _pyplot()
    fig, panels = plt.subplots(1, len(axes), figsize=(11, 3.8), squeeze=False)
    for ax, axis in zip(panels[0], axes):
        peak = 0.0
        for i, (run, label) in enumerate(zip(runs, labels)):
            keep = run.time >= run.time[0] + settle
            rate = 1.0 / np.median(np.diff(run.time))
            f, p = welch(np.degrees(run[f"plant.q_{axis}"][keep]), fs=rate, nperseg=min(1024, keep.sum()))
            inside = f <= 15.0
            peak = max(peak, float(p[inside & (f > 0.5)].max(initial=0.0)))
            ax.semilogy(f[inside], p[inside], lw=0.9, color=f"C{i % 10}", label=label)
        ax.axvspan(*band, color="orange", alpha=0.12, label="tremor band")
        if peak > 0:
            ax.set_ylim(peak * 1e-6, peak * 3)
        ax.set_xlim(0, 15)
        ax.set_title(AXIS_NAMES[axis], fontsize=9)
        ax.set_xlabel("frequency (Hz)", fontsize=8)
        ax.set_ylabel("PSD (deg²/Hz)", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    panels[0, -1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    return _save(plt, fig, path, "Spectra of the wrist angles over the metrics window")


def step_times(runs, labels, path: Path) -> Path | None:
    """Box plot of the wall time of each 5 ms step under the master, per run."""
    timed = [(r, lab) for r, lab in zip(runs, labels) if "master.step_time" in r.signals]
    if not timed:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 3.4))
    ax.boxplot([r["master.step_time"] * 1e3 for r, _ in timed], whis=(1, 99), showfliers=False)
    ax.set_xticks(range(1, len(timed) + 1), [lab for _, lab in timed], fontsize=8, rotation=20)
    ax.axhline(DEADLINE * 1e3, color="red", ls="--", lw=1, label="5 ms: real time")
    ax.set_yscale("log")
    ax.set_ylabel("step wall time (ms)", fontsize=8)
    ax.grid(alpha=0.3, which="both", axis="y")
    ax.legend(fontsize=8, loc="upper left")
    return _save(plt, fig, path, "Wall time per 5 ms step (box: quartiles, whiskers: 1st-99th percentile), "
                 "on this machine under its load")


def suppression_spread(ratios: dict[str, dict[str, float]], path: Path, axis: str = "FE") -> Path:
    """``ratios``: run label -> tremor -> tremor-band RMS over gravity FF; one column per run
    label: a dot per tremor, the mean (bar) and mean +- one standard deviation."""
    plt = _pyplot()
    labels = list(ratios)
    tremors = list(dict.fromkeys(t for per in ratios.values() for t in per))
    fig, ax = plt.subplots(figsize=(11, 4.0))
    for j, tremor in enumerate(tremors):
        xs = [i + (j - (len(tremors) - 1) / 2) * 0.07 for i, lab in enumerate(labels) if tremor in ratios[lab]]
        ys = [ratios[lab][tremor] for lab in labels if tremor in ratios[lab]]
        ax.plot(xs, ys, "o", ms=4, color=f"C{j % 10}", label=tremor)
    for i, lab in enumerate(labels):
        values = np.array(list(ratios[lab].values()))
        if len(values):
            mean, sd = values.mean(), values.std(ddof=1) if len(values) > 1 else 0.0
            ax.hlines(mean, i - 0.3, i + 0.3, color="k", lw=2)
            ax.vlines(i + 0.33, max(mean - sd, values.min() * 0.9), mean + sd, color="k", lw=1)
    ax.set_xticks(range(len(labels)), labels, fontsize=8)
    ax.set_yscale("log")
    ax.axhline(1.0, color="0.5", lw=0.8, ls=":")
    ax.set_ylabel(f"{axis} tremor-band RMS / gravity FF only", fontsize=8)
    ax.grid(alpha=0.3, which="both", axis="y")
    ax.legend(fontsize=7, title="tremor", title_fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5),
              frameon=False)
    return _save(plt, fig, path, f"Suppression per tremor ({axis}; lower is better): dots per tremor, bar the "
                 "mean, line mean ± one standard deviation")


__all__ = ["angle_grid", "counter_torque_grid", "spectra", "step_times", "suppression_spread", "zoom_window"]
