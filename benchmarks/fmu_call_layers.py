"""Where an FMU's time goes per 5 ms step, layer by layer: the core alone, the same calls on
the PythonFMU facade object in this process (our Python: the facade's checks, the inputs'
marshalling into the core), and through FMPy and PythonFMU's C layer as the master makes
them (ctypes arrays made once; FMPy's wrapper, ctypes, PythonFMU's C wrapper, the GIL, the
conversion of each value array into a Python list), for a trivial FMU
(TestGain: one multiplication) and the MPC controller FMU (defaults, the 124 inputs of the
state and the 40- and 80-value previews set every step). Last, the controller FMU's calls
again with the plant and predictor FMUs of ``posture_tremor_mpc_network`` stepping between
them, as in the loop (under the master, ``orchestrator.master``): what three Python FMUs
interleaving in one process cost the controller (caches, branch predictors).

All cases take turns, round by round, in one process. Per call: median in microseconds;
``master`` rows are the master's own per-FMU step (``CoSimulation.dostep_times``: its
transfers, set, get and doStep).

    python benchmarks/fmu_call_layers.py [--rounds 5] [--json out.json]
"""
from __future__ import annotations

import ctypes
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the test FMUs live in tests/, which is not installed


class Calls:
    """set (inputs), get (outputs, which computes the feedthrough ones) and doStep on one
    facade-like object, timed per call."""

    def __init__(self, set_real, get_real, do_step, in_vr, out_vr):
        self.set_real, self.get_real, self.do_step = set_real, get_real, do_step
        self.in_vr, self.out_vr, self.k = in_vr, out_vr, 0
        self.times = {"set": [], "get": [], "doStep": []}

    def step(self, values) -> None:
        t0 = time.perf_counter()
        self.set_real(self.in_vr, values)
        t1 = time.perf_counter()
        self.get_real(self.out_vr)
        t2 = time.perf_counter()
        self.do_step(self.k * 0.005, 0.005)
        t3 = time.perf_counter()
        self.k += 1
        self.times["set"].append(t1 - t0)
        self.times["get"].append(t2 - t1)
        self.times["doStep"].append(t3 - t2)


def in_process(facade_class, parameters: dict, inputs, outputs) -> Calls:
    """The facade object itself, initialised as a master would, without any FMI layer."""
    facade = facade_class(instance_name="bench", resources=None)
    facade.log = lambda *args, **kwargs: None
    vr = {v.name: ref for ref, v in facade.vars.items()}
    for name, value in parameters.items():
        (facade.set_string if isinstance(value, str) else facade.set_real)([vr[name]], [value])
    facade.setup_experiment(0.0, None, None)
    facade.enter_initialization_mode()
    facade.exit_initialization_mode()

    def do_step(t, h):
        if not facade.do_step(t, h):
            raise RuntimeError("the facade's doStep failed")
    return Calls(facade.set_real, facade.get_real, do_step, [vr[n] for n in inputs], [vr[n] for n in outputs])


def through_fmpy(path: Path, parameters: dict, inputs, outputs, keep: list) -> Calls:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipped = extract(str(path))
    keep.append(unzipped)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="bench")
    slave.instantiate()
    for name, value in parameters.items():
        (slave.setString if isinstance(value, str) else slave.setReal)([vr[name]], [value])
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    # as the master calls them (orchestrator.fmi_connections): value references and values in
    # ctypes arrays made once, the values written through a numpy view
    in_refs, out_refs = (ctypes.c_uint * len(inputs))(*(vr[n] for n in inputs)), \
        (ctypes.c_uint * len(outputs))(*(vr[n] for n in outputs))
    in_values, out_values = (ctypes.c_double * len(inputs))(), (ctypes.c_double * len(outputs))()
    in_view, component = np.ctypeslib.as_array(in_values), slave.component
    set_function, get_function, step_function = slave.fmi2SetReal, slave.fmi2GetReal, slave.fmi2DoStep

    def set_real(refs, values):
        in_view[:] = values
        set_function(component, in_refs, len(inputs), in_values)

    return Calls(set_real, lambda refs: get_function(component, out_refs, len(outputs), out_values),
                 lambda t, h: step_function(component, t, h, 1), None, None)


def controller_inputs():
    from controller_step import load_instances
    from controller_fmu.mpccontroller_fmu import REFERENCE_INPUTS, STATE_INPUTS, TREMOR_INPUTS

    data, _ = load_instances()
    names = [*STATE_INPUTS, *(n for row in REFERENCE_INPUTS for n in row), *(n for row in TREMOR_INPUTS for n in row)]
    values = [[float(v) for v in (*data["x0"][i], *data["reference"][i].ravel(), *data["tremor"][i].ravel())]
              for i in range(len(data["x0"]))]
    return data, names, values


class CoreCalls:
    """The controller core's make_step on the same inputs (the FMU's defaults)."""

    def __init__(self, data):
        from controller_fmu import ControllerSettings, MpcCore

        self.core, self.data = MpcCore(ControllerSettings(time_budget=10.0)), data
        self.times = {"make_step": []}
        self.solve_times = []

    def step(self, i) -> None:
        d = self.data
        t0 = time.perf_counter()
        step = self.core.make_step(0.0, d["x0"][i], d["reference"][i], d["tremor"][i], [0.0, 0.0])
        self.times["make_step"].append(time.perf_counter() - t0)
        self.solve_times.append(step.solve_time)


def interleaved_loop(seconds: float):
    """``posture_tremor_mpc_network`` under the master: its per-FMU step times, and the
    controller's own ``solve_time`` output (its QP with the linearisation) per step."""
    from orchestrator.master import CoSimulation
    from tremorsim.run import load_scenario

    sim = CoSimulation(load_scenario("posture_tremor_mpc_network", {}))
    try:
        solve_column = sim.columns().index("controller.solve_time")
        times, solves = [], []
        for _ in range(int(round(seconds / sim.h))):
            row = sim.make_step()
            times.append(list(sim.dostep_times))
            solves.append(row[solve_column])
        loop = {name: np.array(times)[:, i] for i, name in enumerate(sim.order)}
        return loop, np.array(solves)
    finally:
        sim.close()


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--rounds", type=int, default=5, help="passes over the 220 recorded inputs (default 5)")
    parser.add_argument("--loop-seconds", type=float, default=3.0,
                        help="simulated seconds of the interleaved loop (default 3)")
    args = parser.parse_args(argv)

    from controller_fmu.mpccontroller_fmu import MPCControllerFacade
    from cosim_common.fmu_build import build_fmu
    from tests.cosim_test_fmus.build import build_test_fmu
    from tests.cosim_test_fmus.facades import TestGainFacade
    from tremorsim.catalog import default_fmu_dir, fmu_spec

    keep = []
    tmp = Path(tempfile.mkdtemp(prefix="fmu-call-layers-"))
    try:
        gain_path = build_test_fmu("TestGain", tmp / "fmus")
        controller_path = build_fmu(fmu_spec("MPCController"), default_fmu_dir()).path
        data, names, values = controller_inputs()
        budget = {"time_budget": 10.0}
        out = ["tau_exo_rud", "tau_exo_fe"]
        cases = {
            "TestGain, facade in-process": in_process(TestGainFacade, {}, ["u"], ["y"]),
            "TestGain, FMPy + PythonFMU": through_fmpy(gain_path, {}, ["u"], ["y"], keep),
            "controller core (make_step)": CoreCalls(data),
            "controller, facade in-process": in_process(MPCControllerFacade, budget, names, out),
            "controller, FMPy + PythonFMU": through_fmpy(controller_path, budget, names, out, keep),
        }
        for round_ in range(args.rounds + 1):
            for label, case in cases.items():
                for i in range(len(values)):
                    if isinstance(case, CoreCalls):
                        case.step(i)
                    elif label.startswith("TestGain"):
                        case.step([values[i][0]])
                    else:
                        case.step(values[i])
                if round_ == 0:   # the warm-up round is not counted
                    for series in case.times.values():
                        series.clear()
        loop, loop_solves = interleaved_loop(args.loop_seconds)
    finally:
        for folder in keep:
            shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(tmp, ignore_errors=True)

    results = {}
    print(f"per call, median us ({args.rounds} x {len(values)} calls per case)\n")
    for label, case in cases.items():
        row = {call: float(np.median(t) * 1e6) for call, t in case.times.items()}
        row["sum"] = float(sum(row.values()))
        results[label] = row
        print(f"{label:<34} " + ", ".join(f"{call} {us:7.1f}" for call, us in row.items()))
    results["loop: master's per-FMU step"] = {name: float(np.median(t[50:]) * 1e6) for name, t in loop.items()}
    print("\nposture_tremor_mpc_network under the master, per-FMU step (set, get, doStep and transfers), "
          "median us: " + ", ".join(f"{n} {us:.1f}" for n, us in results["loop: master's per-FMU step"].items()))
    solve_alone = float(np.median(cases["controller core (make_step)"].solve_times) * 1e6)
    solve_loop = float(np.median(loop_solves[50:]) * 1e6)
    results["controller solve_time: alone, in the loop"] = [solve_alone, solve_loop]
    print(f"the controller's solve_time (linearisation, condensing, DAQP), median: alone {solve_alone:.1f} us, "
          f"in the loop {solve_loop:.1f} us")
    ctrl, core = results["controller, FMPy + PythonFMU"], results["controller core (make_step)"]
    facade = results["controller, facade in-process"]
    print(f"\ncontroller: core {core['sum']:.1f} us; + facade (our Python) {facade['sum'] - core['sum']:.1f}; "
          f"+ FMI call layers (FMPy, PythonFMU) {ctrl['sum'] - facade['sum']:.1f}; standalone FMU "
          f"{ctrl['sum']:.1f}")
    write_json(args.json, {"rounds": args.rounds, "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
