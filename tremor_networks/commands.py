"""``tremorsim nn train`` and ``tremorsim nn evaluate``: thin commands over
``tremor_networks.training`` and ``tremor_networks.evaluation`` (torch is imported only when
a command runs)."""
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
                 "batch_size", "lr", "rate_fan_in", "bn_momentum", "patience", "gamma1", "gamma2", "seed", "device")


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
    network = NetworkSettings(architecture=args.architecture, batchnorm_momentum=args.bn_momentum)
    settings = TrainSettings(learning_rate=args.lr, rate_fan_in=args.rate_fan_in, max_epochs=args.epochs,
                             batch_size=args.batch_size, patience=args.patience, gamma1=args.gamma1,
                             gamma2=args.gamma2, seed=args.seed, device=args.device)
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


def register_commands(subparsers):
    """Add ``nn train`` and ``nn evaluate``; returns the ``nn`` sub-parsers (the application adds
    ``nn study`` and ``nn train-corpus`` there)."""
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
    p.add_argument("--rate-fan-in", type=int, default=1000, help="Dense layers with more inputs learn at lr x this / "
                   "inputs (default 1000; 0: one rate, the thesis's, under which the convolutional networks collapse)")
    p.add_argument("--bn-momentum", type=float, default=0.9,
                   help="BatchNorm momentum, Keras's convention: the share of its moving statistics kept per batch, "
                   "[0, 1) (default 0.9; the listings' 0.99 leaves them unsettled after a short run)")
    p.add_argument("--patience", type=positive(int), default=7, help="early-stopping patience in epochs (default 7)")
    p.add_argument("--gamma1", type=float, default=0.0, help="weight of the first-difference loss, eq. 2.9 (default 0)")
    p.add_argument("--gamma2", type=float, default=0.0,
                   help="weight of the second-difference loss, eq. 2.10 (default 0)")
    p.add_argument("--seed", type=int, default=0, help="default 0")
    p.add_argument("--device", choices=DEVICES, default="auto", help="auto: a GPU when present (default)")
    p.add_argument("--out", help="checkpoint path (default runs/nn/<subject>_<architecture>.pt)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="RMSE, R2, Pearson r of a checkpoint on a record's test part",
                       epilog=NN_EPILOG, formatter_class=raw)
    p.add_argument("checkpoint", help="a checkpoint written by tremorsim nn train")
    p.add_argument("record", help="NAME.csv (with NAME.json) or NAME.mat, preprocessed as at training")
    p.add_argument("--split", choices=("train", "validation", "test"), default="test", help="default test")
    p.add_argument("--json", action="store_true", help="print the scores (with per-step lists) as JSON")
    p.set_defaults(func=cmd_evaluate)
    return sub
