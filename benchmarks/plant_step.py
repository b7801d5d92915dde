"""Plant cost per 5 ms communication step: raw Exudyn, the Python core, the FMU under FMPy.

Reports median and p99 in microseconds and each as a ratio to the raw-Exudyn baseline
measured in the same run. Goal: FMU doStep median <= 50 us.

    python benchmarks/plant_step.py [--steps 4000] [--hand cad] [--exoskeleton] [--json out.json]

With --exoskeleton the plant carries the TAWE closed chain (implicit integration of the
index-3 loop); goal: FMU doStep median <= 300 us. The forearm-only FMU is then
measured in the same run too, its doStep interleaved with the TAWE's, and the TAWE doStep
is also reported as a ratio to it.

The split wrist (the default, generalized-alpha on its coupled angles) and the serial wrist
(RK4) are measured in the same run, taking turns in blocks: core make_step and FMU doStep
of each, and their ratio, and core make_step with the tremor ramped over each step
(``tremor_hold = "first_order"``, as the shipped scenarios run it). The raw-Exudyn baseline
is the serial wrist's RK4 loop.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

H = 0.005
GOAL_US = {False: 50.0, True: 300.0}  # without / with the exoskeleton
INPUTS = [f"tau_{c}_{a}" for c in ("exo", "tremor", "user") for a in ("rud", "fe")]
OUTPUTS = ["q_rud", "q_fe", "dq_rud", "dq_fe"]

def torques(steps: int) -> np.ndarray:
    """A held-then-changing torque profile that keeps the hand moving inside its range."""
    t = H * np.arange(steps)
    profile = np.zeros((steps, len(INPUTS)))
    profile[:, 0] = 0.15 + 0.3 * np.sin(2 * np.pi * 1.3 * t)
    profile[:, 1] = 0.4 + 0.5 * np.sin(2 * np.pi * 0.7 * t)
    profile[:, 2:4] = 0.1 * np.sin(2 * np.pi * 5.0 * t)[:, None]
    return profile

def bench_exudyn(settings, profile) -> np.ndarray:
    """Baseline: the same Exudyn model stepped directly (set load, SolveSteps)."""
    from plant_exudyn import WristPlantSimulator

    plant = WristPlantSimulator(settings)
    hd, n = plant._handles, plant.internal_steps(H)
    it = hd.solver.it
    it.numberOfSteps, it.initialStepSize, it.maxStepSize = n, H / n, H / n
    times = np.empty(len(profile))
    padding = [0.0] * (6 if settings.with_exoskeleton else 0)
    for k, row in enumerate(profile):
        t0 = time.perf_counter()
        hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", [row[0] + row[2], row[1] + row[3], *padding])
        it.startTime, it.endTime = k * H, (k + 1) * H
        hd.solver.SolveSteps(hd.mbs, hd.simulation_settings)
        times[k] = time.perf_counter() - t0
    return times

def bench_core(settings, profile) -> np.ndarray:
    """make_step per row; with ``tremor_hold = "first_order"`` the tremor ramps from each
    row's value to the next row's."""
    from plant_exudyn import WristPlantSimulator

    plant = WristPlantSimulator(settings)
    slopes = np.diff(profile[:, 2:4], axis=0, append=profile[-1:, 2:4]) / H
    ramped = settings.tremor_hold == "first_order"
    times = np.empty(len(profile))
    for k, row in enumerate(profile):
        t0 = time.perf_counter()
        if ramped:
            plant.make_step(plant.time + H, row[0:2], row[2:4], row[4:6], slopes[k])
        else:
            plant.make_step(plant.time + H, row[0:2], row[2:4], row[4:6])
        times[k] = time.perf_counter() - t0
    return times

def bench_fmu(fmu_path: Path, settings, profile) -> tuple[np.ndarray, np.ndarray]:
    """doStep alone, and one master step for this FMU (setReal, doStep, getReal)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setString([vr["hand_preset"]], [settings.hand_preset])
    slave.setBoolean([vr["with_exoskeleton"]], [settings.with_exoskeleton])
    slave.setString([vr["wrist_kinematics"]], [settings.wrist_kinematics])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    in_vr, out_vr = [vr[n] for n in INPUTS], [vr[n] for n in OUTPUTS]
    do_step, full = np.empty(len(profile)), np.empty(len(profile))
    for k, row in enumerate(profile):
        t0 = time.perf_counter()
        slave.setReal(in_vr, list(row))
        t1 = time.perf_counter()
        slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        t2 = time.perf_counter()
        slave.getReal(out_vr)
        t3 = time.perf_counter()
        do_step[k], full[k] = t2 - t1, t3 - t0
    slave.terminate()
    slave.freeInstance()
    return do_step, full

def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--steps", type=int, default=4000, help="5 ms steps per case (default 4000)")
    parser.add_argument("--hand", default="cad", help="hand preset (default cad)")
    parser.add_argument("--exoskeleton", action="store_true", help="with the TAWE closed chain")
    args = parser.parse_args(argv)

    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import default_fmu_dir, fmu_spec
    from plant_exudyn import PlantSettings

    fmu = build_fmu(fmu_spec("WristPlant"), default_fmu_dir()).path
    settings = PlantSettings(hand_preset=args.hand, with_exoskeleton=args.exoskeleton)
    serial = PlantSettings(hand_preset=args.hand, with_exoskeleton=args.exoskeleton, wrist_kinematics="serial")
    ramped = {kind: PlantSettings(hand_preset=args.hand, with_exoskeleton=args.exoskeleton, wrist_kinematics=kind,
                                  tremor_hold="first_order") for kind in ("split", "serial")}
    profile = torques(args.steps)
    warm = profile[:200]
    bench_exudyn(serial, warm), bench_core(settings, warm), bench_fmu(fmu, settings, warm)
    baseline = bench_exudyn(serial, profile)
    core = bench_core(settings, profile)
    # split against serial, taking turns in blocks so that both see the same machine load
    blocks = np.array_split(np.arange(len(profile)), 10)
    turns = [(bench_core(settings, profile[b]), bench_core(serial, profile[b]),
              bench_fmu(fmu, settings, profile[b])[0], bench_fmu(fmu, serial, profile[b])[0],
              bench_core(ramped["split"], profile[b]), bench_core(ramped["serial"], profile[b])) for b in blocks]
    kinematics_rows = [(f"{label} ({kind})", np.concatenate([t[i] for t in turns]))
                       for i, (label, kind) in enumerate([("core make_step", "split"), ("core make_step", "serial"),
                                                          ("FMU doStep", "split"), ("FMU doStep", "serial"),
                                                          ("core make_step", "split, first-order hold"),
                                                          ("core make_step", "serial, first-order hold")])]
    if args.exoskeleton:  # the forearm-only FMU in the same run, the two taking turns in blocks
        forearm = PlantSettings(hand_preset=args.hand)
        blocks = np.array_split(np.arange(len(profile)), 10)
        parts = [(bench_fmu(fmu, settings, profile[b]), bench_fmu(fmu, forearm, profile[b])[0]) for b in blocks]
        do_step = np.concatenate([tawe[0] for tawe, _ in parts])
        master_step = np.concatenate([tawe[1] for tawe, _ in parts])
        forearm_do_step = np.concatenate([f for _, f in parts])
    else:
        do_step, master_step = bench_fmu(fmu, settings, profile)
    rows = [("Exudyn SolveSteps (baseline)", baseline), ("core make_step", core),
            ("FMU doStep under FMPy", do_step), ("FMU setReal+doStep+getReal", master_step)]
    base_median = np.median(baseline)
    print(f"plant cost per {H * 1e3:g} ms step, hand '{args.hand}'"
          f"{', with the TAWE exoskeleton' if args.exoskeleton else ''}, {args.steps} steps, {fmu.name}\n")
    print(f"{'case':<30} {'median us':>10} {'p99 us':>9} {'median / baseline':>18}")
    results = {}
    for name, times in rows:
        med, p99 = np.median(times) * 1e6, np.percentile(times, 99) * 1e6
        results[name] = {"median_us": med, "p99_us": p99, "ratio_to_baseline": med / (base_median * 1e6)}
        print(f"{name:<30} {med:>10.1f} {p99:>9.1f} {med / (base_median * 1e6):>18.2f}")
    if args.exoskeleton:
        med, p99 = np.median(forearm_do_step) * 1e6, np.percentile(forearm_do_step, 99) * 1e6
        ratio = results["FMU doStep under FMPy"]["median_us"] / med
        results["forearm-only FMU doStep"] = {"median_us": med, "p99_us": p99, "tawe_ratio": ratio}
        print(f"{'forearm-only FMU doStep':<30} {med:>10.1f} {p99:>9.1f}   TAWE doStep / forearm-only: {ratio:.2f}")
    print("\nsplit against serial wrist, in the same run (blocks taking turns):")
    for name, times in kinematics_rows:
        med, p99 = np.median(times) * 1e6, np.percentile(times, 99) * 1e6
        results[name] = {"median_us": med, "p99_us": p99}
        print(f"{name:<47} {med:>10.1f} {p99:>9.1f}")
    for label in ("core make_step", "FMU doStep"):
        ratio = results[f"{label} (split)"]["median_us"] / results[f"{label} (serial)"]["median_us"]
        results[f"{label} split / serial"] = ratio
        print(f"{label + ' split / serial':<30} {ratio:>10.2f}")
    goal = GOAL_US[args.exoskeleton]
    goal_met = bool(results["FMU doStep under FMPy"]["median_us"] <= goal)
    print(f"\ngoal: FMU doStep median <= {goal:g} us: {'met' if goal_met else 'NOT met'}; "
          f"real-time factor of the plant step: {H / np.median(master_step):.0f}x")
    write_json(args.json, {"hand": args.hand, "exoskeleton": args.exoskeleton,
                           "steps": args.steps,
                           "results": results, "goal_met": goal_met})
    return 0

if __name__ == "__main__":
    sys.exit(main())
