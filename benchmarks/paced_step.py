"""Why a paced step costs more than an unpaced one: the same loop's step time unpaced (steps
back to back), paced by the master's ``Pacer`` (sleep to 1 ms before the deadline, then
spin; also with the thread pinned to one CPU, so that no wake-up moves it to the other, and
under SCHED_FIFO), paced spinning through the whole period (``wait = "spin"``; also under
SCHED_FIFO), and with a fixed idle gap after every step, waited by spinning or by sleeping
(0.5 to 4 ms).

If the step grew only when the master sleeps, the cause would be the sleep (the CPU's
frequency or the scheduler after a wake-up, the timer); if it grows with the gap whether
the master spins or sleeps, it is what the rest of the machine does to the caches the step
needs while the master waits (its working set: four FMUs' interpreter state, numpy, DAQP,
Exudyn, the network, beyond this CPU's L2 and shared in L3 with the other core). The garbage
collector is frozen after set-up in every mode, as a paced run does.

Modes take turns, ``--chunk`` steps each, so that the machine's load hits them alike.
Reported: the step's median and p99 (ms), each median against the unpaced one.

    python benchmarks/paced_step.py [--scenario posture_tremor_mpc_network] [--rounds 6]
                                    [--chunk 100] [--json out.json]
"""
from __future__ import annotations

import gc
import os
import sys
import time

import numpy as np

from benchmark_cli import benchmark_parser, write_json

GAPS = (0.0005, 0.001, 0.002, 0.004)   # s


def wait(seconds: float, how: str) -> None:
    if how == "sleep":
        time.sleep(seconds)
        return
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def fifo(wanted: bool):
    """Run under SCHED_FIFO (priority 10) when ``wanted`` and allowed: the saved (policy,
    parameters) to restore, else None (the mode then runs at the normal priority, which
    ``main`` says)."""
    if not wanted:
        return None
    saved = (os.sched_getscheduler(0), os.sched_getparam(0))
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except (PermissionError, OSError):
        return None
    return saved


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--scenario", default="posture_tremor_mpc_network", help="shipped scenario to step")
    parser.add_argument("--rounds", type=int, default=6, help="turns of every mode (default 6)")
    parser.add_argument("--chunk", type=int, default=100, help="steps per mode and turn (default 100)")
    args = parser.parse_args(argv)

    from orchestrator.master import CoSimulation
    from orchestrator.pacing import Pacer, RealtimeOptions
    from tremorsim.run import load_scenario

    sim = CoSimulation(load_scenario(args.scenario, {}))
    h = sim.h
    pinned = "paced (Pacer), the thread pinned to one CPU"
    fifo_spin = "paced (Pacer, wait = spin), SCHED_FIFO"
    fifo_sleep = "paced (Pacer), SCHED_FIFO"
    modes = ["unpaced", "paced (Pacer: sleep, then spin the last 1 ms)", pinned, fifo_sleep,
             "paced (Pacer, wait = spin: the whole period)", fifo_spin,
             *(f"gap {g * 1e3:g} ms, {how}" for g in GAPS for how in ("spin", "sleep"))]
    cpus, fifo_refused = os.sched_getaffinity(0), False
    times = {mode: [] for mode in modes}
    load_before = os.getloadavg()
    try:
        for _ in range(50):   # warm
            sim.make_step()
        gc.freeze()
        for _ in range(args.rounds):
            for mode in modes:
                pacer = Pacer(h, RealtimeOptions(wait="spin" if "spin" in mode else "sleep")) \
                    if mode.startswith("paced") else None
                if mode == pinned:   # as RealtimeOptions(pin_cpu=...) does, without its gc.freeze
                    os.sched_setaffinity(0, {min(cpus)})
                policy = fifo(mode in (fifo_spin, fifo_sleep))
                fifo_refused |= policy is None and mode in (fifo_spin, fifo_sleep)
                if pacer is not None:
                    pacer.start()
                for _ in range(args.chunk):
                    start = time.perf_counter()
                    sim.make_step()
                    end = time.perf_counter()
                    times[mode].append(end - start)
                    if pacer is not None:
                        pacer.finish_step(start)
                    elif mode.startswith("gap"):
                        gap, how = mode[4:].split(" ms, ")
                        wait(float(gap) * 1e-3, how)
                os.sched_setaffinity(0, cpus)
                if policy is not None:
                    os.sched_setscheduler(0, *policy)
    finally:
        gc.unfreeze()
        sim.close()
    load = os.getloadavg()
    base = float(np.median(times["unpaced"]))
    print(f"{args.scenario}: step time per mode, {args.rounds} x {args.chunk} steps each; load average "
          f"(1 min) {load_before[0]:.1f} before, {load[0]:.1f} after, {os.cpu_count()} CPUs\n")
    print(f"{'mode':<48} {'p50 ms':>8} {'p99 ms':>8} {'p50 / unpaced':>14}")
    results = {"scenario": args.scenario, "load_average_before": load_before, "load_average": load, "modes": {}}
    for mode, values in times.items():
        v = np.asarray(values) * 1e3
        row = {"p50_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99)),
               "p50_over_unpaced": float(np.median(values) / base)}
        results["modes"][mode] = row
        print(f"{mode:<48} {row['p50_ms']:>8.3f} {row['p99_ms']:>8.3f} {row['p50_over_unpaced']:>14.2f}")
    if fifo_refused:
        print("\nSCHED_FIFO was refused here: its modes ran at the normal priority")
    results["sched_fifo_refused"] = fifo_refused
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
