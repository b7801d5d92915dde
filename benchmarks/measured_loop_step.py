"""Whole-loop step time of the measured loop (Sensors, StateEstimator, Actuator added)
beside today's ideal-information loop, for the same comparison.

Both scenarios run under the master in memory (no recording to disk), alternated
``--repeats`` times so that a change of machine load hits both alike; reported: the median
master step and each FMU's median doStep (wall clock), the process's CPU time per step (on
a machine shared with other work the wall clock also counts the time the scheduler gives
to others; CPU time does not), and the ratios measured / ideal in the same run.

    python benchmarks/measured_loop_step.py [--scenario posture_tremor_mpc_bmflc] [--seconds 2] [--repeats 2]
"""
from __future__ import annotations

import sys
import time

import numpy as np

from benchmark_cli import benchmark_parser, write_json


def run_once(name: str, seconds: float) -> dict[str, np.ndarray]:
    from orchestrator.master import CoSimulation
    from tremorsim.run import load_scenario

    scenario = load_scenario(name, {"stop_time": seconds})
    with CoSimulation(scenario) as cosim:
        cpu = time.process_time()
        result = cosim.run(progress=False)
        cpu = (time.process_time() - cpu) / result.steps_done
    rows = result.rows[20:]   # skip warm-up steps
    times = {c: rows[:, i] for i, c in enumerate(result.columns) if c.endswith("dostep_time") or c == "master.step_time"}
    times["process CPU per step"] = np.array([cpu])
    return times


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--scenario", default="posture_tremor_mpc_bmflc", help="the ideal scenario (its measured_ twin is run too)")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per run (default 2)")
    parser.add_argument("--repeats", type=int, default=2, help="alternated runs of each (default 2)")
    args = parser.parse_args(argv)
    names = (args.scenario, f"measured_{args.scenario}")
    times: dict[str, dict[str, list]] = {n: {} for n in names}
    for _ in range(args.repeats):
        for name in names:
            for column, values in run_once(name, args.seconds).items():
                times[name].setdefault(column, []).append(values)
    medians = {n: {c: float(np.median(np.concatenate(v))) * 1e3 for c, v in cols.items()} for n, cols in times.items()}
    for name in names:
        print(f"{name}: per-step medians (ms)")
        for column, value in sorted(medians[name].items(), key=lambda kv: -kv[1]):
            print(f"  {column:<28} {value:8.3f}")
    for column in ("master.step_time", "process CPU per step"):
        ratio = medians[names[1]][column] / medians[names[0]][column]
        print(f"\nwhole loop, measured / ideal, {column}: {ratio:.2f}x (same run, same machine load)")
    write_json(args.json, {"scenario": args.scenario, "seconds": args.seconds, "repeats": args.repeats,
                           "median_ms_per_step": medians})
    return 0


if __name__ == "__main__":
    sys.exit(main())
