"""Studies over shipped scenarios: the suppression ratio against the sensor delay
(``tremorsim delay-sweep``) and the real-tremor comparison of BMFLC against
the network over subjects (``tremorsim real-tremor``, thesis Fig. 3.17), and the light and
heavy hands under a controller that keeps the mannequin model (``tremorsim robustness``,
thesis Fig. 3.14), and the thesis's headline scenarios on the authors' split wrist against
the serial wrist (``tremorsim wrist-comparison``)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from tremorsim.metrics import format_pair, suppression_ratio

SWEEP_BACKENDS = {"hold": "posture_tremor_mpc_hold", "bmflc": "posture_tremor_mpc_bmflc",
                  "network": "posture_tremor_mpc_network"}
REFERENCE_RUNS = {"gravity FF": "posture_tremor_gravity_ff", "MPC alone": "posture_tremor_mpc",
                  "oracle (upper bound)": "posture_tremor_mpc_oracle"}


@dataclass(frozen=True)
class DelaySweep:
    delays: tuple[float, ...]                        # s
    ratios: dict[str, list[tuple[float, float]]]     # backend -> per delay, [RUD, FE] band RMS / gravity FF
    references: dict[str, tuple[float, float]]       # MPC alone, oracle: the same ratio
    figure: Path
    table: str


def _run_for_metrics(scenario: str, run_dir: Path, overrides: dict, progress: bool, log):
    """Run shipped ``scenario`` into ``run_dir`` with ``overrides``; the run's metrics."""
    from tremorsim.metrics import compute_metrics
    from orchestrator.recorder import load_run
    from tremorsim.run import run_scenario

    log(f"running {scenario} -> {run_dir.name}")
    result = run_scenario(scenario, run_dir, progress=progress, overrides=overrides)
    return compute_metrics(load_run(result.out_dir))


def delay_sweep(out_dir: Path, delays=(0.005, 0.01, 0.02, 0.04), overrides: dict | None = None,
                progress: bool = True, log=print) -> DelaySweep:
    """Run MPC + hold / BMFLC / network at each sensor delay (s) on the shipped posture
    scenarios (``overrides`` e.g. replay a subject), and the delay-free references."""
    out_dir = Path(out_dir)
    overrides = dict(overrides or {})

    def run(scenario: str, folder: str, extra: dict):
        return _run_for_metrics(scenario, out_dir / folder, {**overrides, **extra}, progress, log)

    base = run(REFERENCE_RUNS["gravity FF"], "gravity_ff", {})

    def ratio(metrics) -> tuple[float, float]:
        return suppression_ratio(metrics, base)

    references = {label: ratio(run(scenario, label.split()[0].lower(), {}))
                  for label, scenario in REFERENCE_RUNS.items() if label != "gravity FF"}
    ratios = {backend: [ratio(run(scenario, f"{backend}_{round(d * 1e3)}ms",
                                  {"tremor.tremor_delay": d, "predictor.tremor_delay": d}))
                        for d in delays]
              for backend, scenario in SWEEP_BACKENDS.items()}
    figure = _plot(delays, ratios, references, out_dir / "delay_sweep.png")
    lines = ["tremor-band RMS over gravity feed-forward only, RUD / FE (below 1: suppressed)",
             f"{'delay (ms)':<22}" + "".join(f"{d * 1e3:>14g}" for d in delays)]
    lines += [f"{'MPC + ' + b:<22}" + "".join(f"{r[0]:>7.3f}/{r[1]:<6.3f}" for r in rows) for b, rows in ratios.items()]
    lines += [f"{label:<22}{r[0]:>7.3f}/{r[1]:<6.3f} (any delay)" for label, r in references.items()]
    return DelaySweep(tuple(delays), ratios, references, figure, "\n".join(lines))


def _plot(delays, ratios, references, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    ms = [d * 1e3 for d in delays]
    for col, (ax, axis) in enumerate(zip(axes, ("RUD", "FE"))):
        for backend, rows in ratios.items():
            ax.plot(ms, [r[col] for r in rows], "o-", label=f"MPC + {backend}")
        for (label, r), style in zip(references.items(), ("k--", "k:")):
            ax.axhline(r[col], color="k", ls=style[1:], lw=1, label=label)
        ax.set_xscale("log")
        ax.set_xticks(ms)
        ax.set_xticklabels([f"{m:g}" for m in ms])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("sensor delay of the observed tremor (ms)")
        ax.set_ylabel(f"{axis} tremor-band RMS / gravity FF only")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    return _save_figure(fig, axes, "Suppression against the sensor delay (lower is better)", path)


def _save_figure(fig, axes, title: str, path: Path) -> Path:
    """A legend on the first panel, the title, then ``path`` written and the figure closed."""
    import matplotlib.pyplot as plt

    axes[0].legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


REAL_TREMOR_RUNS = ("mpc", "mpc_hold", "mpc_bmflc", "mpc_network", "mpc_oracle")  # labels of demo.DEMO_RUNS
# rad: an axis whose tremor-band RMS under gravity feed-forward only stays below this in some
# subject carries no tremor to suppress there (the records' RUD is nearly still), so its
# ratios measure the controller's own motion and are left out of the figure
MIN_BASELINE_TREMOR = math.radians(0.05)


@dataclass(frozen=True)
class RealTremorStudy:
    ratios: dict[str, dict[str, tuple[float, float]]]   # subject -> run -> [RUD, FE] band RMS / gravity FF
    band_rms: dict[str, dict[str, tuple[float, float]]]  # subject -> run -> [RUD, FE] band RMS (rad)
    baseline_rms: dict[str, tuple[float, float]]         # subject -> [RUD, FE] band RMS, gravity FF only (rad)
    figure: Path
    table: str


def real_tremor_study(out_dir: Path, subjects=("S1", "S4", "S5"), records=(), stop_time: float | None = None,
                      progress: bool = True, log=print) -> RealTremorStudy:
    """Thesis Fig. 3.17: the demo's headline comparison (``tremorsim.demo``) replayed for
    each synthetic subject in ``subjects`` and each tremor record file in ``records`` (a
    patient's), each with its own report in ``out_dir/<subject>``; then the tremor-band RMS
    of MPC alone and with hold, BMFLC, the network and the oracle, over gravity feed-forward
    only, side by side (table ``real_tremor.md`` and figure ``real_tremor.png``)."""
    from tremorsim.demo import DEMO_RUNS, check_record, replay_overrides, run_comparison, tremor_record
    from tremorsim.report import write_report

    for record in records:
        check_record(record)
    out_dir = Path(out_dir)
    cases = [(name, {"subject": name}) for name in subjects]
    cases += [(Path(r).stem, {"record": Path(r)}) for r in records]
    if not cases:
        raise ValueError("real_tremor_study needs at least one subject or record")
    common = {} if stop_time is None else {"stop_time": stop_time}
    ratios, band, baseline = {}, {}, {}
    for name, source in cases:
        log(f"subject {name}")
        record, title = tremor_record(out_dir / name, source.get("subject", name), source.get("record"), log)
        results = run_comparison(out_dir / name, {**replay_overrides(record), **common}, DEMO_RUNS, progress, log)
        metrics = {label: m for label, (m, _) in results.items()}
        write_report([run.path for _, run in results.values()], out_dir / name,
                     {"gravity FF": results["gravity_ff"][1].path, "PD": results["pd"][1].path},
                     title=f"tremor-cosim real-tremor study: {title}")
        baseline[name] = metrics["gravity_ff"].tremor_band_rms
        band[name] = {label: metrics[label].tremor_band_rms for label in REAL_TREMOR_RUNS}
        ratios[name] = {label: suppression_ratio(metrics[label], metrics["gravity_ff"]) for label in REAL_TREMOR_RUNS}
    figure = _plot_real_tremor(ratios, baseline, out_dir / "real_tremor.png")
    header = "| subject | " + " | ".join(f"MPC + {label[4:]}" if label != "mpc" else "MPC alone"
                                         for label in REAL_TREMOR_RUNS) + " |"
    lines = ["tremor-band RMS in degrees, RUD / FE, with the ratio to gravity feed-forward only (FE)", "",
             header, "|" + "---|" * (len(REAL_TREMOR_RUNS) + 1)]
    for name in ratios:
        cells = [f"{math.degrees(band[name][l][0]):.3f} / {math.degrees(band[name][l][1]):.3f} "
                 f"({ratios[name][l][1]:.3f})" for l in REAL_TREMOR_RUNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    table = "\n".join(lines)
    (out_dir / "real_tremor.md").write_text(table + "\n")
    return RealTremorStudy(ratios, band, baseline, figure, table)


def _plot_real_tremor(ratios: dict, baseline: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    subjects = list(ratios)
    width = 0.8 / len(REAL_TREMOR_RUNS)
    shown = [(col, axis) for col, axis in enumerate(("RUD", "FE"))
             if all(baseline[s][col] >= MIN_BASELINE_TREMOR for s in subjects)] or [(1, "FE")]
    fig, axes = plt.subplots(1, len(shown), figsize=(5.5 * len(shown) + 0.5, 4.2), squeeze=False)
    axes = axes[0]
    for ax, (col, axis) in zip(axes, shown):
        for i, label in enumerate(REAL_TREMOR_RUNS):
            ax.bar(np.arange(len(subjects)) + (i - (len(REAL_TREMOR_RUNS) - 1) / 2) * width,
                   [ratios[s][label][col] for s in subjects], width,
                   label="MPC alone" if label == "mpc" else f"MPC + {label[4:]}")
        ax.set_xticks(range(len(subjects)), subjects)
        ax.set_yscale("log")
        ax.set_ylabel(f"{axis} tremor-band RMS / gravity FF only")
        ax.grid(alpha=0.3, axis="y", which="both")
    return _save_figure(fig, axes, "Real-tremor suppression per subject (lower is better)", path)


ROBUSTNESS_HANDS = ("mannequin", "p5_female", "p95_male")  # the nominal model's hand first


@dataclass(frozen=True)
class RobustnessStudy:
    tracking: dict[str, object]          # hand -> RunMetrics, tracking without tremor
    with_tremor: dict[str, object]       # hand -> RunMetrics, tracking with tremor and its predictor
    predictor: str
    figure: Path
    table: str


def robustness_study(out_dir: Path, hands=ROBUSTNESS_HANDS, predictor: str = "network", subject: str = "S5",
                     record: Path | None = None, stop_time: float | None = None, progress: bool = True,
                     log=print, loop: str = "ideal", actuator: str = "direct_drive",
                     mpc_models_actuator: bool = True) -> RobustnessStudy:
    """Thesis Fig. 3.14: the plant's hand swapped (``hands``, presets of ``wrist_model.hand``)
    while the MPC keeps the mannequin model; (a) tracking the quasi-periodic reference
    without tremor (the shipped ``robustness_*`` scenarios' setup), (b) the same with the
    tremor of synthetic subject ``subject`` (the thesis: subject 5), or of ``record``,
    replayed, and the MPC fed by ``predictor`` (``network``: the shipped in-loop model, or
    ``bmflc``). ``loop = "measured"``: the same in the measured loop (``measured_*``
    scenarios: sensors, an estimator that also keeps the mannequin model, offset-free MPC)
    with the Actuator preset ``actuator`` (``ideal``: the command applied as it is), whose
    dead time and lag the MPC predicts with unless ``mpc_models_actuator`` is False
    (``measured_loop.actuator_overrides``)."""
    from tremorsim.demo import replay_overrides, tremor_record

    if predictor not in ("network", "bmflc"):
        raise ValueError(f"predictor must be 'network' or 'bmflc', got {predictor!r}")
    if loop not in ("ideal", "measured"):
        raise ValueError(f"loop must be 'ideal' or 'measured', got {loop!r}")
    if loop == "ideal" and actuator != "direct_drive":
        raise ValueError(f"actuator applies to loop 'measured' only (the ideal loop has none), got {actuator!r}")
    if loop == "measured":
        from tremorsim.measured_loop import actuator_overrides

        # an unknown preset is refused before anything runs
        drive = actuator_overrides(actuator, mpc_models_actuator=mpc_models_actuator)
    out_dir = Path(out_dir)
    common = {} if stop_time is None else {"stop_time": stop_time}
    tremor = {"predictor.backend": "nn", "predictor.model_file": "inloop_corpus_mlp"} if predictor == "network" else {}
    tremor |= replay_overrides(tremor_record(out_dir, subject, record, log)[0])

    def run(scenario: str, folder: str, overrides: dict):
        return _run_for_metrics(scenario, out_dir / folder, {**common, **overrides}, progress, log)

    nominal = {"controller.nominal_preset": "mannequin"}
    prefix = "measured_" if loop == "measured" else ""
    if loop == "measured":
        nominal |= drive   # the estimator follows the controller's nominal model (linked_overrides)
    tracking, with_tremor = {}, {}
    for hand in hands:
        plant = {"plant.hand_preset": hand}
        tracking[hand] = run(f"{prefix}mpc_tracking", f"tracking_{hand}", {**plant, **nominal})
        with_tremor[hand] = run(f"{prefix}tracking_tremor_mpc_bmflc", f"tremor_{hand}", {**plant, **nominal, **tremor})
    figure = _plot_robustness(tracking, with_tremor, predictor, out_dir / "robustness.png")
    deg = math.degrees
    model_words = "" if mpc_models_actuator or actuator == "ideal" else ", the MPC ignoring it"
    loop_words = f"measured loop ({actuator} actuator{model_words})" if loop == "measured" else f"{loop} loop"
    lines = [f"{loop_words}: MPC with the mannequin model; tremor runs: {tremor['tremor.record_file']} replayed, MPC + {predictor}. "
             "Degrees, RUD / FE, after the first second", "",
             "| plant hand | tracking RMS | tracking max | with tremor: tracking RMS | with tremor: tremor-band RMS "
             "| torque RMS (N*m), no tremor |", "|---|---|---|---|---|---|"]
    for hand in hands:
        a, b = tracking[hand], with_tremor[hand]
        lines.append(f"| {hand} | {deg(a.tracking_rms[0]):.3f} / {deg(a.tracking_rms[1]):.3f} "
                     f"| {deg(a.tracking_max[0]):.3f} / {deg(a.tracking_max[1]):.3f} "
                     f"| {deg(b.tracking_rms[0]):.3f} / {deg(b.tracking_rms[1]):.3f} "
                     f"| {deg(b.tremor_band_rms[0]):.3f} / {deg(b.tremor_band_rms[1]):.3f} "
                     f"| {a.torque_rms[0]:.3f} / {a.torque_rms[1]:.3f} |")
    table = "\n".join(lines)
    (out_dir / "robustness.md").write_text(table + "\n")
    return RobustnessStudy(tracking, with_tremor, predictor, figure, table)


def _plot_robustness(tracking: dict, with_tremor: dict, predictor: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    hands = list(tracking)
    panels = (("tracking RMS, no tremor", tracking, "tracking_rms"),
              (f"tracking RMS, tremor + {predictor}", with_tremor, "tracking_rms"),
              (f"tremor-band RMS, tremor + {predictor}", with_tremor, "tremor_band_rms"))
    fig, axes = plt.subplots(1, len(panels), figsize=(13, 4.0))
    x = np.arange(len(hands))
    for ax, (title, runs, key) in zip(axes, panels):
        for i, axis in enumerate(("RUD", "FE")):
            ax.bar(x + (i - 0.5) * 0.38, [math.degrees(getattr(runs[h], key)[i]) for h in hands], 0.38, label=axis)
        ax.set_xticks(x, hands)
        ax.set_title(title, fontsize=10)
        ax.set_ylabel("deg")
        ax.grid(alpha=0.3, axis="y")
    return _save_figure(fig, axes, "Robustness: the plant's hand changed, the MPC keeps the mannequin model", path)


# the thesis's headline scenarios (Figs. 3.4-3.15), ideal information
WRIST_COMPARISON_SCENARIOS = (
    "mpc_tracking", "tawe_tracking", "tracking_tremor_mpc", "tracking_tremor_mpc_bmflc", "tracking_user_intent",
    "tracking_tremor_user_intent_bmflc", "robustness_mannequin", "robustness_p5_female", "robustness_p95_male",
    "posture_tremor_gravity_ff", "posture_tremor_pd", "posture_tremor_mpc", "posture_tremor_mpc_hold",
    "posture_tremor_mpc_naive_bmflc", "posture_tremor_mpc_bmflc", "posture_tremor_mpc_network",
    "posture_tremor_mpc_oracle", "tawe_posture_tremor_gravity_ff", "tawe_posture_tremor_mpc",
    "tawe_posture_tremor_mpc_bmflc")
WRISTS = ("serial", "split")


@dataclass(frozen=True)
class WristComparison:
    metrics: dict                 # (scenario, wrist) -> RunMetrics
    figure: Path
    table: str


def wrist_comparison(out_dir: Path, scenarios=WRIST_COMPARISON_SCENARIOS, stop_time: float | None = None,
                     jobs: int = 1, log=print) -> WristComparison:
    """Each of ``scenarios`` twice: plant and controller model on the serial wrist (the
    model before the authors' split wrist), then on the split wrist (the default). Writes
    ``wrist_comparison.md`` and ``wrist_comparison.png`` into ``out_dir``."""
    from tremorsim.run import run_many

    out_dir = Path(out_dir)
    common = {} if stop_time is None else {"stop_time": stop_time}
    runs = {(scenario, wrist): (scenario, out_dir / wrist / scenario,
                                {**common, "plant.wrist_kinematics": wrist,
                                 "controller.nominal_wrist_kinematics": wrist})
            for scenario in scenarios for wrist in WRISTS}
    log(f"{len(runs)} runs: {len(scenarios)} scenarios x {len(WRISTS)} wrists"
        + (f", {jobs} at a time" if jobs > 1 else ""))
    metrics = {key: result[0] for key, result in run_many(runs, jobs, False, log).items()}
    deg = 180 / math.pi

    def change(before, after):
        if before is None or after is None:
            return "-"
        return " / ".join(f"{(a / b - 1) * 100:+.0f} %" if b > 0 else "-" for a, b in zip(after, before))

    lines = [f"Serial wrist (before) against the authors' split wrist (after), plant and MPC model alike; "
             f"ideal information. Degrees and N*m, RUD / FE, after the first second"
             f"{'' if stop_time is None else f', {stop_time:g} s runs'}.", "",
             "| scenario | tracking RMS serial | split | change | tremor-band RMS serial | split | change "
             "| torque RMS serial | split |", "|---|---|---|---|---|---|---|---|---|"]
    for scenario in scenarios:
        a, b = metrics[(scenario, "serial")], metrics[(scenario, "split")]
        lines.append(f"| {scenario} | {format_pair(a.tracking_rms, deg)} | {format_pair(b.tracking_rms, deg)} "
                     f"| {change(a.tracking_rms, b.tracking_rms)} "
                     f"| {format_pair(a.tremor_band_rms, deg)} | {format_pair(b.tremor_band_rms, deg)} "
                     f"| {change(a.tremor_band_rms, b.tremor_band_rms)} "
                     f"| {format_pair(a.torque_rms)} | {format_pair(b.torque_rms)} |")
    table = "\n".join(lines)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "wrist_comparison.md").write_text(table + "\n")
    figure = _plot_wrist_comparison(scenarios, metrics, out_dir / "wrist_comparison.png")
    return WristComparison(metrics, figure, table)


def _plot_wrist_comparison(scenarios, metrics: dict, path: Path) -> Path:
    """Per scenario: its headline angle metric (tremor-band RMS where it has a tremor,
    else tracking RMS), FE and RUD, serial against split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    def headline(m):
        return m.tremor_band_rms if m.tremor_band_rms is not None else m.tracking_rms

    fig, axes = plt.subplots(1, 2, figsize=(12, 0.32 * len(scenarios) + 1.5), sharey=True)
    y = np.arange(len(scenarios))
    for axis, (ax, name) in enumerate(zip(axes, ("RUD", "FE"))):
        for offset, wrist, color in ((-0.2, "serial", "tab:gray"), (0.2, "split", "tab:blue")):
            ax.barh(y + offset, [math.degrees(headline(metrics[(s, wrist)])[axis]) for s in scenarios], 0.4,
                    color=color, label=wrist)
        ax.set_xscale("log")
        ax.set_xlabel(f"{name}: tremor-band RMS, or tracking RMS without tremor (deg)")
    axes[0].set_yticks(y, scenarios, fontsize=8)
    axes[0].invert_yaxis()
    return _save_figure(fig, axes, "The thesis's scenarios on the serial and on the authors' split wrist", path)
