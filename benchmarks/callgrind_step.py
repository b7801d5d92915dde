"""Instructions per step, counted by valgrind's callgrind: a measure of the work a step does
that the machine's load cannot change (wall times on this shared machine drift 2-5x).

Each case runs in its own process under ``valgrind --tool=callgrind``: set up, warmed up
(``--warm-up`` steps, uncounted), then ``--steps`` steps called back from a small C function
that switches callgrind's collection on before and off after (a client request), so the count
is exactly those steps' instructions (Python interpreter, numpy, the solvers, every thread of the process
while the function runs) and nothing of the set-up. Counts are deterministic to a fraction
of a percent (hash seed fixed; the recorded instances and the scenarios are fixed inputs).

Cases (``--cases``, default all):

* controller steps (``MpcCore.make_step`` / ``PdCore.make_step``) on the recorded QP
  instances (tests/data/controller/qp_instances.npz), the default settings but the path's:
  ``pd``, ``piqp``, ``daqp-numpy``, ``daqp`` (compiled kernels); ``--kinematics`` picks the
  nominal wrist (default split, the controller's default);
* whole-loop steps under the master (``CoSimulation.make_step``): ``loop-pd`` (the PD
  baseline, no predictor), ``loop-mpc-network``, ``loop-mpc-bmflc``.

Ratios are to the PD case of the same kind (controller or loop) in the same run.

    python benchmarks/callgrind_step.py [--cases daqp,daqp-numpy] [--steps 100] [--json out.json]

Needs valgrind (with its header valgrind/callgrind.h) and a C compiler. A controller case takes about a minute, a loop case a few.
"""
from __future__ import annotations

import argparse
import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmark_cli import benchmark_parser, write_json

ROOT = Path(__file__).resolve().parent.parent
INSTANCES = ROOT / "tests" / "data" / "controller" / "qp_instances.npz"
CONTROLLER_CASES = {"pd": {"mode": "pd"}, "piqp": {"solver": "piqp"},
                    "daqp-numpy": {"solver": "daqp", "kernels": "numpy"}, "daqp": {"solver": "daqp", "kernels": "c"}}
LOOP_CASES = {"loop-pd": "posture_tremor_pd", "loop-mpc-network": "posture_tremor_mpc_network",
              "loop-mpc-bmflc": "posture_tremor_mpc_bmflc"}
REGION = "tremorcosim_measured_region"
# callgrind's client requests (valgrind/callgrind.h, in Debian's valgrind package) switch the
# collection on and off around the callback; outside valgrind they do nothing
REGION_SOURCE = (f"#include <valgrind/callgrind.h>\ntypedef void (*step_function)(void);\n"
                 f"void {REGION}(step_function f) {{ CALLGRIND_TOGGLE_COLLECT; f(); CALLGRIND_TOGGLE_COLLECT; }}\n")


def _region_library(folder: Path) -> ctypes.CDLL:
    """A C function that calls back into Python: callgrind collects while it runs."""
    source, library = folder / "region.c", folder / "region.so"
    source.write_text(REGION_SOURCE)
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    subprocess.run([compiler, "-O1", "-shared", "-fPIC", "-o", str(library), str(source)], check=True)
    return ctypes.CDLL(str(library))


def _controller_stepper(case: str, kinematics: str):
    import numpy as np

    from controller_fmu import ControllerSettings
    from controller_fmu.controller import make_controller

    with np.load(INSTANCES) as archive:
        data = {name: archive[name] for name in archive.files}
    controller = make_controller(ControllerSettings(time_budget=10.0, nominal_wrist_kinematics=kinematics,
                                                    **CONTROLLER_CASES[case]))
    count = len(data["x0"])
    state = {"k": 0}

    def step():
        i = state["k"] % count
        state["k"] += 1
        controller.command.last = data["u_last"][i].copy()
        result = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
        if result.fallback_active:
            raise RuntimeError(f"instance {i} fell back ({result.status.name})")

    return step, lambda: None


def _loop_stepper(case: str):
    from orchestrator.master import CoSimulation
    from tremorsim.run import load_scenario

    sim = CoSimulation(load_scenario(LOOP_CASES[case]))
    return sim.make_step, sim.close


def child(case: str, steps: int, warm_up: int, kinematics: str) -> None:
    with tempfile.TemporaryDirectory(prefix="callgrind-region-") as folder:
        region = _region_library(Path(folder))
        step, close = _loop_stepper(case) if case in LOOP_CASES else _controller_stepper(case, kinematics)
        try:
            for _ in range(warm_up):
                step()

            def measured():
                for _ in range(steps):
                    step()

            callback = ctypes.CFUNCTYPE(None)(measured)
            region[REGION](callback)
        finally:
            close()


def count(case: str, steps: int, warm_up: int, kinematics: str) -> int:
    """Instructions of ``steps`` steps of ``case``, counted by callgrind in a new process."""
    with tempfile.TemporaryDirectory(prefix="callgrind-") as folder:
        out = Path(folder) / "callgrind.out"
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        cmd = ["valgrind", "--tool=callgrind", "--collect-atstart=no", f"--callgrind-out-file={out}", sys.executable, str(Path(__file__).resolve()), "--child", case,
               "--steps", str(steps), "--warm-up", str(warm_up), "--kinematics", kinematics]
        result = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{result.stderr[-3000:]}")
        for line in out.read_text().splitlines():
            if line.startswith("totals:") or line.startswith("summary:"):
                return int(line.split()[1])
    raise RuntimeError(f"no totals in callgrind's output for {case}")


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--cases", default=",".join([*CONTROLLER_CASES, *LOOP_CASES]),
                        help="comma-separated cases (default: all)")
    parser.add_argument("--steps", type=int, default=100, help="counted steps per case (default 100)")
    parser.add_argument("--warm-up", type=int, default=20, help="uncounted steps before (default 20)")
    parser.add_argument("--kinematics", choices=("split", "serial"), default="split",
                        help="the controller cases' nominal wrist (default split)")
    parser.add_argument("--child", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        child(args.child, args.steps, args.warm_up, args.kinematics)
        return 0
    if shutil.which("valgrind") is None:
        parser.error("valgrind is needed (apt-get install valgrind)")
    cases = [c for c in args.cases.split(",") if c]
    unknown = sorted(set(cases) - set(CONTROLLER_CASES) - set(LOOP_CASES))
    if unknown:
        parser.error(f"unknown cases {unknown}; choose from {[*CONTROLLER_CASES, *LOOP_CASES]}")
    per_step = {}
    for case in cases:
        per_step[case] = count(case, args.steps, args.warm_up, args.kinematics) / args.steps
        print(f"{case:<18} {per_step[case] / 1e6:8.3f} M instructions per step", flush=True)
    print()
    results = {"steps": args.steps, "warm_up": args.warm_up, "kinematics": args.kinematics, "cases": {}}
    for case, value in per_step.items():
        baseline = "loop-pd" if case in LOOP_CASES else "pd"
        ratio = value / per_step[baseline] if baseline in per_step else None
        results["cases"][case] = {"instructions_per_step": value, "ratio_to_" + baseline: ratio}
        print(f"{case:<18} {value / 1e6:8.3f} M" + (f"   {ratio:6.2f} x {baseline}" if ratio else ""))
    write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
