"""``tremorsim``: the command line, one function per command over the Python API."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cosim_common.cli_types import positive

EPILOG = """examples:
  tremorsim demo                       the main job: runs/demo/report.md and report.html
  tremorsim scenarios                  list the shipped scenarios
  tremorsim run pd_posture             run one; results in runs/pd_posture/
  tremorsim plot runs/pd_posture 'plant.q_*'
  tremorsim build                      build every stale FMU into fmus/
  tremorsim build --force WristPlant   rebuild one FMU
  tremorsim info WristPlant            list its variables (or give a path to any .fmu)
  tremorsim plant-demo --hand mannequin --out runs/plant-demo
"""


def cmd_build(args) -> int:
    from tremorsim.catalog import default_fmu_dir, fmu_spec, project_fmus
    from cosim_common.fmu_build import build_fmu

    dest = Path(args.dest) if args.dest else default_fmu_dir()
    specs = [fmu_spec(n) for n in args.names if n != "WristPlantC"] if args.names else list(project_fmus())
    for spec in specs:
        result = build_fmu(spec, dest, force=args.force)
        state = "built" if result.rebuilt else "up to date"
        shim = "" if result.status_shim else "  (no status shim: errors reported as PythonFMU does)"
        print(f"{spec.name:<20} {state:<10} {result.path}{shim}")
    if not args.names or "WristPlantC" in args.names:
        from plant_c.build import CPlantBuildError, build_c_plant

        try:
            path, rebuilt = build_c_plant(dest, force=args.force)
            print(f"{'WristPlantC':<20} {'built' if rebuilt else 'up to date':<10} {path}")
        except CPlantBuildError as exc:
            print(f"{'WristPlantC':<20} {'skipped':<10} {exc}")
    return 0


def resolve_fmu(name_or_path: str) -> Path:
    """A path to an .fmu, or the name of one of the project's FMUs (built on demand)."""
    path = Path(name_or_path)
    if path.suffix == ".fmu":
        if not path.exists():
            raise FileNotFoundError(f"no such FMU: {path}")
        return path
    from tremorsim.catalog import default_fmu_dir, fmu_spec
    from cosim_common.fmu_build import build_fmu

    return build_fmu(fmu_spec(name_or_path), default_fmu_dir()).path


def cmd_info(args) -> int:
    from orchestrator.fmu_info import fmu_variables, format_variables

    md, rows = fmu_variables(resolve_fmu(args.fmu))
    print(format_variables(md, rows))
    return 0


def cmd_plant_demo(args) -> int:
    from tremorsim.plant_demo import run_plant_demo

    fmu = resolve_fmu("WristPlant")
    result = run_plant_demo(fmu, Path(args.out), hand_preset=args.hand)
    q = result.final_state
    print(f"hand '{args.hand}': released at 0 rad, held from 0.3 s by tau_exo = "
          f"[{result.holding_torque[0]:+.4f}, {result.holding_torque[1]:+.4f}] N*m "
          f"(balances gravity at q = [{result.hold_pose[0]:+.3f}, {result.hold_pose[1]:+.3f}] rad)")
    print(f"final state: q_rud = {q[0]:+.4f} rad, q_fe = {q[1]:+.4f} rad, "
          f"dq_rud = {q[2]:+.2e} rad/s, dq_fe = {q[3]:+.2e} rad/s")
    print(f"wrote {result.figure} and {result.result_csv}")
    return 0


# Packages that add their own commands: each module has ``register_commands(subparsers)``,
# which adds argparse sub-parsers (light imports only) whose ``func`` takes ``args``.
COMMAND_MODULES: tuple[str, ...] = ("plant_exudyn.commands", "tremor_data.commands", "predictor_fmu.commands")


def cmd_run(args) -> int:
    from cosim_common.cli_types import parse_override
    from orchestrator.master import CosimulationFailed
    from orchestrator.pacing import RealtimeOptions
    from tremorsim.run import load_scenario, run_scenario

    overrides = dict(parse_override(text) for text in args.set)
    swaps = {}
    for text in args.swap:
        instance, sep, fmu = text.partition("=")
        if not sep or not instance or not fmu:
            print(f"tremorsim run: --swap takes INSTANCE=FMU (e.g. plant=WristPlantC.fmu), got {text!r}",
                  file=sys.stderr)
            return 2
        swaps[instance] = fmu
    realtime = None
    if args.realtime is not None:
        realtime = RealtimeOptions(args.realtime, args.catch_up, args.pin_cpu, args.rt_priority,
                                   args.wait or "sleep")
        realtime.validate_or_raise()
    elif args.pin_cpu is not None or args.rt_priority is not None or args.wait is not None:
        raise ValueError("--pin-cpu, --rt-priority and --wait apply to a paced run: add --realtime")
    scenario = load_scenario(args.scenario, overrides, swaps, args.drop_missing)
    for warning in scenario.warnings:
        print(f"tremorsim run: warning: {warning}", file=sys.stderr)
    try:
        result = run_scenario(scenario, Path(args.out) if args.out else None, args.stop_time,
                              realtime, progress=not args.quiet)
    except CosimulationFailed as exc:
        print(f"tremorsim run: the run stopped: {exc}", file=sys.stderr)
        print(f"kept {exc.result.steps_done} recorded step(s) in {exc.result.out_dir}", file=sys.stderr)
        if exc.result.realtime:
            print("\n".join(exc.result.realtime.summary()), file=sys.stderr)
        return 130 if exc.result.status == "interrupted" else 1
    if not args.quiet:
        # the scenario's notes (unconnected inputs, partial pattern matches) are in run.log; its
        # warnings were printed before the run; anything else the run logged matters
        # (a swap's note on what it dropped always matters)
        routine = {n for n in scenario.notes if ": swapped to " not in n} | {f"warning: {w}" for w in scenario.warnings}
        for line in result.log:
            if args.verbose or line not in routine:
                print(f"note: {line}")
        print(f"{result.steps_done} steps in {result.wall_time:.2f} s wall time; results in {result.out_dir}"
              + ("" if args.verbose or not routine - {f"warning: {w}" for w in scenario.warnings} else
                 f" ({len(scenario.notes)} note(s) on the wiring in run.log; --verbose prints them)"))
        print("\n".join(_run_summary(result.out_dir)))
    if result.realtime:  # also with --quiet: the point of a paced run
        print("\n".join(result.realtime.summary()))
    return 0


def _run_summary(out_dir: Path) -> list[str]:
    """The metrics of a finished run (``tremorsim.metrics.summary_lines``); a line saying why
    not for a run too short for them."""
    from orchestrator.recorder import load_run
    from tremorsim.metrics import compute_metrics, summary_lines

    try:
        return summary_lines(compute_metrics(load_run(out_dir)))
    except (KeyError, ValueError) as exc:  # no wrist angles recorded, or under the settling time
        return [f"(no metrics summary: {exc.args[0] if exc.args else exc})"]


def cmd_scenarios(args) -> int:
    from tremorsim.catalog import shipped_scenarios

    for name, description in shipped_scenarios():
        print(f"{name}  {description}".rstrip())
    return 0


def cmd_plot(args) -> int:
    from tremorsim.plotting import plot_signals

    runs = [Path(args.run)] + [Path(r) for r in args.compare]
    out = Path(args.out) if args.out else Path(args.run) / "plot.png"
    print(f"wrote {plot_signals(runs, args.signals, out)}")
    return 0


def cmd_export_ssp(args) -> int:
    from tremorsim.run import load_scenario
    from orchestrator.ssp import export_ssp

    print(f"wrote {export_ssp(load_scenario(args.scenario), Path(args.out))}")
    return 0


def _study_log(args):
    """The progress lines of a multi-run command: printed unless ``--quiet``."""
    return (lambda *_: None) if args.quiet else print


def _print_study(result) -> int:
    print(result.table)
    print(f"wrote {result.figure}")
    return 0


def cmd_demo(args) -> int:
    from tremorsim.demo import DEFAULT_STOP_TIME, DemoSettings, run_demo

    settings = DemoSettings(Path(args.out), tuple(args.tremors), tuple(Path(r) for r in args.record),
                            DEFAULT_STOP_TIME if args.stop_time is None else args.stop_time, args.loop, args.jobs)
    result = run_demo(settings, progress=not args.quiet, log=_study_log(args))
    print(result.table)
    if result.predictors:
        print(f"\n{result.predictors}\n(tremor-band RMS in deg; also {settings.out_dir / 'predictors.md'} and .csv)")
    print(f"\nreport: {result.report} and {result.html} (one page, figures inside)")
    return 0


def _sweep_overrides(args) -> dict:
    """A sweep's scenario overrides: the replayed ``--record`` and ``--stop-time``, where given."""
    from tremorsim.demo import replay_overrides

    overrides = replay_overrides(args.record) if args.record else {}
    if args.stop_time:
        overrides["stop_time"] = args.stop_time
    return overrides


def cmd_delay_sweep(args) -> int:
    from tremorsim.studies import delay_sweep

    return _print_study(delay_sweep(Path(args.out), tuple(d / 1e3 for d in args.delays_ms), _sweep_overrides(args),
                                    progress=not args.quiet, log=_study_log(args)))


def cmd_real_tremor(args) -> int:
    from tremorsim.studies import real_tremor_study

    return _print_study(real_tremor_study(Path(args.out), tuple(args.subjects), tuple(args.record), args.stop_time,
                                          progress=not args.quiet, log=_study_log(args)))


def _add_actuator_model_flag(p) -> None:
    p.add_argument("--mpc-ignores-actuator", dest="mpc_actuator_model", action="store_false",
                   help="the MPC assumes an ideal actuator and the estimator models the drive as a first-order "
                   "lag (default: the MPC predicts with the drive's dead time and lag)")


def cmd_robustness(args) -> int:
    from tremorsim.studies import robustness_study

    return _print_study(robustness_study(Path(args.out), tuple(args.hands), args.predictor, args.subject,
                                         args.record, args.stop_time, progress=not args.quiet,
                                         log=_study_log(args), loop=args.loop, actuator=args.actuator,
                                         mpc_models_actuator=args.mpc_actuator_model))


def cmd_wrist_comparison(args) -> int:
    from tremorsim.studies import wrist_comparison

    return _print_study(wrist_comparison(Path(args.out), tuple(args.scenarios), args.stop_time, args.jobs,
                                         log=_study_log(args)))


def cmd_measured_loop(args) -> int:
    from tremorsim.demo import replay_overrides, tremor_record
    from tremorsim.measured_studies import ROW_GROUPS, ideal_vs_measured

    unknown = [group for group in args.rows if group not in ROW_GROUPS]
    if unknown:
        raise ValueError(f"--rows: unknown group(s) {', '.join(unknown)}; allowed: {', '.join(ROW_GROUPS)}")
    rows = {label: row for group in args.rows for label, row in ROW_GROUPS[group].items()}
    common = {"stop_time": args.stop_time} if args.stop_time else {}
    tremors = {"synthetic": {}} if args.synthetic else {}
    for subject in args.subjects:
        tremors[subject] = replay_overrides(tremor_record(Path(args.out), subject, None, _study_log(args))[0])
    for label, overrides in tremors.items():
        result = ideal_vs_measured(Path(args.out) / label, {**common, **overrides}, rows, progress=False,
                                   log=_study_log(args), jobs=args.jobs)
        print(f"## {label} tremor\n\n{result.table}\n")
    return 0


def cmd_intent_calibration(args) -> int:
    from tremorsim.measured_studies import intent_calibration

    common = {"stop_time": args.stop_time} if args.stop_time else {}
    result = intent_calibration(Path(args.out), tuple(args.hands), args.nominal_preset, common, progress=False,
                                log=_study_log(args), jobs=args.jobs)
    print(result.table)
    return 0


def cmd_bandwidth_sweep(args) -> int:
    from tremorsim.measured_studies import bandwidth_sweep

    _, figure, table = bandwidth_sweep(Path(args.out), tuple(args.bandwidths), _sweep_overrides(args), progress=False,
                                       log=_study_log(args), jobs=args.jobs, mpc_models_actuator=args.mpc_actuator_model)
    print(f"{table}\n\nfigure: {figure}")
    return 0


def cmd_report(args) -> int:
    from tremorsim.report import write_report

    baselines = {"baseline": Path(args.baseline)} if args.baseline else None
    out = Path(args.out) if args.out else Path(args.runs[0])
    report = write_report([Path(r) for r in args.runs], out, baselines)
    print(f"wrote {report} and {report.with_suffix('.html')}")
    return 0


def cmd_compare(args) -> int:
    from tremorsim.report import compare_table

    baselines = {"baseline": Path(args.baseline)} if args.baseline else None
    print(compare_table([Path(r) for r in args.runs], baselines))
    return 0


# ``tremorsim nn study``: the chapter-2 thesis studies (``tremorsim.nn_studies``) on Dask
STUDY_NAMES = ("table2.1", "table2.2", "table2.3", "table2.4", "table2.5", "emg-ablation", "bmflc-baseline")
STUDY_EPILOG = """studies (thesis section 2.4; cells fan out on Dask, finished cells are never recomputed):
  table2.1        the eight architectures x subjects S1..S5 (EMG + FE angle, 1 s in, 100 ms ahead)
  table2.2        Seq CNN-LSTM 1 with the thesis's eight (input, prediction) windows, mean of S1, S4, S5
  table2.3        activations tanh, relu, leaky_relu, sigmoid    table2.4   learning rates 0.01, 0.001, 0.0001
  table2.5        constraint-loss weights (gamma1, gamma2) of eq. 2.11
  emg-ablation    Seq CNN-LSTM 1 and MLP with and without the EMG inputs, per subject
  bmflc-baseline  BMFLC on the networks' FE-angle test windows, 100 ms ahead: the thesis's 3.2.4 settings
                  (ridge S = 50 I), and S chosen on the validation part
examples:
  tremorsim nn study table2.1                                  the thesis's setup: 100 epochs, every window
  nice tremorsim nn study table2.1 --epochs 10 --stride 20      capped: 10 epochs, every 20th window
  tremorsim nn study emg-ablation --subjects S1 S4 --epochs 20
  tremorsim nn study table2.4 --scheduler tcp://10.0.0.5:8786   on an existing Dask cluster
  tremorsim nn study bmflc-baseline --stride 10                 seconds, no training
  tremorsim nn study table2.1 --corpus --epochs 3 --windows-per-epoch 4096 --stride 10
                                                                on the corpus (200 Hz), split by subject
output: OUT/STUDY/table.md, table.csv, study.json (wall times), cells/*.json (one per cell, with its wall time);
  on the corpus also series.md (every series), cells/*.pt (each cell's network) and OUT/corpus/*.npz"""



def cmd_nn_study(args) -> int:
    from tremorsim.nn_studies import CORPUS_RATE_HZ, StudySettings, check_records, run_study, study_cells

    rate = args.rate if args.rate is not None else CORPUS_RATE_HZ if args.corpus else 1000.0
    corpus = None
    if args.corpus:
        from tremor_networks.corpus import CorpusSettings

        corpus = CorpusSettings(rate_hz=rate, seed=args.corpus_seed, train_subjects=args.train_subjects,
                                replay=not args.no_replay)
    settings = StudySettings(data_dir=args.data, subjects=tuple(args.subjects or ()),
                             architectures=tuple(args.architectures or ()), rate_hz=rate, corpus=corpus,
                             residual=args.residual, windows_per_epoch=args.windows_per_epoch,
                             stride=args.stride, max_epochs=args.epochs, patience=args.patience, seed=args.seed,
                             learning_rate=args.lr, rate_fan_in=args.rate_fan_in,
                             output_activation=args.output_activation,
                             batchnorm_momentum=args.bn_momentum)
    check_records(study_cells(args.study, settings))   # every settings problem before a cluster starts
    from dask.distributed import Client, LocalCluster

    if args.scheduler:
        client = Client(args.scheduler)
    else:
        client = Client(LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                                     dashboard_address=":0"))
    try:
        print(f"Dask: {client.scheduler.address}, {len(client.scheduler_info()['workers'])} worker(s)")
        result = run_study(args.study, settings, Path(args.out), client, progress=not args.quiet)
    finally:
        cluster = client.cluster
        client.close()
        if cluster is not None:
            cluster.close()
    print(result.markdown)
    print(f"{result.computed} cell(s) computed, {result.reused} reused, {result.wall_s:.1f} s wall time; "
          f"wrote {result.table_md}, {result.table_csv}")
    return 0


def _add_nn_study_parser(nn_sub) -> None:
    from cosim_common.cli_types import positive
    from tremor_networks.settings import ARCHITECTURES

    raw = argparse.RawDescriptionHelpFormatter
    p = nn_sub.add_parser("study", help="a chapter-2 study (Tables 2.1-2.5, EMG ablation, BMFLC baseline) on Dask",
                       epilog=STUDY_EPILOG, formatter_class=raw)
    p.add_argument("study", choices=STUDY_NAMES, help="which study (see below)")
    p.add_argument("--subjects", nargs="+", metavar="NAME",
                   help="subjects (records DATA/NAME.csv; default: the study's, S1..S5 or S1 S4 S5)")
    p.add_argument("--architectures", nargs="+", choices=ARCHITECTURES, metavar="NAME",
                   help="table2.1, emg-ablation: architectures (default: all eight; seq_cnn_lstm1 mlp)")
    p.add_argument("--data", default="data/synthetic", help="folder of the records (default data/synthetic)")
    p.add_argument("--epochs", type=positive(int), default=100, help="epoch cap per training (default 100)")
    p.add_argument("--stride", type=positive(int), default=1,
                   help="samples between windows (default 1; on the corpus: between validation windows and "
                   "forecast origins)")
    p.add_argument("--rate", type=positive(float), help="processing rate in Hz (default 1000; 200 on the corpus)")
    p.add_argument("--patience", type=positive(int), default=7, help="early-stopping patience (default 7)")
    p.add_argument("--lr", type=positive(float), default=1e-3,
                   help="Adam learning rate of every cell but table2.4's own (default 0.001)")
    p.add_argument("--rate-fan-in", type=int, default=1000,
                   help="Dense layers with more inputs learn at lr x this / inputs (default 1000; 0: one rate, the "
                   "thesis's, under which the convolutional networks collapse)")
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--output-activation", choices=("linear", "same"), default="linear",
                   help="final Dense layer: linear (default) or same (the listings' tanh: the convolutional "
                   "networks collapse under it at --rate-fan-in 0)")
    p.add_argument("--bn-momentum", type=float, default=0.9,
                   help="BatchNorm momentum, Keras's convention (default 0.9; the listings' 0.99 needs long runs)")
    corpus = p.add_argument_group("on the corpus (tremor_networks.corpus: many subjects, split by subject)")
    corpus.add_argument("--corpus", action="store_true",
                        help="train every cell on the generated corpus and score it per held-out subject and "
                        "tremor family beside hold and BMFLC (not emg-ablation, bmflc-baseline)")
    corpus.add_argument("--windows-per-epoch", type=positive(int), default=16384,
                        help="training windows drawn per epoch (default 16384)")
    corpus.add_argument("--residual", choices=("linear", "none"), default="linear",
                        help="linear: the network corrects a least-squares linear predictor (default); none: alone")
    corpus.add_argument("--train-subjects", type=positive(int), default=48,
                        help="drawn training subjects (default 48)")
    corpus.add_argument("--no-replay", action="store_true",
                        help="leave out the replayed family (no hand simulations)")
    corpus.add_argument("--corpus-seed", type=int, default=0, help="seed of the corpus (default 0)")
    p.add_argument("--out", default="runs/nn_studies", help="studies folder (default runs/nn_studies)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=positive(int), default=2,
                   help="local cluster: worker processes, one thread each (default 2)")
    p.add_argument("--quiet", action="store_true", help="no progress bar: one line per finished cell instead")
    p.set_defaults(func=cmd_nn_study)


def _add_run_length_and_quiet(p: argparse.ArgumentParser) -> None:
    """The options every multi-run command (demo, studies) shares."""
    p.add_argument("--stop-time", type=float, help="simulated seconds per run (default 20)")
    p.add_argument("--quiet", action="store_true", help="only the table")


def make_parser() -> argparse.ArgumentParser:
    from tremorsim.demo import DEFAULT_JOBS, DEFAULT_TREMORS
    from tremorsim.studies import WRIST_COMPARISON_SCENARIOS
    from wrist_model.hand import HAND_PRESETS

    parser = argparse.ArgumentParser(
        prog="tremorsim", description="tremor-cosim: co-simulation of tremor-suppressing wrist "
        "exoskeletons (Exudyn plant, MPC, tremor predictor as FMI 2.0 FMUs).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the project's FMUs (only what changed)", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    p.add_argument("--dest", help="output folder (default: fmus/ of the checkout)")
    p.add_argument("--force", action="store_true", help="rebuild even when up to date")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("info", help="list an FMU's variables with causality, unit and start",
                       epilog="example: tremorsim info fmus/WristPlant.fmu")
    p.add_argument("fmu", help="path to an .fmu, or a project FMU name such as WristPlant")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plant-demo", help="the plant FMU alone: falling hand, then held",
                       epilog="example: tremorsim plant-demo --hand p95_male --out runs/p95")
    p.add_argument("--hand", default="cad", choices=HAND_PRESETS, help="hand preset (default cad)")
    p.add_argument("--out", default="runs/plant-demo", help="output folder (default runs/plant-demo)")
    p.set_defaults(func=cmd_plant_demo)

    p = sub.add_parser("run", help="run a scenario (TOML, .ssp or .ssd, or a shipped name)",
                       epilog="examples:\n  tremorsim run pd_posture\n"
                       "  tremorsim run my_scenario.toml --out runs/try1 --stop-time 2\n"
                       "  tremorsim run pd_posture --realtime        # paced to the wall clock\n"
                       "  tremorsim run pd_posture --realtime 4 --quiet\n"
                       "  tremorsim run mpc_tracking --set plant.hand_preset=p95_male --set seed=3",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario file or shipped scenario name (tremorsim scenarios)")
    p.add_argument("--out", help="run folder (default runs/<scenario name>)")
    p.add_argument("--stop-time", type=float, help="stop here instead (s)")
    p.add_argument("--realtime", nargs="?", type=positive(float), const=1.0, metavar="FACTOR",
                   help="pace to the wall clock, FACTOR (> 0) times faster (default 1); prints the "
                   "deadline statistics, also with --quiet")
    p.add_argument("--catch-up", choices=("skip", "run-late"), default="skip",
                   help="after a deadline miss: skip (start the next step at once, move the schedule; "
                   "default) or run-late (keep the schedule, run late steps back to back)")
    p.add_argument("--pin-cpu", type=int, metavar="CPU", help="with --realtime: pin the master's thread to this CPU")
    p.add_argument("--rt-priority", type=int, metavar="P",
                   help="with --realtime: run the master's thread under SCHED_FIFO priority P (1-99) where "
                   "the OS allows (said in the log otherwise)")
    p.add_argument("--wait", choices=("sleep", "spin"),
                   help="with --realtime: between steps sleep (to 1 ms before the next, then spin; default) "
                   "or spin throughout (one CPU busy; the step's caches stay warm)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="override a parameter (plant.hand_preset=p95_male) or a key (seed=3); repeatable")
    p.add_argument("--swap", action="append", default=[], metavar="INSTANCE=FMU",
                   help="run another FMU in an instance (a path, or WristPlantC for the C plant); "
                        "repeatable")
    p.add_argument("--drop-missing", action="store_true",
                   help="with --swap: drop (and list) the parameters and connections the new FMU lacks")
    p.add_argument("--quiet", action="store_true", help="no progress bar, notes or metrics (the real-time summary "
                   "stays)")
    p.add_argument("--verbose", action="store_true", help="also print the scenario's notes on its wiring "
                   "(unconnected inputs, partial pattern matches; always in RUN/run.log)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("scenarios", help="list the shipped scenarios (name first on each line)")
    p.set_defaults(func=cmd_scenarios)

    p = sub.add_parser("demo", help="the main job: gravity FF, PD, MPC, MPC + hold / BMFLC / network / oracle "
                       "over five synthetic subjects and a harmonic tremor, mean and spread, with a report",
                       epilog="examples:\n  tremorsim demo                              S1..S5 and the harmonic "
                       "tremor, 6 s runs\n  tremorsim demo --tremors S1 S4 --stop-time 20 --out runs/demo2\n"
                       "  tremorsim demo --tremors --record patients/P07.csv   a patient's record only\n"
                       "  tremorsim demo --loop both --jobs 1           the measured loop too, one run at a time\n"
                       "output: OUT/report.md and OUT/report.html (the same content, one page), OUT/TREMOR/RUN/ "
                       "(each run's results.csv and run.json); OUT is emptied first",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/demo", help="folder, emptied first: new, empty or an earlier demo's "
                   "(default runs/demo)")
    p.add_argument("--tremors", nargs="*", default=list(DEFAULT_TREMORS), metavar="NAME",
                   help="synthetic subjects S1..S5 and/or harmonic (default: all six)")
    p.add_argument("--record", action="append", default=[], metavar="FILE",
                   help="a tremor record (CSV + JSON sidecar, e.g. a patient's) to replay as well; repeatable")
    p.add_argument("--loop", choices=("ideal", "measured", "both"), default="ideal",
                   help="ideal information (default), the measured loop (sensors, estimator, actuator), or both")
    p.add_argument("--jobs", type=positive(int), default=DEFAULT_JOBS,
                   help=f"runs at a time, each in its own process (default {DEFAULT_JOBS}: one more than the CPUs, "
                   "at most 3)")
    p.add_argument("--stop-time", type=float, help="simulated seconds per run (default 6, at least 3)")
    p.add_argument("--quiet", action="store_true", help="only the table")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("delay-sweep", help="suppression ratio of MPC + hold / BMFLC / network against the "
                       "sensor delay (figure and table)",
                       epilog="examples:\n  tremorsim delay-sweep\n"
                       "  tremorsim delay-sweep --record data/synthetic/S1.csv --delays-ms 5 10 20 40 80",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/delay_sweep", help="folder (default runs/delay_sweep)")
    p.add_argument("--delays-ms", nargs="+", type=float, default=[5.0, 10.0, 20.0, 40.0],
                   help="sensor delays in ms (whole 5 ms steps; default 5 10 20 40)")
    p.add_argument("--record", help="replay this tremor record instead of the synthetic tremor")
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_delay_sweep)

    p = sub.add_parser("real-tremor", help="thesis Fig. 3.17: MPC with hold / BMFLC / network / oracle on "
                       "replayed tremor, per subject (figure, table, a report per subject)",
                       epilog="examples:\n  tremorsim real-tremor                       synthetic subjects S1, S4, S5\n"
                       "  tremorsim real-tremor --subjects S2 --record patients/P07.csv   a synthetic and a real record",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/real_tremor", help="folder (default runs/real_tremor)")
    p.add_argument("--subjects", nargs="*", default=["S1", "S4", "S5"],
                   help="synthetic subjects S1..S5 (default S1 S4 S5, the thesis's; none with --subjects)")
    p.add_argument("--record", action="append", default=[], help="a tremor record (CSV + JSON sidecar) to replay; repeatable")
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_real_tremor)

    p = sub.add_parser("robustness", help="thesis Fig. 3.14: light and heavy hands under an MPC that keeps the "
                       "mannequin model, tracking with and without tremor (figure, table)",
                       epilog="examples:\n  tremorsim robustness\n"
                       "  tremorsim robustness --predictor bmflc --record patients/P07.csv --stop-time 10",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/robustness", help="folder (default runs/robustness)")
    p.add_argument("--hands", nargs="+", default=["mannequin", "p5_female", "p95_male"],
                   help="plant hand presets (default mannequin p5_female p95_male)")
    p.add_argument("--predictor", choices=("network", "bmflc"), default="network",
                   help="the tremor runs' predictor (default network, as the thesis)")
    p.add_argument("--subject", default="S5", help="synthetic subject whose tremor is replayed (default S5, as the thesis)")
    p.add_argument("--record", help="replay this tremor record (a patient's) instead")
    p.add_argument("--loop", choices=("ideal", "measured"), default="ideal",
                   help="ideal information (default) or the measured loop with offset-free MPC")
    p.add_argument("--actuator", choices=("direct_drive", "cable_drive", "ideal"), default="direct_drive",
                   help="--loop measured: the actuator preset (default direct_drive; ideal: the command "
                   "applied as it is)")
    _add_actuator_model_flag(p)
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_robustness)

    p = sub.add_parser("wrist-comparison", help="the thesis's headline scenarios with plant and MPC model on the "
                       "serial wrist and on the authors' split wrist, side by side (table, figure)",
                       epilog="examples:\n  tremorsim wrist-comparison --jobs 2\n"
                       "  tremorsim wrist-comparison --scenarios posture_tremor_mpc mpc_tracking --stop-time 5",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/wrist_comparison", help="folder (default runs/wrist_comparison)")
    p.add_argument("--scenarios", nargs="+", default=list(WRIST_COMPARISON_SCENARIOS),
                   help="shipped scenarios (default: the thesis's headline scenarios, Figs. 3.4-3.15)")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each in its own process (default 1)")
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_wrist_comparison)

    p = sub.add_parser("measured-loop", help="the thesis's comparisons (posture: PD, MPC, MPC + hold / BMFLC / "
                       "network / oracle; tracking; robustness; user intent; TAWE) in the ideal and the measured "
                       "loop (sensors, estimator, actuator), per tremor",
                       epilog="examples:\n  tremorsim measured-loop                      the synthetic tremor, posture rows\n"
                       "  tremorsim measured-loop --subjects S1 S2 S3 S4 S5 --stop-time 10\n"
                       "  tremorsim measured-loop --rows posture tracking robustness intent tawe --subjects S1",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/measured_loop", help="folder (default runs/measured_loop)")
    p.add_argument("--subjects", nargs="*", default=[], help="synthetic subjects S1..S5 to replay as well")
    p.add_argument("--no-synthetic", dest="synthetic", action="store_false",
                   help="skip the scenarios' own synthetic tremor")
    p.add_argument("--rows", nargs="+", default=["posture"], metavar="GROUP",
                   help="the comparisons to run: posture, tracking, robustness (three hands), intent (user), "
                        "tawe (default posture)")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each in its own process (default 1)")
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_measured_loop)

    p = sub.add_parser("intent-calibration", help="measured loop, user intent: the admittance's model-error map "
                       "fitted on a passive calibration run per plant hand, and the user's intent met without "
                       "and with it (table)",
                       epilog="examples:\n  tremorsim intent-calibration --stop-time 10\n"
                       "  tremorsim intent-calibration --hands p95_male --nominal-preset cad",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/intent_calibration", help="folder (default runs/intent_calibration)")
    p.add_argument("--hands", nargs="+", default=["mannequin", "p5_female", "p95_male"],
                   help="plant hand presets (default mannequin p5_female p95_male)")
    p.add_argument("--nominal-preset", default="mannequin",
                   help="the hand of the model of controller and estimator (default mannequin)")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each in its own process (default 1)")
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_intent_calibration)

    p = sub.add_parser("bandwidth-sweep", help="measured loop: suppression ratio of MPC, MPC + hold / BMFLC / "
                       "network / oracle against the actuator bandwidth (figure and table)",
                       epilog="example:\n  tremorsim bandwidth-sweep --bandwidths 5 10 20 50 --stop-time 10",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="runs/bandwidth_sweep", help="folder (default runs/bandwidth_sweep)")
    p.add_argument("--bandwidths", nargs="+", type=float, default=[5.0, 10.0, 20.0, 50.0],
                   help="actuator bandwidths in Hz (default 5 10 20 50; the ideal actuator is always added)")
    p.add_argument("--record", help="replay this tremor record instead of the synthetic tremor")
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each in its own process (default 1)")
    _add_actuator_model_flag(p)
    _add_run_length_and_quiet(p)
    p.set_defaults(func=cmd_bandwidth_sweep)

    for name, func, text in (("report", cmd_report, "write report.md and a self-contained report.html (figures inside) for runs"),
                             ("compare", cmd_compare, "print the metrics of runs side by side")):
        p = sub.add_parser(name, help=text, epilog=f"example: tremorsim {name} runs/demo/pd runs/demo/mpc "
                           "--baseline runs/demo/gravity_ff")
        p.add_argument("runs", nargs="+", help="run folders")
        p.add_argument("--baseline", help="run whose tremor-band RMS the ratios divide by")
        if name == "report":
            p.add_argument("--out", help="report folder (default: the first run's)")
        p.set_defaults(func=func)

    p = sub.add_parser("export-ssp", help="write a scenario as a standard SSP 1.0 archive",
                       epilog="example: tremorsim export-ssp pd_posture --out pd_posture.ssp\n"
                       "         tremorsim run pd_posture.ssp     # runs it back",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("scenario", help="scenario file or shipped scenario name")
    p.add_argument("--out", required=True, help="the .ssp file to write")
    p.set_defaults(func=cmd_export_ssp)

    p = sub.add_parser("plot", help="plot recorded signals of a run to PNG",
                       epilog="examples:\n  tremorsim plot runs/pd_posture 'plant.q_*'\n"
                       "  tremorsim plot runs/a 'plant.q_fe' --compare runs/b --out fe.png",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="run folder")
    p.add_argument("signals", nargs="+", help="signal names or patterns ('*' matches any text)")
    p.add_argument("--compare", nargs="*", default=[], help="more run folders to overlay")
    p.add_argument("--out", help="PNG path (default RUN/plot.png)")
    p.set_defaults(func=cmd_plot)

    import importlib

    for module in COMMAND_MODULES:
        importlib.import_module(module).register_commands(sub)
    from tremor_networks.commands import register_commands as register_nn_commands

    from tremorsim.nn_corpus import add_train_corpus_parser

    nn_sub = register_nn_commands(sub)
    _add_nn_study_parser(nn_sub)
    add_train_corpus_parser(nn_sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from cosim_common.fmu_build import FmuBuildError
    from orchestrator.master import CosimulationError

    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except (KeyError, ValueError, FmuBuildError, CosimulationError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"tremorsim {args.command}: error: {message}", file=sys.stderr)
        return 2
    except OSError as exc:  # a missing file, a read-only folder, a full disk
        where = f": {exc.filename}" if exc.filename else ""
        print(f"tremorsim {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tremorsim {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
