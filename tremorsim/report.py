"""Reports of recorded runs: ``report.md`` with the metrics table and PNG figures (angles,
tracking errors, torques, tremor spectra, step times), for ``tremorsim report`` and the
demo."""
from __future__ import annotations

import datetime
from pathlib import Path

import numpy as np

from cosim_common.contract import AXES
from tremorsim.metrics import add_suppression, compute_metrics, format_table
from orchestrator.recorder import RunData, load_run

AXIS_LABELS = {"rud": "RUD (deg, + radial)", "fe": "FE (deg, + extension)"}
DEADLINE = 0.005  # s: one communication step at 200 Hz


def metrics_with_baselines(runs: list[RunData], baselines: dict[str, Path] | None = None):
    """Metrics of every run, with tremor-band ratios against each named baseline run."""
    rows = [compute_metrics(r) for r in runs]
    for label, path in (baselines or {}).items():
        base = compute_metrics(load_run(path))
        for row in rows:
            add_suppression(row, base, label)
    return rows


def write_report(run_dirs: list[Path], out_dir: Path, baselines: dict[str, Path] | None = None,
                 title: str = "tremor-cosim report") -> Path:
    runs = [load_run(d) for d in run_dirs]
    rows = metrics_with_baselines(runs, baselines)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {"angles": _plot_angles, "errors": _plot_errors, "torques": _plot_torques,
               "spectra": _plot_spectra, "step_times": _plot_step_times}
    bands = sorted({row.tremor_band for row in rows})
    band = (min(b[0] for b in bands), max(b[1] for b in bands))
    written = {name: plot(runs, out_dir / f"{name}.png", band) if name == "spectra" else plot(runs, out_dir / f"{name}.png")
               for name, plot in figures.items()}
    lines = [f"# {title}", "",
             f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC from "
             f"{len(runs)} run(s). Angles in degrees (RUD / FE), metrics after the first second; "
             "tremor band " + ", ".join(f"{low:g}-{high:g} Hz" for low, high in bands) + ".", ""]
    for run in runs:
        meta = run.metadata
        lines.append(f"- **{run.path.name}**: {meta.get('description') or meta.get('scenario', '')}"
                     + ("" if run.finished else " (unfinished run: recorded up to its failure)"))
    if baselines:
        lines += ["", "Ratios are tremor-band RMS over that of the named baseline run (below 1: "
                  "suppressed): " + ", ".join(f"{k} = {Path(v).name}" for k, v in baselines.items()) + "."]
    lines += ["", "## Metrics", "", format_table(rows), ""]
    for name, path in written.items():
        if path is not None:
            lines += [f"## {name.replace('_', ' ').capitalize()}", "", f"![{name}]({path.name})", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    return report


def _figure(rows: int, title: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, 1, figsize=(10, 2.8 * rows), sharex=True, squeeze=False)
    fig.suptitle(title)
    return plt, fig, axes[:, 0]


def _save(plt, fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_per_axis(runs, path: Path, title: str, values, ylabel, reference: bool = False):
    """One panel per axis, every run overlaid: ``values(run, axis)`` in the panel's unit."""
    plt, fig, axes = _figure(2, title)
    for ax, axis in zip(axes, AXES):
        ref = runs[0].signals.get(f"reference.ref_q_{axis}") if reference else None
        if ref is not None:
            ax.plot(runs[0].time, np.degrees(ref), "k--", lw=1, label="reference")
        for run in runs:
            ax.plot(run.time, values(run, axis), lw=0.8, label=run.path.name)
        ax.set_ylabel(ylabel(axis))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    return _save(plt, fig, path)


def _tracking_error(run, axis):
    q = run[f"plant.q_{axis}"]
    return np.degrees(run.signals.get(f"reference.ref_q_{axis}", np.zeros_like(q)) - q)


def _plot_angles(runs, path):
    return _plot_per_axis(runs, path, "Wrist angles", lambda run, axis: np.degrees(run[f"plant.q_{axis}"]),
                          AXIS_LABELS.get, reference=True)


def _plot_errors(runs, path):
    return _plot_per_axis(runs, path, "Tracking error (reference - angle)", _tracking_error, AXIS_LABELS.get)


def _plot_torques(runs, path):
    with_torque = [r for r in runs if "controller.tau_exo_fe" in r.signals]
    if not with_torque:
        return None
    return _plot_per_axis(with_torque, path, "Exoskeleton torque commands",
                          lambda run, axis: run[f"controller.tau_exo_{axis}"],
                          lambda axis: f"tau_exo_{axis} (N·m)")


def _plot_spectra(runs, path, band):
    from scipy.signal import welch

    plt, fig, axes = _figure(2, "Spectra of the wrist angles (after the first second)")
    for ax, axis in zip(axes, AXES):
        for run in runs:
            keep = run.time >= run.time[0] + 1.0
            rate = 1.0 / np.median(np.diff(run.time))
            f, p = welch(np.degrees(run[f"plant.q_{axis}"][keep]), fs=rate, nperseg=min(1024, keep.sum()))
            ax.semilogy(f, p, lw=0.8, label=run.path.name)
        ax.axvspan(*band, color="orange", alpha=0.15, label="tremor band")
        ax.set_xlim(0, 20)
        ax.set_ylabel(f"PSD {axis} (deg²/Hz)")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, loc="upper right")
    axes[-1].set_xlabel("frequency (Hz)")
    return _save(plt, fig, path)


def _plot_step_times(runs, path):
    timed = [r for r in runs if "master.step_time" in r.signals]
    if not timed:
        return None
    plt, fig, axes = _figure(1, "Wall time of each 5 ms step under the master (thesis Fig. 3.16)")
    ax = axes[0]
    for run in timed:
        ax.plot(run.time, run["master.step_time"] * 1e3, lw=0.6, label=run.path.name)
    ax.axhline(DEADLINE * 1e3, color="red", ls="--", lw=1, label="5 ms deadline")
    ax.set_yscale("log")
    ax.set_ylabel("step wall time (ms)")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper right")
    return _save(plt, fig, path)


def compare_table(run_dirs: list[Path], baselines: dict[str, Path] | None = None) -> str:
    return format_table(metrics_with_baselines([load_run(d) for d in run_dirs], baselines))


__all__ = ["compare_table", "metrics_with_baselines", "write_report"]
