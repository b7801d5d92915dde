"""``tremorsim demo``, the main job: the headline comparison of controllers and tremor
predictors over several tremors, with mean and spread, and a report a researcher can read
without the source.

The comparison (``DEMO_RUNS``): gravity feed-forward only (the baseline of the suppression
ratios), PD, MPC, and MPC fed the tremor by the trivial hold, by BMFLC, by the shipped
in-loop network and by the oracle (the true future: the bound that shows how much room a
predictor has). By default it runs with ideal information (the controller reads the plant's
state, the predictor the true tremor one sensor delay late, the torque acts at once) on the
five synthetic subjects S1..S5 (``tremor_data.synthetic``, replayed) and on the scenarios' own
harmonic tremor; ``loop = "measured"`` adds the same rows in the measured loop (``measured_``
rows: sensors, estimator, actuator), which costs several times as much.

Every argument is checked before anything runs; the output folder is emptied first (it must
be a folder an earlier demo wrote, or empty), so no stale run or figure survives.
"""
from __future__ import annotations

import csv
import math
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DEMO_RUNS = (  # (label, shipped scenario): ideal information
    ("gravity_ff", "posture_tremor_gravity_ff"),
    ("pd", "posture_tremor_pd"),
    ("mpc", "posture_tremor_mpc"),
    ("mpc_hold", "posture_tremor_mpc_hold"),
    ("mpc_bmflc", "posture_tremor_mpc_bmflc"),
    ("mpc_network", "posture_tremor_mpc_network"),
    ("mpc_oracle", "posture_tremor_mpc_oracle"),  # the upper bound only simulations have
)
MEASURED_RUNS = (  # the same comparisons in the measured loop (tremorsim.measured_loop)
    ("measured_pd", "measured_posture_tremor_pd"),
    ("measured_mpc", "measured_posture_tremor_mpc"),
    ("measured_mpc_hold", "measured_posture_tremor_mpc_hold"),
    ("measured_mpc_bmflc", "measured_posture_tremor_mpc_bmflc"),
    ("measured_mpc_network", "measured_posture_tremor_mpc_network"),
    ("measured_mpc_oracle", "measured_posture_tremor_mpc_oracle"),
)
HARMONIC = "harmonic"   # the scenarios' own tremor: the authors' generator, Parkinsonian preset, seed 0
SUBJECTS = ("S1", "S2", "S3", "S4", "S5")
DEFAULT_TREMORS = (*SUBJECTS, HARMONIC)
# s per run: 1 s settling, then 5 s of metrics (about 25 periods of a 5 Hz tremor); 42 runs of
# 6 s cost about 200 s of CPU, under two minutes on two cores
DEFAULT_STOP_TIME = 6.0
SETTLE = 1.0               # s left out of every metric
MIN_METRICS_TIME = 2.0     # s of metrics at least (10 periods of the slowest 5 Hz tremor)
RECORD_MARGIN = 2.0        # s of record beyond the run (the oracle's preview, the replay's filters)
LOOPS = ("ideal", "measured", "both")
MARKER = ".tremorsim-demo"  # in a folder the demo wrote: it may empty that folder again
STEP = 0.005
# runs at a time, each in its own process: one more than the CPUs (at most 3), as a run also
# waits (unpacking its FMUs, writing its files); on 2 cores the default demo took 136 s with
# two at a time and 77 s with three (benchmarks/results.md)
DEFAULT_JOBS = min(3, (os.cpu_count() or 1) + 1)


@dataclass(frozen=True)
class DemoSettings:
    """What ``tremorsim demo`` runs."""

    out_dir: Path = Path("runs/demo")
    tremors: tuple[str, ...] = DEFAULT_TREMORS   # S1..S5 and/or "harmonic"
    records: tuple[Path, ...] = ()                # tremor records (a patient's) replayed as well
    stop_time: float = DEFAULT_STOP_TIME          # s
    loop: str = "ideal"                           # ideal | measured | both
    jobs: int = DEFAULT_JOBS                      # runs at a time, each in its own process

    def problems(self) -> list[str]:
        """Every problem at once, before anything runs."""
        found = []
        unknown = [t for t in self.tremors if t not in DEFAULT_TREMORS]
        if unknown:
            found.append(f"tremors: unknown {', '.join(map(repr, unknown))}; choose from {', '.join(DEFAULT_TREMORS)}")
        if not self.tremors and not self.records:
            found.append("nothing to run: give at least one tremor or record")
        if len(set(self.tremors)) != len(self.tremors):
            found.append("tremors: each at most once")
        for record in self.records:
            if not Path(record).is_file():
                found.append(f"record {record}: no such file (a CSV with its JSON sidecar, see tremorsim data --help)")
        names = list(self.tremors) + [Path(r).stem for r in self.records]
        if len(set(names)) != len(names):
            found.append("records: each needs a file name of its own, apart from the tremors' names")
        shortest = SETTLE + MIN_METRICS_TIME
        if not (isinstance(self.stop_time, (int, float)) and math.isfinite(self.stop_time)
                and self.stop_time >= shortest):
            found.append(f"stop time must be at least {shortest:g} s ({SETTLE:g} s settling + {MIN_METRICS_TIME:g} s "
                         f"of metrics), got {self.stop_time!r}")
        elif abs(self.stop_time / STEP - round(self.stop_time / STEP)) > 1e-6:
            found.append(f"stop time must be a whole number of {STEP * 1e3:g} ms steps, got {self.stop_time!r}")
        if self.loop not in LOOPS:
            found.append(f"loop must be one of {', '.join(LOOPS)}, got {self.loop!r}")
        if not isinstance(self.jobs, int) or self.jobs < 1:
            found.append(f"jobs must be an integer >= 1, got {self.jobs!r}")
        out = Path(self.out_dir)
        if out.exists() and not out.is_dir():
            found.append(f"--out {out}: is a file, not a folder")
        elif out.is_dir() and any(out.iterdir()) and not (out / MARKER).exists():
            found.append(f"--out {out}: holds files the demo did not write; choose an empty or new folder "
                         "(a folder an earlier demo wrote is emptied and reused)")
        return found

    def rows(self) -> tuple[tuple[str, str], ...]:
        measured = self.loop in ("measured", "both")
        ideal = DEMO_RUNS if self.loop in ("ideal", "both") else DEMO_RUNS[:2]  # the baselines stay ideal
        return ideal + (MEASURED_RUNS if measured else ())


@dataclass(frozen=True)
class Spread:
    """One statistic of a run over the tremors where it applies."""

    values: dict[str, float]   # tremor -> value

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def mean(self) -> float:
        return float(np.mean(list(self.values.values()))) if self.values else math.nan

    @property
    def sd(self) -> float:
        return float(np.std(list(self.values.values()), ddof=1)) if self.n > 1 else math.nan

    def text(self, fmt: str = "{:.3f}") -> str:
        if not self.values:
            return "-"
        if self.n == 1:
            return fmt.format(self.mean) + f" ({next(iter(self.values))} only)"
        low, high = min(self.values.values()), max(self.values.values())
        return (f"{fmt.format(self.mean)} ± {fmt.format(self.sd)} "
                f"[{fmt.format(low)}-{fmt.format(high)}], n = {self.n}")


@dataclass(frozen=True)
class DemoResult:
    report: Path                           # report.md
    html: Path                             # report.html
    table: str                             # the mean-and-spread table as text
    run_dirs: dict[str, dict[str, Path]]   # tremor -> run label -> run folder
    metrics: dict[str, dict[str, object]] = field(default_factory=dict)   # tremor -> label -> RunMetrics
    spread: dict[str, dict[str, Spread]] = field(default_factory=dict)    # label -> "RUD"/"FE" -> ratio spread
    predictors: str = ""   # predictors.md: band RMS per tremor of MPC alone and with each predictor (Markdown)


def check_record(record: Path | None) -> None:
    """Refuse a tremor record file that is not there, before any work starts."""
    if record is not None and not Path(record).is_file():
        raise FileNotFoundError(f"tremor record {record} does not exist (a CSV with its JSON sidecar, "
                                "see tremorsim data --help)")


def tremor_record(out_dir: Path, subject: str, record: Path | None, log=print,
                  duration: float | None = None) -> tuple[Path, str]:
    """The record to replay and its title: ``record`` itself, else synthetic subject
    ``subject`` (``duration`` s long, default the generator's), written into
    ``out_dir/data`` unless it is there."""
    from dataclasses import replace

    from tremor_data.synthetic import default_subject, write_subject

    check_record(record)
    if record is not None:
        return Path(record), f"tremor record {Path(record).name}"
    settings = default_subject(subject)  # an unknown name fails here, before anything is written
    if duration is not None:
        settings = replace(settings, duration_s=float(duration))
    path = Path(out_dir) / "data" / f"{subject}.csv"
    if not path.exists():
        log(f"writing synthetic subject {subject} to {path.parent}")
        write_subject(settings, path.parent)
    return path, f"synthetic Parkinsonian subject {subject}"


def replay_overrides(record: Path) -> dict:
    """Scenario overrides that make the ``tremor`` instance replay ``record``."""
    return {"tremor.mode": "replay", "tremor.record_file": str(Path(record).resolve())}


def prepare_folder(out_dir: Path) -> None:
    """Empty ``out_dir`` (a folder an earlier demo wrote, or a new one) and mark it as the demo's."""
    out_dir = Path(out_dir)
    if out_dir.is_dir() and (out_dir / MARKER).exists():
        for child in out_dir.iterdir():
            shutil.rmtree(child) if child.is_dir() and not child.is_symlink() else child.unlink()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / MARKER).write_text("written by tremorsim demo: the next demo into this folder empties it first\n")


def run_comparison(out_dir: Path, overrides: dict, rows, progress: bool = True, log=print, jobs: int = 1):
    """Run each (label, shipped scenario) of ``rows`` into ``out_dir/label`` with
    ``overrides``; {label: (RunMetrics, RunData)}."""
    from tremorsim.run import run_many

    runs = {label: (scenario, Path(out_dir) / label, overrides) for label, scenario in rows}
    return run_many(runs, jobs, progress, log)


def run_demo(settings: DemoSettings = DemoSettings(), progress: bool = True, log=print) -> DemoResult:
    """The headline comparison over ``settings.tremors`` and ``settings.records``; writes
    ``report.md`` and ``report.html`` into ``settings.out_dir``."""
    from tremorsim.metrics import add_suppression
    from tremorsim.run import run_many

    problems = settings.problems()
    if problems:
        raise ValueError(f"{len(problems)} problem(s):\n" + "\n".join(f"  - {p}" for p in problems))
    out_dir = Path(settings.out_dir)
    prepare_folder(out_dir)
    sources: dict[str, dict] = {}
    for tremor in settings.tremors:
        if tremor == HARMONIC:
            sources[tremor] = {}
        else:
            record, _ = tremor_record(out_dir, tremor, None, log, settings.stop_time + RECORD_MARGIN)
            sources[tremor] = replay_overrides(record)
    for record in settings.records:
        sources[Path(record).stem] = replay_overrides(Path(record))
    rows = settings.rows()
    runs = {(tremor, label): (scenario, out_dir / tremor / label, {**overrides, "stop_time": settings.stop_time})
            for tremor, overrides in sources.items() for label, scenario in rows}
    log(f"{len(runs)} runs of {settings.stop_time:g} s: {len(sources)} tremor(s) x {len(rows)} rows"
        + (f", {settings.jobs} at a time" if settings.jobs > 1 else ""))
    results = run_many(runs, settings.jobs, progress and settings.jobs == 1, log)
    metrics = {tremor: {label: results[(tremor, label)][0] for label, _ in rows} for tremor in sources}
    data = {tremor: {label: results[(tremor, label)][1] for label, _ in rows} for tremor in sources}
    for per in metrics.values():
        for label, baseline in (("gravity FF", "gravity_ff"), ("PD", "pd")):
            for row in per.values():
                add_suppression(row, per[baseline], label)
    spread = ratio_spread(metrics)
    from tremorsim.demo_report import (PREDICTOR_HEADER, predictor_markdown, predictor_rows, spread_table,
                                       write_demo_report)

    report, page = write_demo_report(settings, sources, metrics, data, spread)
    predictors = predictor_rows(metrics)
    predictor_table = predictor_markdown(predictors) if predictors else ""
    if predictors:
        (out_dir / "predictors.md").write_text(predictor_table + "\n")
        with open(out_dir / "predictors.csv", "w", newline="") as f:
            csv.writer(f).writerows((PREDICTOR_HEADER, *predictors))
    run_dirs = {t: {label: out_dir / t / label for label, _ in rows} for t in sources}
    return DemoResult(report, page, spread_table(spread), run_dirs, metrics, spread, predictor_table)


def ratio_spread(metrics: dict[str, dict[str, object]], baseline: str = "gravity FF") -> dict[str, dict[str, Spread]]:
    """label -> axis ("RUD", "FE") -> the ratio to ``baseline`` over the tremors that drive that
    axis (an axis without tremor in a tremor is left out, never counted as a ratio)."""
    labels = list(next(iter(metrics.values())))
    found = {}
    for label in labels:
        found[label] = {}
        for i, axis in enumerate(("RUD", "FE")):
            values = {tremor: per[label].suppression_vs[baseline][i] for tremor, per in metrics.items()
                      if not math.isnan(per[label].suppression_vs[baseline][i])}
            found[label][axis] = Spread(values)
    return found


__all__ = ["DEFAULT_TREMORS", "DEMO_RUNS", "DemoResult", "DemoSettings", "MEASURED_RUNS", "Spread", "check_record",
           "prepare_folder", "ratio_spread", "replay_overrides", "run_comparison", "run_demo", "tremor_record"]
