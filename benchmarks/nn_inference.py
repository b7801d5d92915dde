"""Tremor-network speed: batch-1 inference latency on one core and training throughput.

1. Seq CNN-LSTM 1 at 1 kHz (1000 samples x 3 channels in, 100 out), batch 1, one core: the
   baseline is plain eager torch as a user would call it (``torch.no_grad``) on one thread
   (on shared cores torch's default thread count only measures the contention); then the
   two engines of ``tremor_networks.inference``: frozen TorchScript, and ONNX Runtime
   (exported in memory, one intra- and inter-op thread, sequential, IOBinding) at graph
   optimisation levels ``disable`` and ``all`` (which fuses Conv + tanh and Gemm + tanh; the
   BatchNorm follows the tanh, Keras's order, so it cannot be folded into the Conv), and
   ``all`` with each inexact weight format of the large Dense layer (``WEIGHT_FORMATS``: int8
   weights, or its truncated SVD at rank 32, 16, 8), and the network without that layer
   (``features``: the Conv and LSTM alone, the floor the Dense formats of ONNX Runtime cannot
   go below); then the ``compiled`` engine (the whole network in one C kernel,
   ``tremor_networks.compiled``) with float32 (exact), float16 and int8 Dense weights (the
   Dense input quantised per call to int16), each on the same window every call (as every
   other path) and, ``_stream``, on a stream: each call the window of a 1 kHz signal moved
   on by one sample (copied into the runner inside the timed call), where the engine reuses
   the Conv and LSTM-projection rows of earlier calls (the same result to the bit); and, as
   the old path in the same run, ``compiled_unfused`` (and ``compiled_stream_unfused``): the
   LSTM layer and the Dense layer it feeds as two ops (``CompiledRunner(fuse=False)``),
   where the default adds each LSTM step's outputs to the Dense sums right after the step
   (the same result to the bit).
   With random weights only the timings mean anything; ``--checkpoint`` (a trained 1 kHz
   Seq CNN-LSTM 1, ``tremorsim nn train``) and ``--record`` time its weights and give each
   format's accuracy on the record's test windows (every ``--accuracy-stride``-th): its RMSE
   against the truth beside the exact path's, and its RMS difference from the exact forecast.
2. The in-loop model (Seq CNN-LSTM 1 at 200 Hz, 200 samples of FE tremor torque in, 20
   out): the same paths on the network, then the full ``NetworkForecast.forecast(history)``
   step (scaling, network, unscaling) with each engine, and each engine's start-up time
   (trace + freeze, or ONNX export + session).
3. Training throughput of Seq CNN-LSTM 1 at 1 kHz, batches of 64, one thread (windows per
   second per core): the training loop's batch gathering from the window views
   (``training.gather_batch``) against the baseline ``DataLoader`` over
   ``TremorDataset.torch_dataset`` (one window copied per item, then collated).

Every timing is a median and p99 over many calls after a warm-up, the paths of one network
taking turns in rounds (eager torch first, alone); each ratio is the speed-up over the eager
baseline (> 1: faster) measured in this run on this machine. Goals:
<= 250 us at 1 kHz, <= 100 us in the loop. Weights are random (Keras initialisation): the
cost does not depend on their values.

    python benchmarks/nn_inference.py [--calls 2000] [--batches 12] [--repeats 3] [--json out.json]
        [--parts 1khz loop training] [--checkpoint S1.pt --record data/synthetic/S1.csv]
"""
from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, whatever is installed

GOAL_1KHZ_US = 250.0
GOAL_LOOP_US = 100.0
PARTS = ("1khz", "loop", "training")
EXACT_PATHS = ("eager", "torchscript", "onnxruntime_disable", "onnxruntime_all", "compiled", "compiled_unfused",
               "compiled_stream", "compiled_stream_unfused")   # float32 weights


def timings(call, calls: int, warmup: int = 100) -> np.ndarray:
    for _ in range(warmup):
        call()
    times = np.empty(calls)
    clock = time.perf_counter
    for k in range(calls):
        t0 = clock()
        call()
        times[k] = clock() - t0
    return times


def interleaved_timings(calls_by_path: dict, calls: int, rounds: int = 20) -> dict:
    """``timings`` of each path, the paths taking turns in ``rounds`` rounds of ``calls /
    rounds`` calls, so that a change in the machine's load hits them alike."""
    for call in calls_by_path.values():
        timings(call, 0)
    per_round = max(1, calls // rounds)
    parts = {name: [] for name in calls_by_path}
    for _ in range(rounds):
        for name, call in calls_by_path.items():
            parts[name].append(timings(call, per_round, warmup=5))
    return {name: np.concatenate(t) for name, t in parts.items()}


def stats(times: np.ndarray) -> dict:
    return {"median_us": float(np.median(times) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6)}


def network(input_samples: int, n_inputs: int, horizon: int):
    import torch

    from tremor_networks import NetworkSettings
    from tremor_networks.architectures import build_network

    torch.manual_seed(0)
    model = build_network(NetworkSettings("seq_cnn_lstm1"), input_samples, n_inputs, horizon)
    return model.eval()


def features_only(model):
    """``model`` (a ``ForecastNet``) without its final Dense layer: what every Dense format
    still runs."""
    import torch

    class Features(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.model = model

        def forward(self, x):
            return self.model.features(x)

    return Features().eval()


def inexact_runners(model, input_samples: int, n_inputs: int) -> dict:
    """ONNX Runtime (all optimisations) with each inexact weight format it runs, and the
    compiled engine's reduced formats."""
    from tremor_networks.compiled import COMPILED_WEIGHTS, CompiledRunner
    from tremor_networks.inference import WEIGHT_FORMATS, batch_runner, weight_problems

    runners = {f"onnxruntime_all_{w}": batch_runner(model, input_samples, n_inputs, weights=w)
               for w in WEIGHT_FORMATS if w != "float32" and not weight_problems("onnxruntime", w)}
    runners.update({f"compiled_{w}": CompiledRunner(model, input_samples, n_inputs, weights=w)
                    for w in COMPILED_WEIGHTS if w != "float32"})
    return runners


def stream_calls(model, input_samples: int, n_inputs: int) -> dict:
    """A call per compiled weight format that feeds the runner the next window of a stream
    (a random signal, the window moved on by one sample per call, back to its start after
    1000 calls) and runs it: the 1 kHz use, where the engine reuses earlier calls' rows."""
    from tremor_networks.compiled import COMPILED_WEIGHTS, CompiledRunner

    signal = np.random.default_rng(1).random((input_samples + 1000, n_inputs)).astype(np.float32)
    calls = {}
    for w, fuse in [(w, True) for w in COMPILED_WEIGHTS] + [("float32", False)]:
        runner = CompiledRunner(model, input_samples, n_inputs, weights=w, fuse=fuse)
        position = [0]

        def call(runner=runner, position=position):
            k = position[0] = (position[0] + 1) % 1000
            runner.input[0] = signal[k:k + input_samples]
            return runner.run()

        name = "compiled_stream" if w == "float32" else f"compiled_{w}_stream"
        calls[name if fuse else f"{name}_unfused"] = call
    return calls


def engine_paths(model, input_samples: int, n_inputs: int, calls: int, formats: bool = False) -> dict:
    """Every latency path on ``model`` for one random batch-1 input, one thread, and each
    engine's largest difference from the eager forecast; ``formats``: also each inexact
    weight format and the network without its final Dense layer."""
    import torch

    from tremor_networks.compiled import CompiledRunner
    from tremor_networks.inference import OnnxRuntimeRunner, TorchScriptRunner

    x = torch.rand(1, input_samples, n_inputs)
    torch.set_num_threads(1)
    with torch.no_grad():
        paths = {"eager": stats(timings(lambda: model(x), calls))}
        reference = model(x).numpy()
    runners = {"torchscript": TorchScriptRunner(model, input_samples, n_inputs),
               "onnxruntime_disable": OnnxRuntimeRunner(model, input_samples, n_inputs, optimisation="disable"),
               "onnxruntime_all": OnnxRuntimeRunner(model, input_samples, n_inputs, optimisation="all"),
               "compiled": CompiledRunner(model, input_samples, n_inputs),
               "compiled_unfused": CompiledRunner(model, input_samples, n_inputs, fuse=False)}
    if formats:
        runners.update(inexact_runners(model, input_samples, n_inputs))
    else:
        runners["onnxruntime_all_int8"] = OnnxRuntimeRunner(model, input_samples, n_inputs, weights="int8")
    errors = {}
    for name, runner in runners.items():
        runner.input[:] = x.numpy()
        errors[name] = float(np.abs(runner.run() - reference).max())
    calls_by_path = {name: runner.run for name, runner in runners.items()}
    if formats:
        features = OnnxRuntimeRunner(features_only(model), input_samples, n_inputs)
        features.input[:] = x.numpy()
        calls_by_path["onnxruntime_all_features"] = features.run
        calls_by_path.update(stream_calls(model, input_samples, n_inputs))
    paths.update({name: stats(t) for name, t in interleaved_timings(calls_by_path, calls).items()})
    return {"paths": paths, "max_abs_difference": errors, "output_range": float(np.ptp(reference))}


def bench_1khz(calls: int, checkpoint: str | None = None) -> dict:
    if checkpoint is None:
        return engine_paths(network(1000, 3, 100), 1000, 3, calls, formats=True)
    from tremor_networks.checkpoint import load_checkpoint

    ckpt = load_checkpoint(checkpoint)
    return engine_paths(ckpt.build_model(), ckpt.input_samples, len(ckpt.inputs), calls, formats=True)


def format_accuracy(checkpoint: str, record: str, stride: int) -> dict:
    """Each weight format's forecast of ``checkpoint`` on ``record``'s test windows (every
    ``stride``-th, batch 1 as in use), by ONNX Runtime and (``compiled_<format>``) by the
    compiled engine: RMSE against the truth (scaled units, as the network's test metrics)
    and the RMS difference from the exact (ONNX Runtime float32) forecast."""
    from tremor_networks.checkpoint import load_checkpoint
    from tremor_networks.compiled import COMPILED_WEIGHTS
    from tremor_networks.evaluation import checkpoint_windows
    from tremor_networks.inference import WEIGHT_FORMATS, batch_runner, weight_problems

    ckpt = load_checkpoint(checkpoint)
    model = ckpt.build_model()
    inputs, targets = checkpoint_windows(ckpt, Path(record), "test")
    inputs, truth = inputs[::stride], np.asarray(targets[::stride], dtype=np.float64)
    forecasts = {}
    paths = [("onnxruntime", w) for w in WEIGHT_FORMATS if not weight_problems("onnxruntime", w)]
    for engine, weights in paths + [("compiled", w) for w in COMPILED_WEIGHTS]:
        runner = batch_runner(model, ckpt.input_samples, len(ckpt.inputs), engine=engine, weights=weights)
        out = np.empty_like(truth)
        for row, window in enumerate(inputs):
            runner.input[0] = window
            out[row] = runner.run()[0]
        forecasts[weights if engine == "onnxruntime" else f"compiled_{weights}"] = out
    exact = forecasts["float32"]
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))   # noqa: E731
    return {"windows": int(truth.shape[0]), "truth_rms": rms(truth - truth.mean()),
            "formats": {w: {"rmse": rms(f - truth), "rms_difference_from_exact": rms(f - exact)}
                        for w, f in forecasts.items()}}


def bench_loop(calls: int) -> dict:
    from predictor_fmu.predictor import TremorHistory
    from tremor_networks import NetworkSettings
    from tremor_networks.checkpoint import Checkpoint
    from tremor_networks.forecaster import NetworkForecast
    from tremor_networks.inference import ENGINES

    model = network(200, 1, 20)
    result = engine_paths(model, 200, 1, calls)
    scaler = {"low": {"tau_fe": -0.3}, "high": {"tau_fe": 0.3}}
    checkpoint = Checkpoint(NetworkSettings("seq_cnn_lstm1"), 200, 20, 200.0, ("tau_fe",), ("tau_fe",), scaler,
                            model.state_dict())
    history = TremorHistory(400, 2)
    for k in range(400):
        history.push([0.0, 0.2 * np.sin(2 * np.pi * 5.0 * 0.005 * k)])
    result["startup_s"] = {}
    for engine in ENGINES:
        started = time.perf_counter()
        backend = NetworkForecast(checkpoint, sample_time=0.005, horizon=20, engine=engine)
        result["startup_s"][engine] = time.perf_counter() - started
        result["paths"][f"forecast_{engine}"] = stats(timings(lambda: backend.forecast(history), calls))
    return result


def tiny_dataset(seconds: float):
    from tremor_data import PreprocessSettings, preprocess
    from tremor_data.dataset import TremorDataset
    from tremor_data.synthetic import default_subject, synthesize

    record, _ = synthesize(replace(default_subject("S1"), duration_s=seconds))
    return TremorDataset(preprocess(record, PreprocessSettings(rate_hz=1000.0)))


def bench_training(batches: int, repeats: int) -> dict:
    import torch

    from tremor_networks.losses import total_loss
    from tremor_networks.training import gather_batch

    torch.set_num_threads(1)
    dataset = tiny_dataset(12.0)
    train = dataset.split("train")
    model = network(1000, 3, 100).train()
    optimiser = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)

    def step(x, y):
        loss, _ = total_loss(model(x), y)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()

    order = np.random.default_rng(0).permutation(len(train))
    device = torch.device("cpu")

    def run_gather() -> float:
        t0 = time.perf_counter()
        for b in range(batches):
            step(*gather_batch(train.inputs, train.targets, order[b * 64:(b + 1) * 64], device))
        return batches * 64 / (time.perf_counter() - t0)

    loader = torch.utils.data.DataLoader(dataset.torch_dataset("train"), batch_size=64, shuffle=True,
                                         generator=torch.Generator().manual_seed(0))

    def run_loader() -> float:
        t0 = time.perf_counter()
        for b, (x, y) in enumerate(loader):
            step(x, y[..., 0])
            if b + 1 == batches:
                break
        return batches * 64 / (time.perf_counter() - t0)

    step(*gather_batch(train.inputs, train.targets, order[:64], device))   # warm-up
    # interleaved repeats, median of each: the cores are shared, so one pass can be unlucky
    runs = [(run_loader(), run_gather()) for _ in range(repeats)]
    baseline, optimised = (float(np.median(r)) for r in zip(*runs))
    return {"baseline_windows_per_s_per_core": baseline, "optimised_windows_per_s_per_core": optimised,
            "batches": batches, "repeats": repeats, "train_windows_available": len(train)}


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--calls", type=int, default=2000, help="timed calls per latency path (default 2000)")
    parser.add_argument("--batches", type=int, default=12, help="timed training batches of 64 (default 12)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved training passes per path (default 3)")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="what to run (default all)")
    parser.add_argument("--checkpoint", help="1khz: a trained 1 kHz network (its weights, and the formats' accuracy)")
    parser.add_argument("--record", help="with --checkpoint: the record whose test windows score the formats")
    parser.add_argument("--accuracy-stride", type=int, default=10, help="every N-th test window (default 10)")
    args = parser.parse_args(argv)
    if bool(args.checkpoint) != bool(args.record):
        parser.error("--checkpoint and --record go together")
    import onnxruntime
    import torch

    print(f"torch {torch.__version__}, onnxruntime {onnxruntime.__version__}; every path on one thread; "
          f"ratios: speed-up over eager torch (no_grad) and over the exact fast path (ONNX Runtime, float32)")
    results = {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__}

    def table(title: str, result: dict, goal_us: float, labels: dict) -> None:
        paths, base = result["paths"], result["paths"]["eager"]["median_us"]
        exact = paths["onnxruntime_all"]["median_us"]
        print(title)
        for key, label in labels.items():
            if key not in paths:
                continue
            s = paths[key]
            error = result["max_abs_difference"].get(key)
            print(f"  {label:<46} median {s['median_us']:8.1f} us   p99 {s['p99_us']:8.1f} us   "
                  f"x{base / s['median_us']:5.2f}  x{exact / s['median_us']:5.2f} exact"
                  + (f"   max |diff| {error:.1e}" if error is not None else ""))
        every = [k for k in labels if k != "onnxruntime_all_features"]
        for kind, keys in (("any path", every), ("exact", EXACT_PATHS),
                           ("the same window each call", [k for k in every if "_stream" not in k]),
                           ("exact, the same window each call", [k for k in EXACT_PATHS if "_stream" not in k])):
            best = min((k for k in keys if k in paths), key=lambda k: paths[k]["median_us"])
            verdict = "met" if paths[best]["median_us"] <= goal_us else "NOT met"
            print(f"  goal <= {goal_us:g} us, {kind}: {verdict} (fastest: {labels[best]})")

    network_paths = {"eager": "baseline: eager torch, no_grad",
                     "torchscript": "TorchScript, frozen, one thread",
                     "onnxruntime_disable": "ONNX Runtime, no graph optimisation",
                     "onnxruntime_all": "ONNX Runtime, ORT_ENABLE_ALL (fused), exact",
                     "onnxruntime_all_int8": "ONNX Runtime, fused, int8 Dense weights",
                     "onnxruntime_all_rank32": "ONNX Runtime, fused, Dense by SVD rank 32",
                     "onnxruntime_all_rank16": "ONNX Runtime, fused, Dense by SVD rank 16",
                     "onnxruntime_all_rank8": "ONNX Runtime, fused, Dense by SVD rank 8",
                     "onnxruntime_all_features": "ONNX Runtime, without the final Dense (floor)",
                     "compiled": "compiled kernel, float32 (exact)",
                     "compiled_unfused": "compiled, float32, LSTM and Dense apart (old)",
                     "compiled_float16": "compiled kernel, float16 Dense weights",
                     "compiled_int8": "compiled kernel, int8 Dense weights (per row)",
                     "compiled_stream": "compiled, float32, on a stream (reuse)",
                     "compiled_stream_unfused": "compiled, float32, stream, LSTM and Dense apart",
                     "compiled_float16_stream": "compiled, float16, on a stream (reuse)",
                     "compiled_int8_stream": "compiled, int8, on a stream (reuse)"}
    if "1khz" in args.parts:
        one_khz = results["seq_cnn_lstm1_1khz"] = bench_1khz(args.calls, args.checkpoint)
        weights = f"weights of {args.checkpoint}" if args.checkpoint else "random weights"
        table(f"Seq CNN-LSTM 1, 1 kHz (1000 x 3 -> 100), batch 1, {weights}", one_khz, GOAL_1KHZ_US, network_paths)
        if args.checkpoint:
            accuracy = results["format_accuracy"] = format_accuracy(args.checkpoint, args.record,
                                                                    args.accuracy_stride)
            print(f"  accuracy on {accuracy['windows']} test windows of {args.record} (scaled units; the truth's "
                  f"RMS about its mean {accuracy['truth_rms']:.4f}):")
            for w, a in accuracy["formats"].items():
                print(f"    {w:<17} RMSE {a['rmse']:.5f}   RMS difference from the exact forecast "
                      f"{a['rms_difference_from_exact']:.2e}")
    if "loop" in args.parts:
        loop = results["in_loop_200hz"] = bench_loop(args.calls)
        table("In-loop Seq CNN-LSTM 1, 200 Hz (200 x 1 -> 20), batch 1", loop, GOAL_LOOP_US,
              {**network_paths, "forecast_torchscript": "NetworkForecast.forecast, torchscript",
               "forecast_onnxruntime": "NetworkForecast.forecast, onnxruntime",
               "forecast_compiled": "NetworkForecast.forecast, compiled"})
        print("  start-up of NetworkForecast: " + ", ".join(f"{k} {v:.2f} s" for k, v in loop["startup_s"].items()))
    if "training" in args.parts:
        results["training"] = training_table(bench_training(args.batches, args.repeats))
    write_json(args.json, results)
    return 0


def training_table(training: dict) -> dict:
    print(f"Training Seq CNN-LSTM 1, 1 kHz, batch 64, one thread ({training['batches']} batches, median of "
          f"{training['repeats']} passes)")
    print(f"  baseline: DataLoader over torch_dataset     {training['baseline_windows_per_s_per_core']:8.1f} "
          f"windows/s/core")
    ratio = training["optimised_windows_per_s_per_core"] / training["baseline_windows_per_s_per_core"]
    print(f"  optimised: gather_batch from window views   {training['optimised_windows_per_s_per_core']:8.1f} "
          f"windows/s/core   x{ratio:.2f}")
    return training


if __name__ == "__main__":
    sys.exit(main())
