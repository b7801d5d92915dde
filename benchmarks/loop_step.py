"""The whole loop's cost per 5 ms step under the master: MPC + network and MPC + BMFLC,
beside a baseline measured in the same run (the same master, plant and tremor source with
the PD controller and no predictor), and where the time goes (each FMU's doStep, the rest
is the master's own work: transfers, recording, the FMI call layers).

Each scenario runs in chunks of ``--chunk`` seconds, the scenarios taking turns chunk by
chunk so that a change in the machine's load hits them alike. Per step: wall time and the
master thread's CPU time (``time.thread_time``; less sensitive to the machine's other jobs,
which make the wall time wait). Goal: MPC + network <= 0.5 ms median and <= 1.5 ms p99 wall
per step on a quiet machine, MPC + BMFLC lower.

With ``--nn-weights float16,int8`` the network loop runs again with the predictor's large
Dense weights in those formats (``nn_weights``: faster, slightly less accurate; the shipped
scenario runs float32), as rows of their own.

With ``--c-plant`` the same loops run with the C plant (``WristPlantC``, the plant's C
counterpart, RK4 on the same equations) swapped in for the Exudyn plant, as rows of their own.
After set-up the garbage collector's view of the objects made so far is frozen, as a paced
run does (``orchestrator.pacing``; ``--no-gc-freeze`` leaves it as it is).

    python benchmarks/loop_step.py [--seconds 3] [--chunk 0.5] [--numpy-kernels] [--c-plant]
                                   [--nn-weights float16,int8] [--no-gc-freeze] [--json out.json]
"""
from __future__ import annotations

import gc
import os
import sys
import time

import numpy as np

from benchmark_cli import benchmark_parser, write_json

# label -> (scenario, overrides)
SCENARIOS = {
    "baseline: PD, no predictor": ("posture_tremor_pd", {}),
    "MPC + network": ("posture_tremor_mpc_network", {}),
    "MPC + BMFLC": ("posture_tremor_mpc_bmflc", {}),
}
# with --numpy-kernels: the same MPC loops on the controller's numpy kernels, beside
NUMPY_KERNELS = {
    "MPC + network, numpy kernels": ("posture_tremor_mpc_network", {"controller.kernels": "numpy"}),
    "MPC + BMFLC, numpy kernels": ("posture_tremor_mpc_bmflc", {"controller.kernels": "numpy"}),
}
# with --c-plant: the loops again with the C plant swapped in (label suffix)
C_PLANT = ", C plant"
GOAL_MEDIAN_MS, GOAL_P99_MS = 0.5, 1.5


def run_interleaved(seconds: float, chunk: float, scenarios: dict, freeze: bool = True):
    from orchestrator.master import CoSimulation
    from tremorsim.catalog import build_named_fmu
    from tremorsim.run import load_scenario

    def swaps(label):
        return {"plant": str(build_named_fmu("WristPlantC"))} if label.endswith(C_PLANT) else None

    sims = {label: CoSimulation(load_scenario(name, overrides, swaps(label)))
            for label, (name, overrides) in scenarios.items()}
    if freeze:
        gc.freeze()
    wall = {label: [] for label in sims}
    cpu = {label: [] for label in sims}
    others = {label: [] for label in sims}  # CPU time of every other thread of the process
    dostep = {label: [] for label in sims}
    h = next(iter(sims.values())).h
    steps_per_chunk = int(round(chunk / h))
    try:
        for _ in range(int(round(seconds / chunk))):
            for label, sim in sims.items():
                for _ in range(steps_per_chunk):
                    t0, c0, p0 = time.perf_counter(), time.thread_time(), time.process_time()
                    sim.make_step()
                    wall[label].append(time.perf_counter() - t0)
                    cpu[label].append(time.thread_time() - c0)
                    others[label].append(time.process_time() - p0 - cpu[label][-1])
                    dostep[label].append(list(sim.dostep_times))
    finally:
        if freeze:
            gc.unfreeze()
        orders = {label: list(sim.order) for label, sim in sims.items()}
        for sim in sims.values():
            sim.close()
    arrays = lambda d: {label: np.array(v) for label, v in d.items()}
    return arrays(wall), arrays(cpu), arrays(others), arrays(dostep), orders


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per scenario (default 3)")
    parser.add_argument("--chunk", type=float, default=0.5, help="seconds per turn (default 0.5)")
    parser.add_argument("--numpy-kernels", action="store_true",
                        help="also run the MPC loops with the controller's numpy kernels (kernels = numpy)")
    parser.add_argument("--c-plant", action="store_true",
                        help="also run every loop with the C plant (WristPlantC) swapped in for the Exudyn plant")
    parser.add_argument("--nn-weights", default="",
                        help="comma-separated weight formats (float16, int8, ...) of the predictor's network to "
                             "run the network loop with as well (nn_weights; default: none)")
    parser.add_argument("--no-gc-freeze", action="store_true",
                        help="leave the garbage collector's generations as they are after set-up")
    args = parser.parse_args(argv)

    scenarios = {**SCENARIOS, **(NUMPY_KERNELS if args.numpy_kernels else {})}
    scenarios.update({f"MPC + network, {w} weights": ("posture_tremor_mpc_network", {"predictor.nn_weights": w})
                      for w in filter(None, args.nn_weights.split(","))})
    if args.c_plant:
        scenarios.update({label + C_PLANT: loop for label, loop in scenarios.items()})
    load_before = os.getloadavg()
    wall, cpu, others, dostep, orders = run_interleaved(args.seconds, args.chunk, scenarios,
                                                        freeze=not args.no_gc_freeze)
    load = os.getloadavg()
    base = "baseline: PD, no predictor"
    print(f"whole-loop step under the master, {len(wall[base])} steps per scenario; load average "
          f"(1 min) {load_before[0]:.1f} before, {load[0]:.1f} after, on {os.cpu_count()} CPUs; garbage "
          f"collector {'as it was' if args.no_gc_freeze else 'frozen after set-up'}\n")
    print(f"{'loop':<38} {'wall p50 ms':>11} {'wall p99 ms':>11} {'CPU p50 ms':>10} {'CPU p99 ms':>10} "
          f"{'CPU p50 / baseline':>18}")
    results = {"load_average_before": load_before, "load_average": load, "cpus": os.cpu_count(),
               "gc_frozen": not args.no_gc_freeze, "steps": len(wall[base]), "loops": {}}
    base_cpu = np.median(cpu[base])
    for label in scenarios:
        w, c = wall[label] * 1e3, cpu[label] * 1e3
        row = {"wall_median_ms": float(np.median(w)), "wall_p99_ms": float(np.percentile(w, 99)),
               "cpu_median_ms": float(np.median(c)), "cpu_p99_ms": float(np.percentile(c, 99)),
               "cpu_ratio_to_baseline": float(np.median(cpu[label]) / base_cpu)}
        parts = {name: float(np.median(dostep[label][:, i]) * 1e3) for i, name in enumerate(orders[label])}
        row["dostep_median_ms"] = parts
        row["master_rest_median_ms"] = float(np.median(wall[label] - dostep[label].sum(axis=1)) * 1e3)
        row["other_threads_cpu_mean_ms"] = float(np.mean(others[label]) * 1e3)
        results["loops"][label] = row
        print(f"{label:<38} {row['wall_median_ms']:>11.3f} {row['wall_p99_ms']:>11.3f} {row['cpu_median_ms']:>10.3f} "
              f"{row['cpu_p99_ms']:>10.3f} {row['cpu_ratio_to_baseline']:>18.2f}")
    print("\nwhere the wall time goes (median ms per step): each FMU's doStep, and the master's rest "
          "(set/get calls through FMPy and PythonFMU, transfers, bookkeeping)")
    for label, row in results["loops"].items():
        parts = ", ".join(f"{name} {ms:.3f}" for name, ms in row["dostep_median_ms"].items())
        print(f"  {label}: {parts}; rest {row['master_rest_median_ms']:.3f}; CPU of the process's other "
              f"threads (thread pools spinning) {row['other_threads_cpu_mean_ms']:.3f} mean")
    for label in [label for label in results["loops"] if label.startswith(("MPC + network", "MPC + BMFLC"))
                  and "numpy" not in label]:
        row = results["loops"][label]
        met = row["wall_median_ms"] <= GOAL_MEDIAN_MS and row["wall_p99_ms"] <= GOAL_P99_MS
        print(f"{label}: goal median <= {GOAL_MEDIAN_MS} ms, p99 <= {GOAL_P99_MS} ms (wall, quiet machine): "
              f"{'met' if met else 'NOT met'} here")
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
