"""Master overhead per communication step with 5 trivial FMUs (gains in a chain).

Overhead = the master's wall time per step minus the FMUs' own doStep times (both recorded
every step; the per-step write of the recorder comes after and is shown as the mean step
of a run recorded to disk). Baseline in the same run: a plain Python loop calling the same cores (one
multiplication per FMU). Goal: overhead <= 30 us per step for 5 FMUs.

    python benchmarks/master_overhead.py [--steps 20000] [--json out.json]
"""
from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the test FMUs live in tests/, which is not installed

GOAL_US = 30.0
N_FMUS = 5


def scenario_text(gain_fmu: Path, steps: int) -> str:
    # record the Real outputs only: the gains' Integer/Boolean diagnostics would add a get call each
    lines = [f"name = \"five_gains\"\nstop_time = {steps * 0.005!r}\nrecord = [\"g*.y\"]\n"]
    for i in range(1, N_FMUS + 1):
        lines.append(f"[fmus.g{i}]\nfmu = \"{gain_fmu}\"\nparameters = {{ k = 0.9 }}\n")
    for i in range(1, N_FMUS):
        lines.append(f"[[connections]]\nfrom = \"g{i}.y\"\nto = \"g{i + 1}.u\"\n")
    return "\n".join(lines)


def plain_loop(steps: int) -> np.ndarray:
    """The same cores in a plain loop: y_i = k * y_(i-1), timed per step."""
    gains = [0.9] * N_FMUS
    times = np.empty(steps)
    value = 1.0
    for k in range(steps):
        t0 = time.perf_counter()
        u = value
        for g in gains:
            u = g * u
        times[k] = time.perf_counter() - t0
    return times


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--steps", type=int, default=20000, help="communication steps (default 20000)")
    args = parser.parse_args(argv)

    from orchestrator.master import CoSimulation
    from orchestrator.scenario import load_scenario
    from tests.cosim_test_fmus.build import build_test_fmu

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        gain = build_test_fmu("TestGain", tmp / "fmus")
        path = tmp / "five_gains.toml"
        path.write_text(scenario_text(gain, args.steps))
        scenario = load_scenario(path)
        with CoSimulation(scenario) as cosim:
            result = cosim.run(progress=False)
        with CoSimulation(scenario, tmp / "run") as cosim:  # the same, recorded to disk
            recorded = cosim.run(progress=False)
    columns = result.columns
    rows = result.rows[50:]  # skip warm-up steps
    step = rows[:, columns.index("master.step_time")]
    dosteps = rows[:, [columns.index(f"g{i}.dostep_time") for i in range(1, N_FMUS + 1)]].sum(axis=1)
    overhead = step - dosteps
    plain = plain_loop(args.steps)[50:]
    table = {"master step (total)": step, "FMUs' doStep (sum of 5)": dosteps,
             "master overhead": overhead, "plain loop, same cores": plain}
    print(f"{N_FMUS} trivial FMUs (TestGain chain), {args.steps} steps of 5 ms\n")
    print(f"{'per step':<28} {'median us':>10} {'p99 us':>9}")
    results = {}
    for name, values in table.items():
        med, p99 = np.median(values) * 1e6, np.percentile(values, 99) * 1e6
        results[name] = {"median_us": med, "p99_us": p99}
        print(f"{name:<28} {med:>10.1f} {p99:>9.1f}")
    mean_recorded = recorded.wall_time / recorded.steps_done * 1e6
    print(f"{'recorded to disk (mean)':<28} {mean_recorded:>10.1f}   (whole loop incl. the per-step journal write)")
    ratio = np.median(overhead) / np.median(plain)
    total_ratio = np.median(step) / np.median(plain)
    print(f"\nmaster overhead / plain loop: {ratio:.0f}x; master total / plain loop: {total_ratio:.0f}x")
    goal_met = np.median(overhead) * 1e6 <= GOAL_US
    print(f"goal: overhead median <= {GOAL_US:g} us for {N_FMUS} FMUs: {'met' if goal_met else 'NOT met'}")
    write_json(args.json, {"results": results, "overhead_over_plain": ratio,
                           "recorded_mean_step_us": mean_recorded,
                           "goal_met": goal_met})
    return 0


if __name__ == "__main__":
    sys.exit(main())
