"""Online fine-tuning of the in-loop network: forecast error over time on series the base
model never saw, with and without adaptation, and the step time with it on.

Each series (from a corpus written by ``tremorsim nn train-corpus --corpus-out``, or built
here with the default settings) is stepped through the predictor core exactly as the FMU
steps it (``predictor_fmu.evaluation``, sensor delay ``--delay``), once with ``nn_adapt``
off and once on (``--rate``); the error of the forecast k = 1 and k = 20 loop steps ahead is
scored in consecutive blocks of ``--block`` seconds (R^2 per block about the block's mean).
Besides, a stationary sinusoid and a silent (all-zero, then tiny noise) input check that
adaptation neither diverges nor drifts. Step times are wall times of ``make_step`` on one
thread (the machine's load is printed: compare runs of the same load only).

``--loop-seconds S``: the whole loop's step under the master as well (``loop_step.py``'s
interleaved runner: the shipped MPC + network scenario with adaptation off, on, and on with the
compiled engine, taking turns chunk by chunk), wall time per step p50 / p99 / max and the
predictor's doStep beside the 5 ms deadline.

    python benchmarks/nn_adaptation.py CHECKPOINT [--corpus corpus.npz] [--series S5-replay TE003-physiological]
        [--loop-seconds 10]
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, whatever is installed


def block_scores(record, forecasts, ready, block_samples: int, steps=(1, 20)) -> list[dict]:
    n = len(record.time)
    horizon = forecasts.shape[1]
    origins = np.flatnonzero(ready[: n - horizon])
    out = []
    for first in range(0, n, block_samples):
        chosen = origins[(origins >= first) & (origins < first + block_samples)]
        if chosen.size < 10:
            continue
        row = {"t0_s": float(record.time[first])}
        for k in steps:
            truth, guess = record.torque[chosen + k, 1], forecasts[chosen, k - 1, 1]
            row[f"r2@{k}"] = float(1 - np.sum((truth - guess) ** 2) / np.sum((truth - truth.mean()) ** 2))
            row[f"rmse@{k}"] = float(np.sqrt(np.mean((truth - guess) ** 2)))
        out.append(row)
    return out


def run(record, checkpoint: str, adapt: bool, rate: float, delay: float, sensed=None):
    from predictor_fmu.bmflc import BmflcSettings
    from predictor_fmu.evaluation import run_forecasts
    from predictor_fmu.predictor import PredictorSettings

    settings = PredictorSettings(backend="nn", model_file=checkpoint, tremor_delay=delay, nn_adapt=adapt,
                                 nn_adapt_rate=rate)
    return run_forecasts(record, settings, BmflcSettings(), sensed=sensed)


LOOP_SCENARIOS = {
    "MPC + network, adaptation off": ("posture_tremor_mpc_network", {}),
    "MPC + network, adaptation on": ("posture_tremor_mpc_network", {"predictor.nn_adapt": True}),
    "MPC + network, adaptation on, compiled engine": ("posture_tremor_mpc_network",
                                                      {"predictor.nn_adapt": True, "predictor.nn_engine": "compiled"}),
}
DEADLINE_MS = 5.0


def loop_steps(seconds: float) -> dict:
    """The whole loop's wall time per step with adaptation off and on (module docstring)."""
    from loop_step import run_interleaved

    wall, _, _, dostep, orders = run_interleaved(seconds, 0.5, LOOP_SCENARIOS)
    out = {}
    print(f"\nwhole loop under the master, {seconds:g} s each ({len(next(iter(wall.values())))} steps), "
          f"load average {os.getloadavg()[0]:.1f}: wall ms per step p50 / p99 / max; the predictor's doStep")
    for label, times in wall.items():
        ms = times * 1e3
        predictor = dostep[label][:, orders[label].index("predictor")] * 1e3
        row = {"wall_ms": {"p50": float(np.median(ms)), "p99": float(np.percentile(ms, 99)), "max": float(ms.max())},
               "predictor_dostep_ms": {"p50": float(np.median(predictor)), "p99": float(np.percentile(predictor, 99)),
                                       "max": float(predictor.max())},
               "steps_over_deadline": int((ms > DEADLINE_MS).sum())}
        out[label] = row
        w, d = row["wall_ms"], row["predictor_dostep_ms"]
        print(f"  {label:<46} {w['p50']:.3f} / {w['p99']:.3f} / {w['max']:.3f}   predictor {d['p50']:.3f} / "
              f"{d['p99']:.3f} / {d['max']:.3f}   steps over {DEADLINE_MS:g} ms: {row['steps_over_deadline']}")
    return out


def main() -> int:
    import torch

    torch.set_num_threads(1)
    from predictor_fmu.evaluation import TorqueTrace
    from tremor_networks.corpus import TremorCorpus, build_corpus

    parser = benchmark_parser(__doc__)
    parser.add_argument("checkpoint")
    parser.add_argument("--corpus", help="corpus .npz (default: build the default corpus without replay)")
    parser.add_argument("--series", nargs="*", default=["S5-physiological", "TE003-physiological"],
                        help="corpus series to score (none: only the stationary and silent checks)")
    parser.add_argument("--rate", type=float, default=0.05)
    parser.add_argument("--delay", type=float, default=0.005)
    parser.add_argument("--block", type=float, default=5.0, help="seconds per scoring block (default 5)")
    parser.add_argument("--loop-seconds", type=float, default=0.0,
                        help="also the whole loop's step under the master, this many simulated seconds each")
    args = parser.parse_args()
    from tremor_networks.corpus import CorpusSettings

    corpus = None
    if args.series:
        corpus = TremorCorpus.load(args.corpus) if args.corpus else build_corpus(CorpusSettings(replay=False))
    h = 1.0 / (corpus.settings.rate_hz if corpus else CorpusSettings().rate_hz)
    results = {"load_average": os.getloadavg(), "rate": args.rate, "delay_s": args.delay, "series": {}}
    records = []
    for name in args.series:
        series = next(s for s in corpus.series if s.name == name)
        t = h * np.arange(series.clean.size)
        # the predictor sees the observed torque; it is scored against the clean one
        records.append((TorqueTrace(name, t, np.column_stack([np.zeros_like(t), series.clean])),
                        np.column_stack([np.zeros_like(t), series.observed])))
    rng = np.random.default_rng(0)
    t = h * np.arange(int(60 / h))
    sine = 0.1 * np.sin(2 * np.pi * 5.0 * t)
    silent = np.where(t < 30, 0.0, 1e-5 * rng.standard_normal(t.size))
    records += [(TorqueTrace("stationary-sine-5Hz", t, np.column_stack([0 * t, sine])), None),
                (TorqueTrace("silent-then-1e-5-noise", t, np.column_stack([0 * t, silent])), None)]
    for record, observed in records:
        entry = {}
        for adapt in (False, True):
            # the sensor reports the observed series (noise included); scored against the clean one
            forecasts, ready, times = run(record, args.checkpoint, adapt, args.rate, args.delay, observed)
            label = "adapted" if adapt else "base"
            entry[label] = {"blocks": block_scores(record, forecasts, ready, int(args.block / h)),
                            "step_us": {"median": float(np.median(times) * 1e6),
                                        "p99": float(np.percentile(times, 99) * 1e6),
                                        "max": float(times.max() * 1e6)},
                            "max_abs_forecast": float(np.abs(forecasts).max())}
        results["series"][record.name] = entry
        print(f"\n{record.name}: block start s | base R2@1 R2@20 | adapted R2@1 R2@20")
        for b, a in zip(entry["base"]["blocks"], entry["adapted"]["blocks"]):
            print(f"  {b['t0_s']:5.0f} | {b['r2@1']:7.4f} {b['r2@20']:7.4f} | {a['r2@1']:7.4f} {a['r2@20']:7.4f}")
        for label in ("base", "adapted"):
            st = entry[label]["step_us"]
            print(f"  {label}: step median {st['median']:.0f} us, p99 {st['p99']:.0f} us, max {st['max']:.0f} us; "
                  f"largest |forecast| {entry[label]['max_abs_forecast']:.3g} N.m")
    if args.loop_seconds > 0:
        results["loop"] = loop_steps(args.loop_seconds)
    results["load_average_end"] = os.getloadavg()
    print(f"\nload average at the start {results['load_average']}, at the end {results['load_average_end']}")
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
