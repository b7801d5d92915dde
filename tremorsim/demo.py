"""``tremorsim demo``, the main job: the headline comparison of controllers and tremor
predictors on a synthetic Parkinsonian subject, with a report: gravity feed-forward only,
PD, MPC, and MPC fed the tremor by the trivial hold, by BMFLC, by the shipped in-loop
network and by the oracle (the true future: the bound that shows how much room a predictor
has). Each comparison runs twice: with ideal information (the rows without a prefix: the
controller reads the plant's state, the predictor the true tremor one step late, the torque
acts at once) and in the measured loop (``measured_`` rows).

Builds the FMUs that are stale, writes synthetic subject S1 (``tremor_data``) into the run
folder, runs the shipped ``posture_tremor_*`` scenarios with the tremor replayed from it, and writes
``report.md`` with figures. The gravity-feed-forward-only run is the baseline of the
suppression ratios (and the PD run a second one).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

DEMO_RUNS = (  # (label, shipped scenario)
    ("gravity_ff", "posture_tremor_gravity_ff"),
    ("pd", "posture_tremor_pd"),
    ("mpc", "posture_tremor_mpc"),
    ("mpc_hold", "posture_tremor_mpc_hold"),
    ("mpc_bmflc", "posture_tremor_mpc_bmflc"),
    ("mpc_network", "posture_tremor_mpc_network"),
    ("mpc_oracle", "posture_tremor_mpc_oracle"),  # the upper bound only simulations have
    # the same comparisons in the measured loop (tremorsim.measured_loop): sensors, a state
    # and tremor estimator, an actuator, offset-free MPC; the rows above have ideal information
    ("measured_pd", "measured_posture_tremor_pd"),
    ("measured_mpc", "measured_posture_tremor_mpc"),
    ("measured_mpc_hold", "measured_posture_tremor_mpc_hold"),
    ("measured_mpc_bmflc", "measured_posture_tremor_mpc_bmflc"),
    ("measured_mpc_network", "measured_posture_tremor_mpc_network"),
    ("measured_mpc_oracle", "measured_posture_tremor_mpc_oracle"),
)


@dataclass(frozen=True)
class DemoResult:
    report: Path
    table: str
    run_dirs: dict[str, Path]


def check_record(record: Path | None) -> None:
    """Refuse a tremor record file that is not there, before any work starts."""
    if record is not None and not Path(record).is_file():
        raise FileNotFoundError(f"tremor record {record} does not exist (a CSV with its JSON sidecar, "
                                "see tremorsim data --help)")


def tremor_record(out_dir: Path, subject: str, record: Path | None, log=print) -> tuple[Path, str]:
    """The record to replay and its title: ``record`` itself, else synthetic subject
    ``subject``, written into ``out_dir/data`` unless it is there."""
    from tremor_data.synthetic import default_subject, write_subject

    check_record(record)
    if record is not None:
        return Path(record), f"tremor record {Path(record).name}"
    path = Path(out_dir) / "data" / f"{subject}.csv"
    if not path.exists():
        log(f"writing synthetic subject {subject} to {path.parent}")
        write_subject(default_subject(subject), path.parent)
    return path, f"synthetic Parkinsonian subject {subject}"


def replay_overrides(record: Path) -> dict:
    """Scenario overrides that make the ``tremor`` instance replay ``record``."""
    return {"tremor.mode": "replay", "tremor.record_file": str(Path(record).resolve())}


def run_demo(out_dir: Path = Path("runs/demo"), subject: str = "S1", stop_time: float | None = None,
             progress: bool = True, log=print, record: Path | None = None) -> DemoResult:
    """The headline comparison on synthetic subject ``subject`` (written into ``out_dir/data``
    unless there), or on the tremor record ``record`` (a CSV + JSON sidecar of
    ``tremor_data``, e.g. a patient's) when given."""
    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import default_fmu_dir, project_fmus
    from tremorsim.report import compare_table, write_report
    from tremorsim.run import run_scenario

    out_dir = Path(out_dir)
    record, title = tremor_record(out_dir, subject, record, log)  # a missing record fails before the builds
    for spec in project_fmus():
        if build_fmu(spec, default_fmu_dir()).rebuilt:
            log(f"built {spec.name}.fmu")
    overrides = replay_overrides(record)
    if stop_time is not None:
        overrides["stop_time"] = stop_time
    run_dirs = {}
    for label, scenario in DEMO_RUNS:
        log(f"running {scenario}")
        result = run_scenario(scenario, out_dir / label, progress=progress, overrides=overrides)
        run_dirs[label] = result.out_dir
    baselines = {"gravity FF": run_dirs["gravity_ff"], "PD": run_dirs["pd"]}
    report = write_report(list(run_dirs.values()), out_dir, baselines,
                          title=f"tremor-cosim demo: {title}")
    return DemoResult(report, compare_table(list(run_dirs.values()), baselines), run_dirs)
