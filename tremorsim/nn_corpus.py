"""``tremorsim nn train-corpus``: the in-loop forecaster trained on a corpus
(``tremor_networks.corpus``, ``tremor_networks.corpus_training``) and its card: scores of a
forecaster on the series of a corpus, beside the trivial and the physical baselines on the
very same forecast origins.

For every series, forecast origins every ``stride`` samples (after ``history`` samples of
warm-up); at each, the history observed up to it (with its sensor noise) and the clean
torque of the next ``horizon`` samples. Predictors: the network (its last
``input_samples``), its linear predictor alone (the residual's base, when it has one), hold
(the newest observed sample) and BMFLC (``predictor_fmu.bmflc``: the thesis's settings and
the ones tuned on the validation series, ``tune_bmflc``). Scores per series and step k
(samples past the newest observed one): R^2 about the series' mean and RMSE (N*m); a group
of series (a split, a family) is summarised by the mean and the minimum of the per-series R^2.
"""
from __future__ import annotations

import argparse
import itertools
import json
import shlex
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim_common.cli_types import positive

HISTORY = 400           # samples of history at each origin (BMFLC's window may use it all)
BMFLC_GRID = {"window": (150, 400), "stride": (2, 5), "band": ((2.0, 7.0), (2.0, 13.0)),
              "reg": (0.01, 1.0, 50.0)}
BMFLC_COMPONENTS_PER_HZ = 3.2   # the thesis's 16 components over 2-7 Hz (5 Hz)
CORPUS_TRAIN_OPTIONS = ("architecture", "residual", "minutes", "epochs", "windows_per_epoch", "patience", "lr",
                        "train_subjects", "corpus_seed", "seed")


@dataclass
class OriginWindows:
    """``history (n, HISTORY)`` observed and ``future (n, horizon)`` clean, N*m."""

    name: str
    history: np.ndarray
    future: np.ndarray


def origin_windows(series, horizon: int, stride: int, history: int = HISTORY) -> OriginWindows:
    from numpy.lib.stride_tricks import sliding_window_view

    n = series.clean.size
    starts = np.arange(0, n - history - horizon + 1, stride)
    past = sliding_window_view(series.observed.astype(np.float32), history)[starts]
    future = sliding_window_view(series.clean.astype(np.float32)[history:], horizon)[starts]
    return OriginWindows(series.name, np.ascontiguousarray(past), np.ascontiguousarray(future))


def bmflc_settings(window: int, stride: int, band, reg: float):
    from predictor_fmu.bmflc import BmflcSettings

    components = max(4, int(round(BMFLC_COMPONENTS_PER_HZ * (band[1] - band[0]))))
    return BmflcSettings(window=window, stride=stride, components=components, f_low=band[0], f_high=band[1],
                         reg=reg)


def bmflc_forecasts(history: np.ndarray, settings, sample_time: float, horizon: int) -> np.ndarray:
    """BMFLC's forecasts k = 1..horizon past the newest sample of each history row."""
    from predictor_fmu.bmflc import BmflcPredictor

    model = BmflcPredictor(settings, sample_time, horizon, 0.0)
    window = history[:, -model.span:][:, model.window_slice]
    return window @ model.forecast_map.T


def network_forecasts(model, history: np.ndarray, input_samples: int, batch: int = 2048) -> np.ndarray:
    import torch

    out = []
    model.eval()
    with torch.inference_mode():
        for start in range(0, history.shape[0], batch):
            x = torch.from_numpy(np.ascontiguousarray(history[start:start + batch, -input_samples:]))[:, :, None]
            out.append(model(x).numpy())
    return np.concatenate(out)


def linear_forecasts(model, history: np.ndarray, input_samples: int) -> np.ndarray | None:
    """The residual's linear predictor alone (None without one)."""
    import torch

    if getattr(model, "linear", None) is None:
        return None
    x = torch.from_numpy(np.ascontiguousarray(history[:, -input_samples:]))[:, :, None]
    with torch.inference_mode():
        m, s, base, _ = model.scaled_parts(x)
        return (m + s * base).numpy()


def step_scores(truth: np.ndarray, guess: np.ndarray) -> dict:
    """R^2 (about the truth's mean over the series) and RMSE per step k, arrays (horizon,)."""
    residual = truth - guess
    ss_tot = np.sum((truth - truth.mean()) ** 2, axis=0)
    return {"r2": 1.0 - np.sum(residual**2, axis=0) / ss_tot, "rmse": np.sqrt(np.mean(residual**2, axis=0))}


def tune_bmflc(windows: list, sample_time: float, step: int):
    """The BMFLC settings of ``BMFLC_GRID`` with the highest mean R^2 at ``step`` over
    ``windows`` (the validation series)."""
    from predictor_fmu.bmflc import IllConditionedFit

    best, best_score = None, -np.inf
    for window, stride, band, reg in itertools.product(*BMFLC_GRID.values()):
        settings = bmflc_settings(window, stride, band, reg)
        try:
            score = np.mean([step_scores(w.future[:, step - 1:step],
                                         bmflc_forecasts(w.history, settings, sample_time, step)[:, step - 1:step])
                             ["r2"][0] for w in windows])
        except IllConditionedFit:   # not a candidate
            continue
        if score > best_score:
            best, best_score = settings, score
    return best, float(best_score)


def evaluate_corpus(model, input_samples: int, corpus, splits=("test", "heldout"), stride: int = 5,
                    tuned_bmflc: dict | None = None, steps=(1, 20), history: int = HISTORY) -> dict:
    """Per series of ``splits``: R^2 and RMSE at ``steps`` of the network, its linear
    predictor, hold, the thesis's BMFLC and each BMFLC of ``tuned_bmflc`` (step k -> the
    settings tuned for it), on the same origins (after ``history`` samples, at least the
    network's ``input_samples``)."""
    from predictor_fmu.bmflc import BmflcSettings

    rate = corpus.settings.rate_hz
    sample_time = 1.0 / rate
    horizon = max(steps)
    predictors = {"thesis BMFLC": BmflcSettings(), **{f"BMFLC tuned@{k}": v for k, v in (tuned_bmflc or {}).items()}}
    rows = []
    for split in splits:
        for series in corpus.of(split):
            w = origin_windows(series, horizon, stride, history)
            guesses = {"network": network_forecasts(model, w.history, input_samples)[:, :horizon]}
            linear = linear_forecasts(model, w.history, input_samples)
            if linear is not None:
                guesses["linear predictor"] = linear[:, :horizon]
            guesses["hold"] = np.repeat(w.history[:, -1:], horizon, axis=1)
            for label, settings in predictors.items():
                guesses[label] = bmflc_forecasts(w.history, settings, sample_time, horizon)
            scores = {label: step_scores(w.future, g) for label, g in guesses.items()}
            rows.append({"series": series.name, "subject": series.subject, "family": series.family, "split": split,
                         "origins": int(w.history.shape[0]), "tremor_rms_Nm": float(np.std(series.clean)),
                         **{f"{label} R2@{k}": float(sc["r2"][k - 1]) for label, sc in scores.items() for k in steps},
                         **{f"{label} RMSE@{k}": float(sc["rmse"][k - 1]) for label, sc in scores.items()
                            for k in steps}})
    return {"rows": rows, "predictors": ["network", *(["linear predictor"] if "linear predictor R2@1" in rows[0]
                                                      else []), "hold", *predictors], "steps": list(steps),
            "stride": stride, "rate_hz": rate}


def summary_table(result: dict) -> str:
    """Markdown: per split and family, the mean (min) per-series R^2 of each predictor at each step."""
    steps, predictors = result["steps"], result["predictors"]
    groups: dict[tuple, list] = {}
    for row in result["rows"]:
        groups.setdefault((row["split"], row["family"]), []).append(row)
        groups.setdefault((row["split"], "all"), []).append(row)
    header = "| split | family | series | " + " | ".join(f"{p} R2@{k}" for k in steps for p in predictors) + " |"
    lines = [header, "|" + "---|" * (3 + len(steps) * len(predictors))]
    for (split, family), rows in sorted(groups.items()):
        cells = []
        for k in steps:
            for p in predictors:
                values = [r[f"{p} R2@{k}"] for r in rows]
                cells.append(f"{np.mean(values):.3f} ({np.min(values):.3f})")
        lines.append(f"| {split} | {family} | {len(rows)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def series_table(result: dict, step: int) -> str:
    """Markdown: one row per series, R^2 at ``step`` of each predictor."""
    predictors = result["predictors"]
    lines = ["| series | split | RMS N.m | " + " | ".join(f"{p} R2@{step}" for p in predictors) + " |",
             "|" + "---|" * (3 + len(predictors))]
    for row in result["rows"]:
        lines.append(f"| {row['series']} | {row['split']} | {row['tremor_rms_Nm']:.3g} | "
                     + " | ".join(f"{row[f'{p} R2@{step}']:.3f}" for p in predictors) + " |")
    return "\n".join(lines)



def card_markdown(title: str, command: str, checkpoint, result: dict, tuned: dict) -> str:
    """The model card: what it is, the command, the corpus and its splits, the training,
    and the held-out scores beside the baselines (``tuned``: step -> (BMFLC settings,
    validation R^2 at that step))."""
    training, card = checkpoint.training, checkpoint.window["corpus"]
    net = checkpoint.network
    lines = [f"# {title}", "",
             f"{net.architecture} (scaling {net.scaling}, residual {net.residual}, output {net.output_activation}); "
             f"{checkpoint.input_samples} samples of observed FE tremor torque at {checkpoint.rate_hz:g} Hz in, "
             f"{checkpoint.horizon} samples out (N.m); {training['parameters']['total']} parameters.", "",
             "Trained by (the command generates its corpus):", "", f"    {command}", "",
             f"Training: {training['epochs_run']} epochs of {training['windows_per_epoch']} windows, best epoch "
             f"{training['best_epoch']} (stopped by {training['stopped']}), validation loss (scaled MSE over the "
             f"horizon) {training['history'][0]['validation_loss']:.4g} for the linear predictor alone -> "
             f"{min(h['validation_loss'] for h in training['history']):.4g}; "
             f"{sum(h['seconds'] for h in training['history']):.0f} s on one CPU thread.", "",
             "## Corpus (split by subject)", "", "| split | series | subjects | seconds | families |",
             "|---|---|---|---|---|"]
    for split, info in card["splits"].items():
        subjects = info["subjects"]
        shown = ", ".join(subjects[:6]) + (f", ... ({len(subjects)})" if len(subjects) > 6 else "")
        lines.append(f"| {split} | {info['series']} | {shown} | {info['seconds']:.0f} | "
                     + ", ".join(f"{k} {v}" for k, v in info["families"].items()) + " |")
    tuned_text = "; ".join(f"for k = {k}: M={b.window}, D={b.stride}, n={b.components}, {b.f_low:g}-{b.f_high:g} Hz, "
                           f"S={b.reg:g} (validation R2@{k} {score:.3f})" for k, (b, score) in tuned.items())
    lines += ["", "Corpus settings: " + ", ".join(f"{k}={v}" for k, v in card["settings"].items()), "",
              "## Held-out scores", "",
              f"Forecast origins every {result['stride']} samples of each series; R2 per series at k samples past "
              "the newest observed sample (k = 1: 5 ms, k = 20: 100 ms), against the clean torque; a group shows "
              "the mean (minimum) over its series. Same origins for every predictor. BMFLC tuned per step on the "
              f"validation series over {BMFLC_GRID}: {tuned_text}.", "",
              summary_table(result), "", "### Per series, 20 samples ahead (100 ms)", "",
              series_table(result, 20), "", "### Per series, 1 sample ahead (5 ms)", "", series_table(result, 1), ""]
    return "\n".join(lines)


def cmd_train_corpus(args) -> int:
    from dataclasses import asdict

    from cosim_common.settings import ProblemList
    from tremor_networks.checkpoint import save_checkpoint
    from tremor_networks.corpus import CorpusSettings, build_corpus
    from tremor_networks.corpus_training import CorpusTrainSettings, train_on_corpus
    from tremor_networks.settings import NetworkSettings

    corpus_settings = CorpusSettings(seed=args.corpus_seed, train_subjects=args.train_subjects,
                                     replay=not args.no_replay)
    network = NetworkSettings(architecture=args.architecture, output_activation="linear", scaling="window",
                              residual=args.residual)
    settings = CorpusTrainSettings(learning_rate=args.lr, max_epochs=args.epochs, max_minutes=args.minutes,
                                   windows_per_epoch=args.windows_per_epoch, patience=args.patience,
                                   seed=args.seed)
    ProblemList([*corpus_settings.validate(), *network.validate(), *settings.validate()]).raise_if_any(
        "train-corpus options")
    words = ["tremorsim", "nn", "train-corpus"]
    for name in CORPUS_TRAIN_OPTIONS:
        words += [f"--{name.replace('_', '-')}", str(getattr(args, name))]
    command = shlex.join(words + (["--no-replay"] if args.no_replay else []) + ["--out", args.out])
    started = time.perf_counter()
    log = (lambda *a, **k: None) if args.quiet else print
    corpus = build_corpus(corpus_settings, progress=not args.quiet)
    log(f"corpus built in {time.perf_counter() - started:.0f} s")
    result = train_on_corpus(corpus, network, settings, progress=not args.quiet, log=log)
    validation = [origin_windows(s, settings.horizon, 20) for s in corpus.of("validation")]
    tuned = {k: tune_bmflc(validation, 1.0 / corpus_settings.rate_hz, k) for k in (1, 20)}
    scores = evaluate_corpus(result.model, settings.input_samples, corpus,
                             tuned_bmflc={k: b for k, (b, _) in tuned.items()})
    ckpt = result.checkpoint
    ckpt.training["command"] = command
    ckpt.training["wall_time_s"] = time.perf_counter() - started
    ckpt.metrics = {"corpus": scores, "tuned_bmflc": {str(k): {"settings": asdict(b), "validation_r2": score}
                                                     for k, (b, score) in tuned.items()}}
    out = Path(args.out)
    save_checkpoint(out, ckpt)
    card = card_markdown(f"{out.stem}: in-loop tremor forecaster trained on a corpus", command, ckpt, scores, tuned)
    out.with_suffix(".md").write_text(card)
    out.with_suffix(".json").write_text(json.dumps({"checkpoint": str(out), "command": command,
                                                    "training": ckpt.training, "metrics": ckpt.metrics},
                                                   indent=1) + "\n")
    if args.corpus_out:
        corpus.save(args.corpus_out)
    print(card)
    print(f"wrote {out}, {out.with_suffix('.md')} and {out.with_suffix('.json')}")
    return 0


def add_train_corpus_parser(nn_sub) -> None:
    """Add ``nn train-corpus`` to the ``nn`` sub-parsers."""
    from tremor_networks.settings import ARCHITECTURES

    raw = argparse.RawDescriptionHelpFormatter
    p = nn_sub.add_parser("train-corpus", help="train an in-loop forecaster on a generated corpus of many subjects; "
                       "writes the checkpoint, its card (.md) and JSON", formatter_class=raw,
                       epilog="example:\n  tremorsim nn train-corpus --architecture mlp --minutes 20 "
                       "--out tremor_networks/models/inloop_corpus_mlp.pt")
    p.add_argument("--architecture", choices=ARCHITECTURES, default="mlp", help="default mlp")
    p.add_argument("--residual", choices=("linear", "none"), default="linear",
                   help="linear: correct a least-squares linear predictor (default); none: the network alone")
    p.add_argument("--minutes", type=positive(float), default=20.0, help="wall-time budget of training (default 20)")
    p.add_argument("--epochs", type=positive(int), default=60, help="most epochs (default 60)")
    p.add_argument("--windows-per-epoch", type=positive(int), default=16384, help="default 16384")
    p.add_argument("--patience", type=positive(int), default=6, help="early-stopping patience in epochs (default 6)")
    p.add_argument("--lr", type=positive(float), default=1e-3, help="Adam learning rate (default 0.001)")
    p.add_argument("--train-subjects", type=positive(int), default=48, help="drawn training subjects (default 48)")
    p.add_argument("--no-replay", action="store_true", help="leave out the replayed family (no hand simulations)")
    p.add_argument("--corpus-seed", type=int, default=0, help="seed of the corpus (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the training (default 0)")
    p.add_argument("--out", required=True, help="checkpoint path (.pt; the card and JSON go beside it)")
    p.add_argument("--corpus-out", help="also save the corpus (.npz)")
    p.add_argument("--quiet", action="store_true", help="only the card at the end")
    p.set_defaults(func=cmd_train_corpus)
