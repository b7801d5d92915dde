"""Controller cost per 5 ms step on the recorded QP instances: PIQP-direct, DAQP (condensed,
with the numpy and the compiled kernels), OSQP and Clarabel (through cvxpy) against cvxpy+PIQP,
each with its largest error on the first command against the recorded PIQP solutions; and,
on the same states with the default split nominal wrist, the DAQP step in separate parts
beside the fused one (linearisation and condensing in one compiled call, the default), the
fused one's error taken against the step in parts; and the same two with the actuator's lag
and dead time in the prediction model (``actuator_model = "lag"``, the direct drive's 50 Hz and
1 ms: four more states per stage, in the condensing a Toeplitz map), beside PIQP-direct with it
(the augmented sparse form), their errors taken against the lag's step in parts.

A controller step is ``MpcCore.make_step``: successive linearisation, discretisation,
QP update and solve, fallback bookkeeping and clipping. All paths run the same recorded
instances (tests/data/controller/qp_instances.npz: tracking, range-of-motion, torque-limit
and fast-with-tremor scenarios), one controller per scenario, the paths taking turns round
by round so that a change in the machine's load hits them alike. Reported: median and p99
in microseconds, each median as a ratio to the cvxpy+PIQP baseline measured in the same run,
plus the parts of the steps and the FMU's doStep. Goal: step median
<= 100 us, p99 <= 300 us.

    python benchmarks/controller_step.py [--rounds 5] [--json out.json]
"""
from __future__ import annotations

import json
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

ROOT = Path(__file__).resolve().parent.parent
INSTANCES = ROOT / "tests" / "data" / "controller" / "qp_instances.npz"
GOAL_MEDIAN_US, GOAL_P99_US = 100.0, 300.0
SPLIT = {"nominal_wrist_kinematics": "split"}
LAG = {"actuator_model": "lag", "actuator_bandwidth": 50.0, "actuator_dead_time": 0.001}
# path -> (label, settings, fuse_step): the baseline first
PATHS = {"cvxpy": ("cvxpy+PIQP (baseline)", {"solver": "cvxpy"}, True),
         "piqp": ("PIQP-direct", {"solver": "piqp"}, True),
         "daqp-numpy": ("DAQP condensed, numpy", {"solver": "daqp", "kernels": "numpy"}, True),
         "daqp": ("DAQP condensed, compiled", {"solver": "daqp", "kernels": "c"}, True),
         "osqp": ("cvxpy+OSQP", {"solver": "cvxpy", "cvxpy_solver": "OSQP"}, True),
         "clarabel": ("cvxpy+Clarabel", {"solver": "cvxpy", "cvxpy_solver": "CLARABEL"}, True),
         "daqp-split-parts": ("split, DAQP compiled, in parts", {"solver": "daqp", "kernels": "c", **SPLIT}, False),
         "daqp-split": ("split, DAQP compiled, fused (default)", {"solver": "daqp", "kernels": "c", **SPLIT}, True),
         "piqp-lag": ("split, PIQP-direct, actuator lag", {"solver": "piqp", **SPLIT, **LAG}, True),
         "daqp-split-lag-parts": ("split, DAQP compiled, in parts, lag", {"solver": "daqp", "kernels": "c", **SPLIT,
                                                                          **LAG}, False),
         "daqp-split-lag": ("split, DAQP compiled, fused, lag", {"solver": "daqp", "kernels": "c", **SPLIT, **LAG},
                            True)}
# the split paths' u0 error is taken against the split step in parts, the lag's against the
# lag's in parts, the others' against the recorded (serial) PIQP solutions
SPLIT_REFERENCE = "daqp-split-parts"
LAG_REFERENCE = "daqp-split-lag-parts"


def load_instances():
    with np.load(INSTANCES) as archive:  # an NpzFile re-reads its zip on every access
        data = {name: archive[name] for name in archive.files}
    overrides = [json.loads(str(text)) for text in data["scenario_settings"]]
    return data, overrides


def controllers_for(path, overrides):
    from controller_fmu import ControllerSettings, MpcCore

    _, settings, fuse = PATHS[path]
    # a generous budget: the benchmark measures every solve, it must not fall back
    return [MpcCore(ControllerSettings(**{**o, **settings}, time_budget=10.0), fuse_step=fuse) for o in overrides]


def bench_pass(controllers, data, total, qp, u0=None):
    """One pass over the instances: wall time of make_step, and of its QP part (update +
    solve), appended to ``total`` and ``qp``; the first commands to ``u0`` if given."""
    for i, scenario in enumerate(data["scenario"]):
        controller = controllers[scenario]
        controller.command.last = data["u_last"][i].copy()
        controller.actuator_torque = data["u_last"][i].copy()   # with a lag: at rest at the last command
        x0, reference, tremor = data["x0"][i], data["reference"][i], data["tremor"][i]
        t0 = time.perf_counter()
        step = controller.make_step(0.0, x0, reference, tremor)
        total.append(time.perf_counter() - t0)
        qp.append(step.solve_time)
        if u0 is not None:
            u0.append(step.u)
        if step.fallback_active:
            raise RuntimeError(f"instance {i} fell back ({step.status.name}) on "
                               f"{controller.settings.solver}")


def bench_steps(solvers, data, overrides, rounds):
    """{path: (step times, QP times, first commands of the warm-up pass)}, the paths taking
    turns, after that warm-up pass."""
    controllers = {solver: controllers_for(solver, overrides) for solver in solvers}
    times = {solver: ([], []) for solver in solvers}
    commands = {solver: [] for solver in solvers}
    for solver in solvers:
        bench_pass(controllers[solver], data, [], [], commands[solver])
    for _ in range(rounds):
        for solver in solvers:
            bench_pass(controllers[solver], data, *times[solver])
    return {solver: (np.array(total), np.array(qp), np.array(commands[solver]))
            for solver, (total, qp) in times.items()}


def bench_linearisation(data, overrides, rounds):
    controller = controllers_for("daqp", overrides[:1])[0]
    s = controller.settings
    times = []
    for _ in range(rounds):
        for i in range(len(data["x0"])):
            t0 = time.perf_counter()
            controller.model.discretize(data["x0"][i], data["u_last"][i], s.sample_time, s.discretisation)
            times.append(time.perf_counter() - t0)
    return np.array(times)


def bench_fmu(data, rounds, case):
    """The MPCController FMU's doStep (default settings, split nominal wrist included, but the
    case's) on the instances of the default-weight scenarios, with the inputs set before each
    call (not timed)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    from controller_fmu.mpccontroller_fmu import REFERENCE_INPUTS, STATE_INPUTS, TREMOR_INPUTS
    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import default_fmu_dir, fmu_spec

    path = build_fmu(fmu_spec("MPCController"), default_fmu_dir()).path
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    slave.setReal([vr["time_budget"]], [10.0])
    for name, value in PATHS[case][1].items():
        slave.setString([vr[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    names = [*STATE_INPUTS, *(n for row in REFERENCE_INPUTS for n in row),
             *(n for row in TREMOR_INPUTS for n in row)]
    in_vr = [vr[n] for n in names]
    # the instances of the scenarios with default weights and limits; the FMU runs its default
    # nominal model (the split wrist), the instances were recorded on the serial one
    plain = {"nominal_wrist_kinematics"}
    default_scenarios = [i for i, s in enumerate(data["scenario"])
                         if set(json.loads(str(data["scenario_settings"][s]))) <= plain]
    times, k = [], 0
    for _ in range(rounds):
        for i in default_scenarios:
            values = [*data["x0"][i], *data["reference"][i].ravel(), *data["tremor"][i].ravel()]
            slave.setReal(in_vr, [float(v) for v in values])
            t0 = time.perf_counter()
            slave.doStep(currentCommunicationPoint=k * 0.005, communicationStepSize=0.005)
            times.append(time.perf_counter() - t0)
            k += 1
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return np.array(times)


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--rounds", type=int, default=5, help="passes over the instances (default 5)")
    args = parser.parse_args(argv)

    data, overrides = load_instances()
    steps = bench_steps(list(PATHS), data, overrides, args.rounds)
    rows = []  # (printed label, JSON key, times)
    for path, (name, _, _) in PATHS.items():
        rows += [(f"{name} step", f"{name} step", steps[path][0]),
                 ("  of which QP update+solve", f"{name} QP update+solve", steps[path][1])]
    rows.append(("linearise + discretise", "linearise + discretise",
                 bench_linearisation(data, overrides, args.rounds)))
    for path in ("piqp", "daqp-numpy", "daqp"):
        name = f"FMU doStep ({PATHS[path][0]})"
        rows.append((name, name, bench_fmu(data, args.rounds, path)))
    # accuracy: the first command against the recorded PIQP solutions (PIQP-direct at
    # eps_rel 1e-11, tests/unit/test_controller_mpc.py)
    def reference(path):
        return steps[LAG_REFERENCE][2] if "lag" in path else steps[SPLIT_REFERENCE][2] if "split" in path else data["u0"]

    errors = {path: float(np.abs(steps[path][2] - reference(path)).max()) for path in PATHS}
    base_median = np.median(steps["cvxpy"][0])
    print(f"controller cost per step, {len(data['x0'])} recorded instances x {args.rounds} rounds\n")
    print(f"{'case':<42} {'median us':>10} {'p99 us':>9} {'median / baseline':>18}")
    results = {}
    for label, key, times in rows:
        med, p99 = np.median(times) * 1e6, np.percentile(times, 99) * 1e6
        results[key] = {"median_us": med, "p99_us": p99, "ratio_to_baseline": med / (base_median * 1e6)}
        print(f"{label:<42} {med:>10.1f} {p99:>9.1f} {med / (base_median * 1e6):>18.3f}")
    print("\nlargest |u0 - recorded PIQP u0| over the instances (N*m; the split rows: against the split step in parts, "
          "the lag's against the lag's in parts):")
    for path, (name, _, _) in PATHS.items():
        print(f"  {name:<40} {errors[path]:.1e}")
        results[f"{name} step"]["u0_error_max"] = errors[path]
    print()
    goals = {}
    for solver in ("piqp", "daqp-numpy", "daqp", "daqp-split-parts", "daqp-split", "daqp-split-lag"):
        med, p99 = np.median(steps[solver][0]) * 1e6, np.percentile(steps[solver][0], 99) * 1e6
        goals[solver] = bool(med <= GOAL_MEDIAN_US and p99 <= GOAL_P99_US)
        print(f"{PATHS[solver][0]} is {base_median * 1e6 / med:.1f}x faster than cvxpy+PIQP (median); goal "
              f"median <= {GOAL_MEDIAN_US:g} us and p99 <= {GOAL_P99_US:g} us: "
              f"{'met' if goals[solver] else 'NOT met'} ({med:.0f} us, {p99:.0f} us)")
    write_json(args.json, {"rounds": args.rounds, "results": results,
                           "goal_met": goals})
    return 0


if __name__ == "__main__":
    sys.exit(main())
