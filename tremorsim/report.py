"""Reports of recorded runs, for ``tremorsim report`` and the demo: ``report.md`` and a
self-contained ``report.html`` with the same content (``tremorsim.report_document``). A
report opens with what was run (every setting that differs from the FMUs' defaults), defines
every column of its metrics table, states the one window its metrics cover, and shows
figures that can be read (``tremorsim.report_figures``)."""
from __future__ import annotations

import datetime
import math
from pathlib import Path

from cosim_common.contract import AXES
from orchestrator.recorder import RunData, load_run
from tremorsim import report_figures
from tremorsim.metrics import COLUMNS, RunMetrics, add_suppression, compute_metrics, format_table, table_rows
from tremorsim.report_document import Bullets, Document, Figure, Heading, Paragraph, Table, write_document

TOP_LEVEL = ("stop_time", "step_size", "seed", "algorithm")
# files the reports write into their folder (removed before a report is written again)
REPORT_FILES = ("report.md", "report.html", "angles.png", "angle_grid.png", "counter_torque.png", "spectra.png",
                "step_times.png", "suppression.png", "errors.png", "torques.png")


def metrics_with_baselines(runs: list[RunData], baselines: dict[str, Path] | None = None):
    """Metrics of every run, with tremor-band ratios against each named baseline run."""
    rows = [compute_metrics(r) for r in runs]
    for label, path in (baselines or {}).items():
        base = compute_metrics(load_run(path))
        for row in rows:
            add_suppression(row, base, label)
    return rows


# --- what was run ------------------------------------------------------------------------

def _typed_start(var):
    if var.start is None:
        return None
    if var.type == "Boolean":
        return str(var.start).lower() in ("true", "1")
    if var.type == "Real":
        return float(var.start)
    if var.type == "Integer":
        return int(var.start)
    return str(var.start)


def _defaults(run: RunData) -> dict[str, dict]:
    """instance -> {parameter: start value} from the model description of the FMU the run used
    (empty where that file is gone)."""
    from orchestrator.scenario_types import read_interface

    found = {}
    for name, fmu in run.metadata.get("fmus", {}).items():
        path = Path(fmu.get("path", ""))
        try:
            interface = read_interface(path) if path.is_file() else None
        except Exception:  # an unreadable archive: its settings are listed without defaults
            interface = None
        found[name] = {} if interface is None else {n: _typed_start(v) for n, v in interface.variables.items()}
    return found


def _same(a, b) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-15)
    return a == b


def changed_settings(run: RunData) -> dict[str, object]:
    """``{"instance.parameter": value}`` for every parameter the run set to a value other than
    its FMU's default, and the run's top-level keys (``stop_time``, ``step_size``, ...)."""
    meta = run.metadata
    found = {key: meta[key] for key in TOP_LEVEL if key in meta}
    defaults = _defaults(run)
    for instance, fmu in meta.get("fmus", {}).items():
        for name, value in fmu.get("parameters", {}).items():
            default = defaults.get(instance, {}).get(name)
            if default is None or not _same(value, default):
                found[f"{instance}.{name}"] = value
    return found


def setting_value(run: RunData, instance: str, name: str):
    """The value ``instance.name`` had in the run: the scenario's, else its FMU's default
    (None when the run has no such instance or variable)."""
    fmu = run.metadata.get("fmus", {}).get(instance)
    if fmu is None:
        return None
    if name in fmu.get("parameters", {}):
        return fmu["parameters"][name]
    return _defaults(run).get(instance, {}).get(name)


def _shown(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str) and ("/" in value or "\\" in value):
        return Path(value).name  # a file: its name (the full path is in run.json)
    return f"{value:g}" if isinstance(value, float) else str(value)


def settings_blocks(runs: list[RunData], labels: list[str]) -> list:
    """The settings shared by every run (one table), then each run's own (another)."""
    changed = [changed_settings(r) for r in runs]
    shared = {k: v for k, v in changed[0].items() if all(k in c and _same(c[k], v) for c in changed[1:])}
    blocks = [Table(("setting", "value"), tuple((f"`{k}`", _shown(v)) for k, v in shared.items()),
                    caption="Settings of every run (those that differ from the FMUs' defaults, and the run length)")]
    rows = []
    for run, label, c in zip(runs, labels, changed):
        own = ", ".join(f"`{k}` = {_shown(v)}" for k, v in c.items() if k not in shared)
        rows.append((label, run.metadata.get("scenario", ""), run.metadata.get("description", ""), own or "-"))
    blocks.append(Table(("run", "shipped scenario", "what it is", "its own settings"), tuple(rows),
                        caption="The runs"))
    return blocks


def columns_block(labels: list[str]) -> Bullets:
    """What each metrics column means; ``labels``: the baselines of the ratio columns."""
    items = []
    for name, text in COLUMNS.items():
        if "{label}" in name:
            items += [f"**{name.format(label=lab)}**: {text.format(label=lab)}" for lab in labels]
        else:
            items.append(f"**{name}**: {text}")
    return Bullets(tuple(items))


def metrics_table(rows: list[RunMetrics], caption: str = "") -> Table:
    header, body = table_rows(rows)
    return Table(tuple(header), tuple(tuple(r) for r in body), caption)


def window_sentence(rows: list[RunMetrics]) -> str:
    windows = sorted({r.window for r in rows})
    bands = sorted({r.tremor_band for r in rows})
    quiet = sorted({axis.upper() for r in rows if r.tremor_axes for axis, on in zip(AXES, r.tremor_axes) if not on})
    text = ("Every metric covers one window, " + ", ".join(f"t = {a:g}-{b:g} s" for a, b in windows)
            + " (the first second, the settling, is left out); angles in degrees, torques in N.m, each cell "
            "RUD / FE. Tremor band " + ", ".join(f"{lo:g}-{hi:g} Hz" for lo, hi in bands) + ".")
    if quiet:
        text += (f" **{', '.join(quiet)} carries no tremor** in these runs (the tremor source does not drive it: "
                 "a replayed record moves FE only), so its band RMS is the controller's own motion and "
                 "it gets no ratio (-).")
    return text


def figure_blocks(runs: list[RunData], labels: list[str], out_dir: Path, band, tremor_axes=AXES,
                  prefix: str = "") -> list:
    """The time figures (angle grid, counter-torque), the spectra and the step times."""
    out_dir = Path(out_dir)
    axis = "fe" if "fe" in tremor_axes else tremor_axes[0]
    made = [
        (report_figures.angle_grid(runs, labels, out_dir / f"{prefix}angle_grid.png", axis), "angle_grid",
         f"The {axis.upper()} angle of each run: the whole run (left) and a 1 s window (right), same scale."),
        (report_figures.counter_torque_grid(runs, labels, out_dir / f"{prefix}counter_torque.png", band, axis),
         "counter_torque", "What the exoskeleton does against the tremor: minus the true tremor torque (grey) and "
         "the tremor-band part of the exoskeleton command (red); blue: their sum in the band, what is left to move the "
         "wrist (its RMS over the metrics window in each title). A perfect canceller lies on the grey line."),
        (report_figures.spectra(runs, labels, out_dir / f"{prefix}spectra.png", band, tuple(tremor_axes)),
         "spectra", "Spectra of the wrist angles over the metrics window (axes with tremor only)."),
        (report_figures.step_times(runs, labels, out_dir / f"{prefix}step_times.png"), "step_times",
         "Wall time per step; below the red line the loop runs faster than real time."),
    ]
    return [Figure(path, caption, prefix + anchor) for path, anchor, caption in made if path is not None]


def remove_stale(out_dir: Path) -> None:
    """Remove the files a report wrote into ``out_dir`` before (and nothing else)."""
    for name in REPORT_FILES:
        (Path(out_dir) / name).unlink(missing_ok=True)


def write_report(run_dirs: list[Path], out_dir: Path, baselines: dict[str, Path] | None = None,
                 title: str = "tremor-cosim report") -> Path:
    """``out_dir/report.md`` and ``report.html`` for ``run_dirs``; returns the Markdown path."""
    runs = [load_run(d) for d in run_dirs]
    labels = [r.path.name for r in runs]
    rows = metrics_with_baselines(runs, baselines)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale(out_dir)
    band = (min(r.tremor_band[0] for r in rows), max(r.tremor_band[1] for r in rows))
    driven = [a for i, a in enumerate(AXES) if any(r.tremor_axes is None or r.tremor_axes[i] for r in rows)]
    doc = Document(title)
    doc.add(Paragraph(f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC from "
                      f"{len(runs)} run(s)."))
    unfinished = [r.path.name for r in runs if not r.finished]
    if unfinished:
        doc.add(Paragraph(f"Unfinished runs, recorded up to their failure: {', '.join(unfinished)}."))
    doc.add(Heading("What was run"), *settings_blocks(runs, labels))
    doc.add(Heading("Metrics"), Paragraph(window_sentence(rows)))
    if baselines:
        doc.add(Paragraph("Ratios divide by the tremor-band RMS of the baseline run: "
                          + ", ".join(f"{k} = `{Path(v).name}`" for k, v in baselines.items()) + "."))
    doc.add(metrics_table(rows), Heading("Columns", 3), columns_block(list(baselines or {})))
    doc.add(Heading("Figures"), *figure_blocks(runs, labels, out_dir, band, driven or AXES))
    md, _ = write_document(doc, out_dir)
    return md


def compare_table(run_dirs: list[Path], baselines: dict[str, Path] | None = None) -> str:
    return format_table(metrics_with_baselines([load_run(d) for d in run_dirs], baselines))


__all__ = ["changed_settings", "columns_block", "compare_table", "figure_blocks", "metrics_table",
           "metrics_with_baselines", "remove_stale", "setting_value", "settings_blocks", "window_sentence",
           "write_report"]
