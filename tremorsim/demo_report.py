"""The demo's report (``tremorsim.demo``): what was run, the tremors, the predictors and where
their models come from, the ratios over the tremors with mean and spread, each tremor's
metrics, figures of one tremor, the columns defined, and what the numbers do not say."""
from __future__ import annotations

import datetime
import math
from pathlib import Path

from cosim_common.contract import AXES
from tremorsim import report_figures
from tremorsim.report import (columns_block, figure_blocks, metrics_table, remove_stale, setting_value,
                              settings_blocks, window_sentence)
from tremorsim.report_document import Bullets, Document, Figure, Heading, Paragraph, Table, write_document

PREDICTORS = {  # label -> what its forecast is
    "mpc": "no forecast: the MPC sees no tremor (zero over its horizon)",
    "mpc_hold": "**hold**: the last observed tremor sample held over the horizon (the trivial baseline)",
    "mpc_bmflc": "**BMFLC**: a band-limited multiple Fourier linear combiner adapted online by LMS (no training)",
    "mpc_network": "**network**: a neural forecaster trained offline (below)",
    "mpc_oracle": "**oracle**: the true future tremor from the source (an upper bound only simulations have)",
}


RUN_NAMES = {"gravity_ff": "gravity FF only", "pd": "PD", "mpc": "MPC", "mpc_hold": "MPC + hold",
             "mpc_bmflc": "MPC + BMFLC", "mpc_network": "MPC + network", "mpc_oracle": "MPC + oracle (bound)"}


def _label(label: str) -> str:
    """A run label as a reader says it: ``measured_mpc_bmflc`` -> ``measured MPC + BMFLC``."""
    if label.startswith("measured_"):
        return "measured " + RUN_NAMES.get(label.removeprefix("measured_"), label)
    return RUN_NAMES.get(label, label)


def spread_table(spread: dict) -> str:
    """The ratios over the tremors as text (the console's table)."""
    header = ["run", "FE ratio vs gravity FF: mean ± SD [min-max]", "RUD ratio vs gravity FF"]
    rows = [[_label(label), s["FE"].text(), s["RUD"].text()] for label, s in spread.items() if label != "gravity_ff"]
    widths = [max(len(r[i]) for r in [header] + rows) for i in range(3)]
    lines = [" | ".join(h.ljust(w) for h, w in zip(header, widths)), "-|-".join("-" * w for w in widths)]
    return "\n".join(lines + [" | ".join(c.ljust(w) for c, w in zip(r, widths)) for r in rows])


PREDICTOR_COLUMNS = ("mpc", "mpc_hold", "mpc_bmflc", "mpc_network", "mpc_oracle")
PREDICTOR_HEADER = ("tremor", "loop", "axis", "MPC alone", "+ hold", "+ BMFLC", "+ network", "+ oracle",
                    "gap closed by BMFLC", "gap closed by network")


def gap_closed(hold: float, predictor: float, oracle: float) -> float:
    """The share of the hold-to-oracle gap a predictor closes: 1 at the oracle, 0 at hold,
    below 0 worse than hold; NaN where hold and oracle tie (no gap to close)."""
    gap = hold - oracle
    return (hold - predictor) / gap if abs(gap) > 1e-9 * max(abs(hold), 1e-300) else math.nan


def predictor_rows(metrics: dict) -> tuple:
    """One row per tremor, loop (ideal, measured: whichever ran) and axis the tremor drives:
    the tremor-band RMS of the wrist angle (deg) of MPC alone and with each predictor, and
    the share of the hold-to-oracle gap BMFLC and the network close (``gap_closed``)."""
    rows = []
    for tremor, per in metrics.items():
        for loop, prefix in (("ideal", ""), ("measured", "measured_")):
            labels = [prefix + lab for lab in PREDICTOR_COLUMNS]
            if not all(lab in per for lab in labels):
                continue
            driven = per[labels[0]].tremor_axes or (True, True)
            for i, axis in enumerate(AXES):
                if not driven[i]:
                    continue
                band = [per[lab].tremor_band_rms[i] for lab in labels]
                shares = [gap_closed(band[1], band[k], band[4]) for k in (2, 3)]
                rows.append((tremor, loop, axis.upper(), *(f"{math.degrees(v):.4f}" for v in band),
                             *("-" if math.isnan(v) else f"{100 * v:.0f} %" for v in shares)))
    return tuple(rows)


def predictor_markdown(rows: tuple) -> str:
    """``predictor_rows`` as a Markdown table (the demo's ``predictors.md`` and console)."""
    lines = ["| " + " | ".join(PREDICTOR_HEADER) + " |", "|" + "---|" * len(PREDICTOR_HEADER)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


PREDICTOR_CAPTION = ("Tremor-band RMS of the wrist angle (deg) per tremor and axis, MPC alone and fed each "
                     "predictor's forecast; the gap closed is the share of the distance from MPC + hold to "
                     "MPC + oracle that a predictor covers (100 %: the oracle, 0 %: hold, below 0: worse than "
                     "hold).")


def _tremor_rows(sources: dict, metrics: dict) -> tuple:
    """One row per tremor: what it is, its frequency and amplitude, the axes it drives, the
    tremor-band RMS it causes under gravity feed-forward only, and whether the network saw it."""
    from tremor_data.synthetic import load_truth
    from tremor_networks.corpus import TEST_DEFAULT_SUBJECTS, TRAIN_DEFAULT_SUBJECTS

    rows = []
    for tremor, overrides in sources.items():
        base = metrics[tremor]["gravity_ff"]
        axes = "RUD and FE" if base.tremor_axes in (None, (True, True)) else \
            " and ".join(a.upper() for a, on in zip(AXES, base.tremor_axes) if on) + " only"
        angle = " / ".join(f"{math.degrees(v):.3f}" for v in base.tremor_band_rms)
        record = overrides.get("tremor.record_file")
        if record is None:
            kind, freq, amplitude = ("the scenarios' own synthetic tremor: the authors' generator, Parkinsonian preset "
                                     "(7 sinusoids, torque amplitudes within ±0.1 N.m), seed 0"), "3-6 (band)", "-"
            seen = "no: the loop's harmonic tremor is in its test split"
        else:
            try:
                truth = load_truth(Path(record))
            except (FileNotFoundError, ValueError):
                truth = None
            if truth is not None and tremor in TRAIN_DEFAULT_SUBJECTS + TEST_DEFAULT_SUBJECTS:
                s = truth.settings
                condition = {"parkinson": "Parkinsonian", "essential": "essential"}.get(s.condition, s.condition)
                kind = f"synthetic {condition} subject (muscle model, replayed), {s.duration_s:g} s record"
                freq = f"{s.tremor_frequency_hz:g}"
                amplitude = (f"{math.degrees(truth.fe_amplitude_rad):.2f} FE; recorded RUD "
                             f"{math.degrees(truth.rud_amplitude_rad):.2f}, not replayed")
                seen = ("other recordings of this subject (seed + 1000) are in its training set"
                        if tremor in TRAIN_DEFAULT_SUBJECTS else
                        "no: in its test split" if tremor in TEST_DEFAULT_SUBJECTS else "unknown")
            else:
                kind, freq, amplitude, seen = f"tremor record {Path(record).name}, replayed", "-", "-", "unknown"
        rows.append((tremor, kind, freq, amplitude, axes, angle, seen))
    return tuple(rows)


def _summary(spread: dict) -> str:
    """The headline in one paragraph, computed from the ratios."""
    fe = {label: s["FE"] for label, s in spread.items() if s["FE"].n}
    parts = []
    candidates = [lab for lab in ("mpc_hold", "mpc_bmflc", "mpc_network") if lab in fe]
    if candidates:
        order = sorted(candidates, key=lambda lab: fe[lab].mean)
        parts.append("Among the real predictors, ordered by mean FE ratio (lower is better): "
                     + ", ".join(f"{_label(lab)} {fe[lab].mean:.3f}" for lab in order) + ".")
        tremors = list(fe[order[0]].values)
        for other in order[1:]:
            wins = sum(fe[order[0]].values[t] < fe[other].values[t] for t in tremors if t in fe[other].values)
            parts.append(f"{_label(order[0])} beats {_label(other)} on {wins} of {len(tremors)} tremors.")
    if "mpc_oracle" in fe and "mpc" in fe:
        parts.append(f"MPC without a forecast reaches {fe['mpc'].mean:.3f}, with the oracle (the bound) "
                     f"{fe['mpc_oracle'].mean:.3f}: the room a predictor has.")
    if "pd" in fe:
        parts.append(f"PD: {fe['pd'].mean:.3f}.")
    return " ".join(parts)


def write_demo_report(settings, sources: dict, metrics: dict, data: dict, spread: dict) -> tuple[Path, Path]:
    """``report.md`` and ``report.html`` in ``settings.out_dir``."""
    out = Path(settings.out_dir)
    remove_stale(out)
    tremors = list(sources)
    first = tremors[0]
    labels = list(metrics[first])
    runs = [data[first][lab] for lab in labels]
    rows = list(metrics[first].values())
    run0 = runs[0]
    delay = setting_value(data[first].get("mpc_hold", run0), "tremor", "tremor_delay")
    hand = setting_value(run0, "plant", "hand_preset")
    exo = setting_value(run0, "plant", "with_exoskeleton")
    loop = {"ideal": "ideal information", "measured": "the measured loop (the baselines ideal)",
            "both": "ideal information and in the measured loop"}[settings.loop]
    ideal_text = ("Ideal information: the controller reads the plant's state, the predictor the observed tremor "
                  "torque one sensor delay late, the command acts at once.")
    measured_text = ("The `measured_` rows close the loop through sensors (encoders, a gyroscope), a state and "
                     "tremor estimator, an actuator and offset-free MPC.")
    loop_text = {"ideal": ideal_text, "measured": measured_text + " The gravity FF and PD baselines stay ideal.",
                 "both": ideal_text + " " + measured_text}[settings.loop]

    doc = Document(f"tremor-cosim demo: controllers and tremor predictors over {len(tremors)} tremor(s)")
    doc.add(Paragraph(f"Generated {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC by "
                      "`tremorsim demo`. " + _summary(spread)))
    doc.add(Paragraph(f"{len(labels)} runs for each of {len(tremors)} tremor(s) ({', '.join(tremors)}), "
                      f"{settings.stop_time:g} s each, with {loop} (details under What was run, below)."))
    doc.add(Heading("Suppression over the tremors: mean and spread"),
            Paragraph("Tremor-band RMS of the wrist angle over that of gravity feed-forward only on the same "
                      "tremor (below 1: suppressed). Mean ± sample standard deviation [min-max] over the tremors "
                      "that drive the axis; n says how many. RUD has tremor only in the harmonic tremor."),
            Table(("run", "FE ratio vs gravity FF", "RUD ratio vs gravity FF"),
                  tuple((_label(lab), s["FE"].text(), s["RUD"].text()) for lab, s in spread.items()
                        if lab != "gravity_ff")))
    predictors = predictor_rows(metrics)
    if predictors:
        doc.add(Heading("The predictors in the loop, per tremor"), Paragraph(PREDICTOR_CAPTION),
                Table(PREDICTOR_HEADER, predictors))
    fe_ratios = {_label(lab): s["FE"].values for lab, s in spread.items() if lab != "gravity_ff" and s["FE"].n}
    doc.add(Figure(report_figures.suppression_spread(fe_ratios, out / "suppression.png"), "FE suppression per "
                   "tremor: a dot per tremor, the bar the mean, the line one standard deviation either side.",
                   "suppression"))
    doc.add(Heading("What was run"),
            Paragraph(f"{len(labels)} runs for each of {len(tremors)} tremor(s) ({', '.join(tremors)}), "
                      f"{settings.stop_time:g} s each at 200 Hz (5 ms steps), one seed (0). {loop_text} "
                      f"Hand `{hand}`, "
                      + ("with" if exo else "without") + " the TAWE exoskeleton"
                      + (f"; sensor delay of the observed tremor {delay * 1e3:g} ms" if delay is not None else "")
                      + ". The settings below are the first tremor's; the others differ only in the tremor "
                      "source's record."),
            *settings_blocks(runs, labels))
    doc.add(Heading("The tremors"),
            Table(("tremor", "what it is", "frequency (Hz)", "amplitude (deg)", "axes driven",
                   "tremor-band RMS under gravity FF only (deg, RUD / FE)", "seen by the network in training"),
                  _tremor_rows(sources, metrics)),
            Paragraph("A replayed record drives FE only (`replay_axes = fe`, as the thesis): the RUD of those "
                      "runs carries no tremor and gets no ratio."))
    network = setting_value(data[first].get("mpc_network", run0), "predictor", "model_file")
    predictor_items = [text for lab, text in PREDICTORS.items() if lab in labels]
    if network:
        predictor_items.append(
            f"The network is `{network}` (model card `tremor_networks/models/{network}.md`): an MLP on 1 s of "
            "observed FE tremor torque, scaled by the window's RMS, correcting a linear predictor; trained on a "
            "corpus split by subject (`tremor_networks.corpus`). Other recordings of S1-S3 are in its training "
            "set; S4, S5 and the harmonic tremor are in its test split, never seen.")
    doc.add(Heading("The predictors"), Bullets(tuple(predictor_items)))

    doc.add(Heading("Metrics per tremor"), Paragraph(window_sentence(rows)))
    for tremor in tremors:
        doc.add(metrics_table(list(metrics[tremor].values()), caption=f"Tremor {tremor}"))
    driven = [a for i, a in enumerate(AXES) if any(r.tremor_axes is None or r.tremor_axes[i] for r in rows)]
    band = rows[0].tremor_band
    doc.add(Heading(f"Figures of tremor {first}"), *figure_blocks(runs, labels, out, band, driven or AXES))
    doc.add(Heading("Columns"), columns_block(["gravity FF", "PD"]))
    doc.add(Heading("What these numbers do not say"), Bullets((
        "One seed per tremor: the spread is over tremors, not over repetitions.",
        f"Runs are {settings.stop_time:g} s long (5 s of metrics by default): a predictor that adapts online "
        "(BMFLC) is still converging; `--stop-time 20` gives the thesis's length.",
        "Synthetic subjects stand in for patients; their records come from a muscle model driving the "
        "simulated hand.",
        "Ideal information flatters every controller: compare with the measured loop (`--loop both`).",
        "Step times and real-time factors measure this machine under its load at the time of the run.",
    )))
    return write_document(doc, out)


__all__ = ["gap_closed", "predictor_markdown", "predictor_rows", "spread_table", "write_demo_report"]
