"""BMFLC predictor cost per 5 ms step: the predictor core, the FMU under FMPy, and two
baselines solving the same fit from scratch each step (numpy lstsq of the ridge problem,
and the thesis's QP with cvxpy + PIQP).

Reports median and p99 in microseconds and each median as a ratio to the lstsq baseline
measured in the same run. Goal: predictor step median <= 50 us.

    python benchmarks/bmflc_step.py [--steps 4000] [--qp-steps 200] [--json out.json]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

H = 0.005
GOAL_US = 50.0
PREVIEW = [f"pred_tremor_{axis}[{k}]" for axis in ("rud", "fe") for k in range(1, 21)]


def tremor(steps: int) -> np.ndarray:
    from predictor_fmu.evaluation import signal_record

    return signal_record("parkinsonian", duration=steps * H).torque


def bench_core(samples, bmflc, history) -> np.ndarray:
    """The predictor core's make_step (history push + forecast), as the FMU calls it."""
    from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore

    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0, history_length=history), bmflc)
    times = np.empty(len(samples))
    clock = time.perf_counter
    for k, row in enumerate(samples):
        t0 = clock()
        core.make_step(k * H, row)
        times[k] = clock() - t0
    return times[bmflc.window:]  # steady state: after the warm-up of zero forecasts


def bench_lstsq(samples, bmflc) -> np.ndarray:
    """Baseline: build the regressor at the window's absolute times and solve the ridge
    problem ``[J; sqrt(S/U) I] phi = [tr; 0]`` with numpy lstsq, then forecast."""
    from predictor_fmu.bmflc import model_frequencies, regressor

    frequencies = model_frequencies(bmflc)
    m, stride = bmflc.fit_points, bmflc.stride
    ridge = np.sqrt(bmflc.reg / bmflc.weight) * np.eye(2 * bmflc.components)
    zeros = np.zeros((2 * bmflc.components, 2))
    times = np.empty(len(samples) - bmflc.window)
    clock = time.perf_counter
    for i, k in enumerate(range(bmflc.window, len(samples))):
        t0 = clock()
        lags = k - stride * np.arange(m - 1, -1, -1)
        J = regressor(H * lags, frequencies)
        phi = np.linalg.lstsq(np.vstack([J, ridge]), np.vstack([samples[lags], zeros]), rcond=None)[0]
        regressor(H * (k + np.arange(1, 21)), frequencies) @ phi
        times[i] = clock() - t0
    return times


def bench_qp(samples, bmflc, steps: int) -> np.ndarray:
    """Baseline: the thesis's QP (eq. 3.25) with cvxpy + PIQP, rebuilt each step."""
    from predictor_fmu.bmflc import fit_amplitudes_qp, model_frequencies, regressor

    frequencies = model_frequencies(bmflc)
    m, stride = bmflc.fit_points, bmflc.stride
    times = np.empty(steps)
    for i, k in enumerate(range(bmflc.window, bmflc.window + steps)):
        t0 = time.perf_counter()
        lags = k - stride * np.arange(m - 1, -1, -1)
        phi = fit_amplitudes_qp(samples[lags], H * lags, bmflc).reshape(2, -1)
        regressor(H * (k + np.arange(1, 21)), frequencies) @ phi.T
        times[i] = time.perf_counter() - t0
    return times


def bench_fmu(fmu_path: Path, samples, parameters: dict[str, int | float]) -> np.ndarray:
    """One master step of TremorPredictor.fmu: setReal (tremor), doStep, getReal (40 outputs)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu_path)),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    slave.instantiate()
    integers = {k: v for k, v in parameters.items() if isinstance(v, int)}
    reals = {k: v for k, v in parameters.items() if isinstance(v, float)}
    if integers:
        slave.setInteger([vr[k] for k in integers], list(integers.values()))
    if reals:
        slave.setReal([vr[k] for k in reals], list(reals.values()))
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    in_vr, out_vr = [vr["tau_tremor_obs_rud"], vr["tau_tremor_obs_fe"]], [vr[n] for n in PREVIEW]
    times = np.empty(len(samples))
    for k, row in enumerate(samples):
        t0 = time.perf_counter()
        slave.setReal(in_vr, list(row))
        slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        slave.getReal(out_vr)
        times[k] = time.perf_counter() - t0
    slave.terminate()
    slave.freeInstance()
    return times[parameters.get("bmflc_window", 150):]


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--steps", type=int, default=4000, help="5 ms steps per case (default 4000)")
    parser.add_argument("--qp-steps", type=int, default=200, help="steps of the cvxpy QP baseline (default 200)")
    args = parser.parse_args(argv)

    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import default_fmu_dir, fmu_spec
    from predictor_fmu.bmflc import BmflcSettings

    fmu = build_fmu(fmu_spec("TremorPredictor"), default_fmu_dir()).path
    configurations = {
        "thesis (M=150, D=5, S=50)": (BmflcSettings(), 400, {}),
        "tuned (M=400, D=2, S=0.01)": (BmflcSettings(window=400, stride=2, reg=0.01), 400,
                                       {"bmflc_window": 400, "bmflc_stride": 2, "bmflc_reg": 0.01}),
    }
    results, goal_met = {}, True
    print(f"BMFLC predictor cost per {H * 1e3:g} ms step, {args.steps} steps (QP: {args.qp_steps}), "
          f"after the warm-up window; {fmu.name}\n")
    for label, (bmflc, history, parameters) in configurations.items():
        samples = tremor(args.steps + bmflc.window)
        warm = samples[: bmflc.window + 200]
        bench_core(warm, bmflc, history), bench_lstsq(warm, bmflc), bench_fmu(fmu, warm, parameters)
        rows = [("numpy lstsq per step (baseline)", bench_lstsq(samples, bmflc)),
                ("cvxpy + PIQP QP per step", bench_qp(samples, bmflc, args.qp_steps)),
                ("predictor core make_step", bench_core(samples, bmflc, history)),
                ("FMU setReal+doStep+getReal", bench_fmu(fmu, samples, parameters))]
        base = np.median(rows[0][1])
        print(f"{label}\n{'case':<34} {'median us':>10} {'p99 us':>9} {'median / baseline':>18}")
        results[label] = {}
        for name, times in rows:
            med, p99 = np.median(times) * 1e6, np.percentile(times, 99) * 1e6
            results[label][name] = {"median_us": med, "p99_us": p99, "ratio_to_baseline": med / (base * 1e6)}
            print(f"{name:<34} {med:>10.1f} {p99:>9.1f} {med / (base * 1e6):>18.3f}")
        goal_met = goal_met and bool(results[label]["predictor core make_step"]["median_us"] <= GOAL_US)
        print()
    print(f"goal: predictor step median <= {GOAL_US:g} us: {'met' if goal_met else 'NOT met'}")
    write_json(args.json, {"steps": args.steps, "results": results, "goal_met": goal_met})
    return 0


if __name__ == "__main__":
    sys.exit(main())
