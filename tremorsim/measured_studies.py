"""Studies of the measured loop (``tremorsim.measured_loop``) beside the ideal one:

* ``estimation_quality``: how well the estimator knows the state and the tremor torque in a run;
* ``ideal_vs_measured``: the thesis's comparisons (``ROW_GROUPS``: posture with PD, MPC, MPC +
  hold / BMFLC / network / oracle; tracking; robustness with the three hands; user intent;
  TAWE) in both loops, as tremor-band RMS over an unsuppressed run, the tracking RMS, and how
  much of the ideal loop's suppression survives;
* ``bandwidth_sweep``: the posture suppression ratio against the actuator bandwidth.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from cosim_common.contract import AXES
from tremorsim.metrics import format_pair, suppression_ratio
from tremorsim.run import run_many
from tremorsim.studies import ROBUSTNESS_HANDS

POSTURE_ROWS = {"PD": "posture_tremor_pd", "MPC": "posture_tremor_mpc", "MPC + hold": "posture_tremor_mpc_hold",
                "MPC + BMFLC": "posture_tremor_mpc_bmflc", "MPC + network": "posture_tremor_mpc_network",
                "MPC + oracle": "posture_tremor_mpc_oracle"}
BASELINE = "posture_tremor_gravity_ff"
MAX_LAG = 40  # samples searched for the tremor estimate's lag
# the controller of any scenario as the gravity feed-forward-only baseline: PD with zero gains
GRAVITY_FF = {"controller.mode": "pd", **{f"controller.pd_k{gain}_{axis}": 0.0 for gain in "pd" for axis in AXES}}


def measured_gravity_support(actuator: str = "direct_drive") -> dict:
    """``GRAVITY_FF`` for a measured MPC scenario on Actuator preset ``actuator``: the PD has
    no actuator model, so its estimator models the drive itself (as in a measured PD scenario)."""
    from tremorsim.measured_loop import actuator_time_constant

    return {**GRAVITY_FF, "controller.actuator_model": "ideal",
            "estimator.actuator_time_constant": actuator_time_constant(actuator)}


NETWORK = {"predictor.backend": "nn", "predictor.model_file": "inloop_corpus_mlp"}   # the shipped in-loop network


@dataclass(frozen=True)
class Row:
    """One row of a comparison: the ideal-loop ``scenario`` (its measured counterpart is
    ``measured_<scenario>``) with ``overrides``, and ``baseline`` (scenario, overrides): the
    ideal run whose tremor-band RMS the row's is divided by (the tremor left unsuppressed)."""

    scenario: str
    overrides: dict = field(default_factory=dict)
    baseline: tuple[str, dict] = (BASELINE, {})


def _tracking_rows(scenario: str, label: str, variants: dict) -> dict:
    """``label: variant`` -> Row of ``scenario`` with the variant's overrides, each against
    the same scenario with the gravity-FF controller (and the variant's plant)."""
    rows = {}
    for name, overrides in variants.items():
        plant = {k: v for k, v in overrides.items() if k.startswith("plant.")}
        rows[f"{label}{name}"] = Row(scenario, overrides, (scenario, {**GRAVITY_FF, **plant}))
    return rows


_MANNEQUIN_MODEL = {"controller.nominal_preset": "mannequin"}
ROW_GROUPS = {
    "posture": {label: Row(scenario) for label, scenario in POSTURE_ROWS.items()},
    "tracking": _tracking_rows("tracking_tremor_mpc_bmflc", "tracking, ",
                               {"MPC + BMFLC": {}, "MPC + network": NETWORK}),
    # thesis Fig. 3.14: the plant's hand swapped while controller (and estimator) keep the mannequin model
    "robustness": _tracking_rows("tracking_tremor_mpc_bmflc", "robustness, MPC + network, ",
                                 {f"{hand} hand": {"plant.hand_preset": hand, **_MANNEQUIN_MODEL, **NETWORK}
                                  for hand in ROBUSTNESS_HANDS}),
    # ideal loop: the MPC tracks the generator's trajectory (assumption A4); measured loop: the
    # voluntary part of the estimated motion, while the trajectory reaches only the user
    "intent": _tracking_rows("tracking_tremor_user_intent_bmflc", "user intent, ", {"MPC + BMFLC": {}}),
    "tawe": {"TAWE, MPC": Row("tawe_posture_tremor_mpc", baseline=("tawe_posture_tremor_gravity_ff", {})),
             "TAWE, MPC + BMFLC": Row("tawe_posture_tremor_mpc_bmflc", baseline=("tawe_posture_tremor_gravity_ff", {}))},
}


def _slug(label: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_")


@dataclass(frozen=True)
class EstimationQuality:
    """Per axis [RUD, FE]: RMS errors of the estimated angle (rad) and rate (rad/s); the
    tremor estimate's R^2 against the true torque at its best lag and that lag (s); the
    mean NIS (4 for a consistent filter)."""

    angle_rms: tuple[float, float]
    rate_rms: tuple[float, float]
    tremor_r2: tuple[float, float]
    tremor_r2_at_zero_lag: tuple[float, float]
    tremor_lag: tuple[float, float]
    nis_mean: float


def estimation_quality(run, settle: float = 1.0) -> EstimationQuality:
    """From a recorded measured run with ``plant.q_*``, ``plant.dq_*``, ``tremor.tau_tremor_*``
    and the estimator's ``q_est_*``, ``dq_est_*``, ``tau_tremor_est_*``, ``nis``."""
    t = run.time
    keep = t >= t[0] + settle
    h = float(np.median(np.diff(t)))
    angle, rate, r2, r2_zero, lag = [], [], [], [], []
    for axis in AXES:
        angle.append(_rms(run[f"estimator.q_est_{axis}"][keep] - run[f"plant.q_{axis}"][keep]))
        rate.append(_rms(run[f"estimator.dq_est_{axis}"][keep] - run[f"plant.dq_{axis}"][keep]))
        truth, estimate = run[f"tremor.tau_tremor_{axis}"][keep], run[f"estimator.tau_tremor_est_{axis}"][keep]
        scores = [_r2(truth[:len(truth) - k], estimate[k:]) for k in range(MAX_LAG)]
        best = int(np.argmax(scores))
        r2.append(scores[best])
        r2_zero.append(scores[0])
        lag.append(best * h)
    return EstimationQuality(tuple(angle), tuple(rate), tuple(r2), tuple(r2_zero), tuple(lag),
                             float(np.mean(run["estimator.nis"][keep])))


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _r2(truth, estimate) -> float:
    return float(1.0 - np.sum((estimate - truth) ** 2) / np.sum((truth - truth.mean()) ** 2))


@dataclass(frozen=True)
class LoopComparison:
    ideal: dict[str, tuple[float, float]]       # row -> tremor-band RMS / ideal gravity FF, [RUD, FE]
    measured: dict[str, tuple[float, float]]
    tracking: dict[str, tuple[tuple[float, float], tuple[float, float]]]   # row -> (ideal, measured) RMS, rad
    estimation: EstimationQuality                # of the measured MPC run
    table: str


def survival(ideal: float, measured: float) -> float:
    """The share of the ideal loop's suppression (1 - ratio) the measured loop keeps."""
    return (1.0 - measured) / (1.0 - ideal) if ideal < 1.0 else math.nan


def ideal_vs_measured(out_dir: Path, overrides: dict | None = None, rows: dict | None = None,
                      progress: bool = False, log=print, jobs: int = 1) -> LoopComparison:
    """Every row of ``rows`` (label -> ``Row``; default the posture group of ``ROW_GROUPS``) in
    the ideal and in the measured loop, with ``overrides`` (a replayed subject, a stop time) on
    top of each row's own; ``jobs`` runs at a time."""
    out_dir = Path(out_dir)
    overrides = dict(overrides or {})
    rows = ROW_GROUPS["posture"] if rows is None else rows
    runs, baselines = {}, {}
    for label, row in rows.items():
        scenario, base_overrides = row.baseline
        key = ("base", scenario, tuple(sorted(base_overrides.items())))
        if key not in runs:
            name = "ideal_gravity_ff" if row.baseline == (BASELINE, {}) else f"ideal_gravity_ff_{_slug(label)}"
            runs[key] = (scenario, out_dir / name, {**base_overrides, **overrides})
        baselines[label] = key
        runs[("ideal", label)] = (row.scenario, out_dir / f"ideal_{_slug(label)}", {**row.overrides, **overrides})
        runs[("measured", label)] = (f"measured_{row.scenario}", out_dir / f"measured_{_slug(label)}",
                                     {**row.overrides, **overrides})
    results = run_many(runs, jobs, progress, log)

    ideal, measured, tracking, estimation = {}, {}, {}, None
    for label, row in rows.items():
        base = results[baselines[label]][0]
        (mi, _), (mm, run) = results[("ideal", label)], results[("measured", label)]
        ideal[label], measured[label] = suppression_ratio(mi, base), suppression_ratio(mm, base)
        tracking[label] = (mi.tracking_rms, mm.tracking_rms)
        if row.scenario == "posture_tremor_mpc" and not row.overrides:
            estimation = estimation_quality(run)
    lines = ["tremor-band RMS over the same tremor unsuppressed (the ideal loop with the controller's gains zero: "
             "gravity feed-forward only), RUD / FE (below 1: suppressed; - on an axis without tremor); survives: "
             "(1 - measured) / (1 - ideal); tracking RMS against the reference (the user's intent where a user "
             "is in the loop) in degrees, after the first second", "",
             "| row | tracking RMS, ideal loop | tracking RMS, measured loop | band ratio, ideal loop "
             "| band ratio, measured loop | suppression that survives |", "|---|---|---|---|---|---|"]
    for label in rows:
        i, m = ideal[label], measured[label]
        kept = [survival(i[axis], m[axis]) for axis in range(len(AXES))]
        ti, tm = tracking[label]
        lines.append(f"| {label} | {format_pair(ti, 180 / math.pi)} | {format_pair(tm, 180 / math.pi)} "
                     f"| {format_pair(i)} | {format_pair(m)} | {format_pair(kept, fmt='{:.0%}')} |")
    if estimation is not None:
        e = estimation
        lines += ["", "estimator in the measured MPC run (RUD / FE): angle error RMS "
                  f"{e.angle_rms[0]:.2e} / {e.angle_rms[1]:.2e} rad, rate error RMS {e.rate_rms[0]:.2e} / "
                  f"{e.rate_rms[1]:.2e} rad/s, tremor torque R2 {e.tremor_r2_at_zero_lag[0]:.3f} / "
                  f"{e.tremor_r2_at_zero_lag[1]:.3f} at zero lag, {e.tremor_r2[0]:.3f} / {e.tremor_r2[1]:.3f} "
                  f"at its best lag of {e.tremor_lag[0] * 1e3:.0f} / {e.tremor_lag[1] * 1e3:.0f} ms; "
                  f"mean NIS {e.nis_mean:.2f} (4 if consistent)"]
    table = "\n".join(lines)
    (out_dir / "ideal_vs_measured.md").write_text(table + "\n")
    return LoopComparison(ideal, measured, tracking, estimation, table)


def bandwidth_sweep(out_dir: Path, bandwidths=(5.0, 10.0, 20.0, 50.0), overrides: dict | None = None,
                    rows: dict | None = None, progress: bool = False, log=print, jobs: int = 1,
                    mpc_models_actuator: bool = True):
    """Suppression ratio (tremor-band RMS over the ideal gravity-FF run) of each MPC row in
    the measured loop with a custom actuator of each bandwidth (Hz; the other actuator
    parameters the direct drive's), and with the ideal actuator; the MPC predicts with each
    drive's dead time and lag unless ``mpc_models_actuator`` is False. Returns (ratios,
    figure, table)."""
    from tremorsim.measured_loop import actuator_overrides

    out_dir = Path(out_dir)
    overrides = dict(overrides or {})
    rows = {k: v for k, v in POSTURE_ROWS.items() if k != "PD"} if rows is None else rows
    runs = {"base": (BASELINE, out_dir / "ideal_gravity_ff", overrides)}
    for label, scenario in rows.items():
        folder = _slug(label)
        for bandwidth in (*bandwidths, math.inf):
            actuator = actuator_overrides("ideal" if bandwidth == math.inf else "custom",
                                          None if bandwidth == math.inf else bandwidth,
                                          mpc_models_actuator=mpc_models_actuator)
            runs[(label, bandwidth)] = (f"measured_{scenario}", out_dir / f"{folder}_{bandwidth:g}Hz",
                                        {**overrides, **actuator})
    results = run_many(runs, jobs, progress, log)
    base = results["base"][0]
    ratios = {label: [suppression_ratio(results[(label, bw)][0], base) for bw in (*bandwidths, math.inf)]
              for label in rows}
    figure = _plot_bandwidth(bandwidths, ratios, out_dir / "bandwidth_sweep.png")
    head = "".join(f"{b:>14g}" for b in bandwidths) + f"{'ideal':>14}"
    lines = ["measured loop: tremor-band RMS over the ideal gravity-FF run, RUD / FE, against the actuator "
             "bandwidth (Hz)" + ("" if mpc_models_actuator else "; the MPC ignores the actuator"), f"{'':<16}{head}"]
    lines += [f"{label:<16}" + "".join(f"{r[0]:>7.3f}/{r[1]:<6.3f}" for r in rs) for label, rs in ratios.items()]
    table = "\n".join(lines)
    (out_dir / "bandwidth_sweep.md").write_text(table + "\n")
    return ratios, figure, table


def _plot_bandwidth(bandwidths, ratios: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    x = list(range(len(bandwidths) + 1))
    for col, (ax, axis) in enumerate(zip(axes, ("RUD", "FE"))):
        for label, rows in ratios.items():
            ax.plot(x, [r[col] for r in rows], "o-", label=label)
        ax.set_xticks(x, [f"{b:g}" for b in bandwidths] + ["ideal"])
        ax.set_xlabel("actuator bandwidth (Hz)")
        ax.set_ylabel("tremor-band RMS / gravity FF only")
        ax.set_yscale("log")
        ax.set_title(axis)
        ax.grid(alpha=0.3, which="both")
    axes[1].legend(fontsize=8)
    fig.suptitle("Measured loop: suppression against the actuator bandwidth (lower is better)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# the passive calibration of the intent admittance's model-error map: no user, the device moves
# the hand along the generator's trajectory (the measured loop's offset-free MPC)
CALIBRATION_SCENARIO = "measured_mpc_tracking"
INTENT_SCENARIO = "measured_tracking_user_intent"


def intent_model_error(run, nominal: dict, settle: float = 1.0) -> dict:
    """The estimator overrides (``estimator.intent_offset_*``, ``estimator.intent_gravity_share_*``)
    that remove a model error from the user's torque (``state_estimator.intent_admittance``),
    fitted on a passive calibration run (recorded ``estimator.q_est_*`` and
    ``estimator.tau_bias_est_*``, after ``settle`` s) against the nominal gravity torque at
    the estimated posture of the model with the ``NOMINAL_MODEL_FIELDS`` values ``nominal``."""
    from state_estimator.estimator import EstimatorSettings, WristStateEstimator
    from state_estimator.intent_admittance import identify_model_error

    estimator = WristStateEstimator(EstimatorSettings(**nominal))
    keep = run.time >= run.time[0] + settle
    q = np.column_stack([run[f"estimator.q_est_{axis}"][keep] for axis in AXES])
    bias = np.column_stack([run[f"estimator.tau_bias_est_{axis}"][keep] for axis in AXES])
    offset, share = identify_model_error(np.array([estimator.gravity_torque(p) for p in q]), bias)
    return {**{f"estimator.intent_offset_{axis}": round(float(o), 6) for axis, o in zip(AXES, offset)},
            **{f"estimator.intent_gravity_share_{axis}": round(float(s), 4) for axis, s in zip(AXES, share)}}


@dataclass(frozen=True)
class IntentCalibration:
    maps: dict[str, dict]                                   # hand -> the fitted overrides
    intent_rms: dict[str, dict[str, tuple[float, float]]]   # hand -> run -> RMS, rad
    table: str


def intent_calibration(out_dir: Path, hands=ROBUSTNESS_HANDS, nominal_preset: str = "mannequin",
                       overrides: dict | None = None, progress: bool = False, log=print,
                       jobs: int = 1) -> IntentCalibration:
    """For each plant hand under a model of ``nominal_preset``: the passive calibration run,
    the map fitted on it (``intent_model_error``), and the user-intent scenario without the
    map, with it, and with gravity support alone, as intent RMS (against the generator's
    trajectory, the user's intent)."""
    out_dir = Path(out_dir)
    overrides = dict(overrides or {})
    model = {"controller.nominal_preset": nominal_preset}
    calibrations = run_many({hand: (CALIBRATION_SCENARIO, out_dir / f"{hand}_calibration",
                                    {**overrides, **model, "plant.hand_preset": hand}) for hand in hands},
                            jobs, progress, log)
    maps = {hand: intent_model_error(calibrations[hand][1], {"nominal_preset": nominal_preset}) for hand in hands}
    variants = {"without the map": lambda hand: {}, "with the map": lambda hand: maps[hand],
                "gravity support only": lambda hand: measured_gravity_support()}
    runs = {(hand, name): (INTENT_SCENARIO, out_dir / f"{hand}_{_slug(name)}",
                           {**overrides, **model, "plant.hand_preset": hand, **extra(hand)})
            for hand in hands for name, extra in variants.items()}
    results = run_many(runs, jobs, progress, log)
    rms = {hand: {name: results[(hand, name)][0].tracking_rms for name in variants} for hand in hands}
    lines = [f"user intent with the admittance, model {nominal_preset}: intent RMS RUD / FE in degrees after the "
             "first second; the map fitted on a passive calibration run (no user, the device moving the hand "
             f"along the generator's trajectory, {CALIBRATION_SCENARIO})", "",
             "| plant hand | map: offset (N·m), gravity share | " + " | ".join(variants) + " |",
             "|---|---|" + "---|" * len(variants)]
    for hand in hands:
        m = maps[hand]
        fitted = " / ".join(f"{m[f'estimator.intent_offset_{a}']:+.4f}, {m[f'estimator.intent_gravity_share_{a}']:+.3f}"
                            for a in AXES)
        lines.append(f"| {hand} | {fitted} | " + " | ".join(format_pair(rms[hand][name], 180 / math.pi)
                                                            for name in variants) + " |")
    table = "\n".join(lines)
    (out_dir / "intent_calibration.md").write_text(table + "\n")
    return IntentCalibration(maps, rms, table)
