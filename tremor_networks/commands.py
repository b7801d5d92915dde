"""``tremorsim nn train``, ``tremorsim nn train-corpus`` and ``tremorsim nn evaluate``: thin
commands over ``tremor_networks.training``, ``tremor_networks.corpus_training`` and
``tremor_networks.evaluation`` (torch is imported only when a command runs)."""
from __future__ import annotations

import argparse
import json
import shlex
import time
from pathlib import Path

from cosim_common.cli_types import positive
from tremor_networks.settings import ARCHITECTURES, DEVICES, DISPLAY_NAMES

NN_EPILOG = """examples:
  tremorsim nn train data/synthetic/S1.csv                       Seq CNN-LSTM 1, EMG + FE angle, 1 kHz, 1 s -> 100 ms
  tremorsim nn train data/synthetic/S4.csv --architecture y_cnn_lstm2 --gamma1 0.1 --gamma2 0.1
  tremorsim nn train data/synthetic/S1.csv --rate 200 --output-s 0.1 --inputs angle_fe --stride 2 \\
      --epochs 20 --out runs/nn/S1_inloop.pt                      a one-channel 200 Hz model, 200 -> 20 samples
  tremorsim nn evaluate runs/nn/S1_seq_cnn_lstm1.pt data/synthetic/S5.csv   scores on S5's test part
architectures: """ + ", ".join(f"{k} ({v})" for k, v in DISPLAY_NAMES.items())

TRAIN_OPTIONS = ("architecture", "rate", "input_s", "output_s", "stride", "inputs", "target", "epochs",
                 "batch_size", "lr", "patience", "gamma1", "gamma2", "seed", "device")


CORPUS_TRAIN_OPTIONS = ("architecture", "residual", "minutes", "epochs", "windows_per_epoch", "patience", "lr",
                        "train_subjects", "corpus_seed", "seed")


def _channels(text: str) -> tuple:
    return tuple(c.strip() for c in text.split(",") if c.strip())


def _command_line(args) -> str:
    """The training command with every option spelled out (defaults included), so the
    JSON beside a checkpoint reproduces it whatever the defaults become."""
    words = ["tremorsim", "nn", "train", args.record]
    for name in TRAIN_OPTIONS:
        words += [f"--{name.replace('_', '-')}", str(getattr(args, name))]
    return shlex.join(words + ["--out", str(args.out)] if args.out else words)


def _print_scores(scores: dict, target: str) -> None:
    print(f"test part ({scores['windows']} windows), scaled 0..1 as at training: RMSE {scores['rmse']:.4f}"
          f" ({target}: {scores['rmse_unit']:.4g} in its unit), R2 {scores['r2']:.3f}, "
          f"Pearson r {scores['pearson']:.3f}")


def cmd_train(args) -> int:
    from cosim_common.settings import ProblemList
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_data.preprocessing import PreprocessSettings
    from tremor_networks.checkpoint import save_checkpoint
    from tremor_networks.evaluation import processed_signals
    from tremor_networks.settings import NetworkSettings, TrainSettings
    from tremor_networks.training import train_network

    window = WindowSettings(input_s=args.input_s, output_s=args.output_s, stride=args.stride,
                            inputs=_channels(args.inputs), targets=(args.target,))
    network = NetworkSettings(architecture=args.architecture)
    settings = TrainSettings(learning_rate=args.lr, max_epochs=args.epochs, batch_size=args.batch_size,
                             patience=args.patience, gamma1=args.gamma1, gamma2=args.gamma2, seed=args.seed,
                             device=args.device)
    # every problem of the three at once, before the record is read
    ProblemList([*window.validate(), *network.validate(), *settings.validate()]).raise_if_any("training options")
    started = time.perf_counter()
    processed = processed_signals(Path(args.record), PreprocessSettings(rate_hz=args.rate),
                                  (*window.inputs, *window.targets))
    dataset = TremorDataset(processed, window)
    if not args.quiet:
        print(dataset.describe())
    result = train_network(dataset, network, settings, progress=not args.quiet)
    wall = time.perf_counter() - started
    out = Path(args.out) if args.out else Path("runs/nn") / f"{dataset.subject}_{args.architecture}.pt"
    ckpt = result.checkpoint
    target = ckpt.targets[0]
    span = ckpt.scaler["high"][target] - ckpt.scaler["low"][target]
    scores = {**ckpt.metrics["test"], "rmse_unit": ckpt.metrics["test"]["rmse"] * span}
    ckpt.training["command"] = _command_line(args)
    ckpt.training["wall_time_s"] = wall
    save_checkpoint(out, ckpt)
    summary = {"checkpoint": str(out), "command": ckpt.training["command"], "seed": settings.seed,
               "architecture": args.architecture, "parameters": ckpt.training["parameters"],
               "epochs_run": len(result.history), "best_epoch": result.best_epoch, "device": result.device,
               "training_windows_per_second": result.windows_per_second, "wall_time_s": wall, "test": scores}
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    params = ckpt.training["parameters"]
    print(f"{DISPLAY_NAMES[args.architecture]} ({params['total']} parameters, {params['trainable']} trainable) "
          f"on {result.device}: {len(result.history)} epochs, best {result.best_epoch} (validation loss "
          f"{result.history[result.best_epoch - 1]['validation_loss']:.4g}), "
          f"{result.windows_per_second:.0f} windows/s, {wall:.1f} s")
    _print_scores(scores, target)
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0


def cmd_evaluate(args) -> int:
    from tremor_networks.checkpoint import load_checkpoint
    from tremor_networks.evaluation import evaluate_checkpoint

    checkpoint = load_checkpoint(Path(args.checkpoint))
    scores = evaluate_checkpoint(checkpoint, Path(args.record), args.split)
    if args.json:
        print(json.dumps(scores, indent=2))
        return 0
    print(f"{DISPLAY_NAMES[checkpoint.network.architecture]} trained on {checkpoint.subject} "
          f"({checkpoint.rate_hz:g} Hz, {checkpoint.input_samples} -> {checkpoint.horizon} samples, inputs "
          f"{', '.join(checkpoint.inputs)}) on {Path(args.record).name}, {args.split} part:")
    _print_scores(scores, checkpoint.targets[0])
    return 0


def cmd_train_corpus(args) -> int:
    from dataclasses import asdict

    from tremor_data.corpus import CorpusSettings, build_corpus
    from tremor_networks.checkpoint import save_checkpoint
    from tremor_networks.corpus_evaluation import card_markdown, evaluate_corpus, origin_windows, tune_bmflc
    from tremor_networks.corpus_training import CorpusTrainSettings, train_on_corpus
    from tremor_networks.settings import NetworkSettings
    from cosim_common.settings import ProblemList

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


def register_commands(subparsers):
    """Add ``nn train``, ``nn train-corpus`` and ``nn evaluate``; returns the ``nn`` sub-parsers
    (the application adds ``nn study`` there)."""
    raw = argparse.RawDescriptionHelpFormatter
    nn = subparsers.add_parser("nn", help="tremor networks (thesis ch. 2): train, evaluate, study",
                               epilog=NN_EPILOG, formatter_class=raw)
    sub = nn.add_subparsers(dest="nn_command", required=True)

    p = sub.add_parser("train", help="train one appendix-A network on a record; writes a checkpoint + JSON",
                       epilog=NN_EPILOG, formatter_class=raw)
    p.add_argument("record", help="NAME.csv (with NAME.json) or NAME.mat (tremor_data)")
    p.add_argument("--architecture", choices=ARCHITECTURES, default="seq_cnn_lstm1", help="default seq_cnn_lstm1")
    p.add_argument("--rate", type=positive(float), default=1000.0, help="processing rate in Hz (default 1000)")
    p.add_argument("--input-s", type=positive(float), default=1.0, help="input history in s (default 1.0)")
    p.add_argument("--output-s", type=positive(float), default=0.1, help="prediction horizon in s (default 0.1)")
    p.add_argument("--stride", type=positive(int), default=1, help="samples between windows (default 1)")
    p.add_argument("--inputs", default="emg_flexor,emg_extensor,angle_fe",
                   help="input channels, comma-separated (default emg_flexor,emg_extensor,angle_fe)")
    p.add_argument("--target", default="angle_fe", help="predicted channel (default angle_fe)")
    p.add_argument("--epochs", type=positive(int), default=100, help="most epochs (default 100)")
    p.add_argument("--batch-size", type=positive(int), default=64, help="default 64")
    p.add_argument("--lr", type=positive(float), default=1e-3, help="Adam learning rate (default 0.001)")
    p.add_argument("--patience", type=positive(int), default=7, help="early-stopping patience in epochs (default 7)")
    p.add_argument("--gamma1", type=float, default=0.0, help="weight of the first-difference loss, eq. 2.9 (default 0)")
    p.add_argument("--gamma2", type=float, default=0.0,
                   help="weight of the second-difference loss, eq. 2.10 (default 0)")
    p.add_argument("--seed", type=int, default=0, help="default 0")
    p.add_argument("--device", choices=DEVICES, default="auto", help="auto: a GPU when present (default)")
    p.add_argument("--out", help="checkpoint path (default runs/nn/<subject>_<architecture>.pt)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("train-corpus", help="train an in-loop forecaster on a generated corpus of many subjects; "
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

    p = sub.add_parser("evaluate", help="RMSE, R2, Pearson r of a checkpoint on a record's test part",
                       epilog=NN_EPILOG, formatter_class=raw)
    p.add_argument("checkpoint", help="a checkpoint written by tremorsim nn train")
    p.add_argument("record", help="NAME.csv (with NAME.json) or NAME.mat, preprocessed as at training")
    p.add_argument("--split", choices=("train", "validation", "test"), default="test", help="default test")
    p.add_argument("--json", action="store_true", help="print the scores (with per-step lists) as JSON")
    p.set_defaults(func=cmd_evaluate)
    return sub
