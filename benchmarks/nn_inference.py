"""Tremor-network speed: batch-1 inference latency on one core and training throughput.

1. Seq CNN-LSTM 1 at 1 kHz (1000 samples x 3 channels in, 100 out), batch 1: the baseline
   is plain eager torch as a user would call it (``torch.no_grad``, torch's default thread
   count); the optimised path is ``tremor_networks.inference`` (one thread,
   ``torch.inference_mode``, the traced and frozen graph).
2. The in-loop model (Seq CNN-LSTM 1 at 200 Hz, 200 samples of FE tremor torque in, 20
   out): the full ``NetworkForecast.forecast(history)`` step (scaling, network, unscaling),
   against the same eager baseline on the network alone.
3. Training throughput of Seq CNN-LSTM 1 at 1 kHz, batches of 64, one thread (windows per
   second per core): the training loop's batch gathering from the window views
   (``training.gather_batch``) against the baseline ``DataLoader`` over
   ``TremorDataset.torch_dataset`` (one window copied per item, then collated).

Every timing is a median and p99 over many calls after a warm-up; each ratio is the speed-up
over the baseline (> 1: faster) measured in this run on this machine. Goals (issue 7): <= 250 us at 1 kHz,
<= 100 us in the loop. ONNX Runtime is not installed here, so only torch paths are timed.
Weights are random (Keras initialisation): the cost does not depend on their values.

    python benchmarks/nn_inference.py [--calls 2000] [--batches 12] [--repeats 3] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, whatever is installed

GOAL_1KHZ_US = 250.0
GOAL_LOOP_US = 100.0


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


def stats(times: np.ndarray) -> dict:
    return {"median_us": float(np.median(times) * 1e6), "p99_us": float(np.percentile(times, 99) * 1e6)}


def network(input_samples: int, n_inputs: int, horizon: int):
    import torch

    from tremor_networks import NetworkSettings
    from tremor_networks.architectures import build_network

    torch.manual_seed(0)
    model = build_network(NetworkSettings("seq_cnn_lstm1"), input_samples, n_inputs, horizon)
    return model.eval()


def bench_1khz(calls: int, default_threads: int) -> dict:
    import torch

    from tremor_networks.inference import frozen_model

    model = network(1000, 3, 100)
    x = torch.rand(1, 1000, 3)
    torch.set_num_threads(default_threads)
    with torch.no_grad():
        baseline = timings(lambda: model(x), calls)
    torch.set_num_threads(1)
    with torch.inference_mode():
        eager_one = timings(lambda: model(x), calls)
        fast = frozen_model(model, 1000, 3)
        optimised = timings(lambda: fast(x), calls)
        error = float((fast(x) - model(x)).abs().max())
    return {"baseline": stats(baseline), "eager_one_thread": stats(eager_one), "optimised": stats(optimised),
            "max_abs_difference": error}


def bench_loop(calls: int, default_threads: int) -> dict:
    import torch

    from predictor_fmu.predictor import TremorHistory
    from tremor_networks import NetworkSettings
    from tremor_networks.checkpoint import Checkpoint
    from tremor_networks.forecaster import NetworkForecast

    model = network(200, 1, 20)
    scaler = {"low": {"tau_fe": -0.3}, "high": {"tau_fe": 0.3}}
    checkpoint = Checkpoint(NetworkSettings("seq_cnn_lstm1"), 200, 20, 200.0, ("tau_fe",), ("tau_fe",), scaler,
                            model.state_dict())
    history = TremorHistory(400, 2)
    for k in range(400):
        history.push([0.0, 0.2 * np.sin(2 * np.pi * 5.0 * 0.005 * k)])
    x = torch.rand(1, 200, 1)
    torch.set_num_threads(default_threads)
    with torch.no_grad():
        baseline = timings(lambda: model(x), calls)
    backend = NetworkForecast(checkpoint, sample_time=0.005, horizon=20)   # sets one thread
    optimised = timings(lambda: backend.forecast(history), calls)
    return {"baseline": stats(baseline), "optimised": stats(optimised)}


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
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--calls", type=int, default=2000, help="timed calls per latency path (default 2000)")
    parser.add_argument("--batches", type=int, default=12, help="timed training batches of 64 (default 12)")
    parser.add_argument("--repeats", type=int, default=3, help="interleaved training passes per path (default 3)")
    parser.add_argument("--json", help="also write the numbers to this JSON file")
    args = parser.parse_args(argv)
    import torch

    default_threads = torch.get_num_threads()
    print(f"torch {torch.__version__}, default {default_threads} thread(s); "
          f"baseline = eager torch, no_grad, default threads")
    one_khz = bench_1khz(args.calls, default_threads)
    loop = bench_loop(args.calls, default_threads)
    training = bench_training(args.batches, args.repeats)

    def line(label, s, base):
        return (f"  {label:<44} median {s['median_us']:8.1f} us   p99 {s['p99_us']:8.1f} us   "
                f"x{base['median_us'] / s['median_us']:.2f}")

    print("Seq CNN-LSTM 1, 1 kHz (1000 x 3 -> 100), batch 1")
    print(line("baseline: eager, default threads", one_khz["baseline"], one_khz["baseline"]))
    print(line("eager, one thread, inference_mode", one_khz["eager_one_thread"], one_khz["baseline"]))
    print(line("optimised: one thread, frozen TorchScript", one_khz["optimised"], one_khz["baseline"]))
    print(f"  goal <= {GOAL_1KHZ_US:g} us: {'met' if one_khz['optimised']['median_us'] <= GOAL_1KHZ_US else 'NOT met'}"
          f"; optimised - eager max |difference| {one_khz['max_abs_difference']:.1e}")
    print("In-loop Seq CNN-LSTM 1, 200 Hz (200 x 1 -> 20), batch 1")
    print(line("baseline: eager network, default threads", loop["baseline"], loop["baseline"]))
    print(line("optimised: NetworkForecast.forecast(history)", loop["optimised"], loop["baseline"]))
    print(f"  goal <= {GOAL_LOOP_US:g} us: {'met' if loop['optimised']['median_us'] <= GOAL_LOOP_US else 'NOT met'}")
    print(f"Training Seq CNN-LSTM 1, 1 kHz, batch 64, one thread ({training['batches']} batches, median of "
          f"{training['repeats']} passes)")
    print(f"  baseline: DataLoader over torch_dataset     {training['baseline_windows_per_s_per_core']:8.1f} "
          f"windows/s/core")
    ratio = training["optimised_windows_per_s_per_core"] / training["baseline_windows_per_s_per_core"]
    print(f"  optimised: gather_batch from window views   {training['optimised_windows_per_s_per_core']:8.1f} "
          f"windows/s/core   x{ratio:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"torch": torch.__version__, "default_threads": default_threads,
                                               "seq_cnn_lstm1_1khz": one_khz, "in_loop_200hz": loop,
                                               "training": training}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
