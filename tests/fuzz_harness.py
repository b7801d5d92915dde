"""A fuzz harness for FMI 2.0 co-simulation FMUs: hostile parameters, inputs and call orders,
one child process per case, bounded in time and count.

Every case is a short sequence of FMI calls generated from the FMU's model description; a
child process runs it under FMPy (logging as data) and reports each call's status and log
lines, then frees the instance and exits. The parent classifies each case by the worst
thing that happened:

* ``hang``: the child ran past its time limit;
* ``crash``: the child died on a signal before it finished the sequence;
* ``abort at exit``: it finished, then died on a signal (or a non-zero status) while exiting;
* ``silent non-finite``: a call returned fmi2OK and an output read afterwards was NaN or inf;
* ``error + message``: a call was refused (fmi2Error or worse) with a log line saying why;
* ``error, no message``: refused without a log line;
* ``accepted``: every call returned fmi2OK or fmi2Warning with finite outputs (a hostile value
  the FMU may legitimately take, e.g. a zero gain).

Run it on a folder of FMUs (``python -m tests.fuzz_harness FMU_DIR --per-fmu 40``) for the
table; the test suite runs a small sample by default and everything under ``slow``.
"""
from __future__ import annotations

import argparse
import json
import math
import random
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

OUTCOMES = ("hang", "crash", "abort at exit", "silent non-finite", "error + message",
            "error, no message", "accepted")
H = 0.005  # s, the project's communication step

HOSTILE_REALS = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e20, -1.0, 0.0, 3000.0)
HOSTILE_INTEGERS = (-1, 0, 2**31 - 1, -2**31, 4096)
HOSTILE_STRINGS = ("%s%n%x%x", "50%", "", "../../x", "/etc/shadow", "x" * 5000, "\u00e9\u4e2d")
HOSTILE_BOOLEANS = (0, 1)

# fixed call orders; "vr:<type>" is a value reference that does not exist
CALL_ORDERS = {
    "exit without enter": [["setup", 0.0], ["exit"]],
    "enter twice": [["setup", 0.0], ["enter"], ["enter"]],
    "step before initialisation": [["step", 0.0, H]],
    "step after terminate": [["init"], ["step", 0.0, H], ["terminate"], ["step", H, H]],
    "terminate twice": [["init"], ["terminate"], ["terminate"]],
    "setup after initialisation": [["init"], ["setup", 0.0]],
    "zero step": [["init"], ["step", 0.0, 0.0]],
    "negative step": [["init"], ["step", 0.0, -H]],
    "NaN step": [["init"], ["step", 0.0, math.nan]],
    "infinite step": [["init"], ["step", 0.0, math.inf]],
    "NaN time": [["init"], ["step", math.nan, H]],
    "time jump": [["init"], ["step", 0.0, H], ["step", 1.0, H]],
    "time going back": [["init"], ["step", 0.0, H], ["step", H, H], ["step", 0.0, H]],
    "unknown Real": [["init"], ["get", "Real", "unknown"], ["set", "Real", "unknown", 1.0]],
    "unknown Integer": [["init"], ["get", "Integer", "unknown"], ["set", "Integer", "unknown", 1]],
    "unknown Boolean": [["init"], ["get", "Boolean", "unknown"], ["set", "Boolean", "unknown", 1]],
    "unknown String": [["init"], ["get", "String", "unknown"], ["set", "String", "unknown", "x"]],
    "Real get of a String": [["init"], ["get", "Real", "string"]],
    "Integer get of a Real": [["init"], ["get", "Integer", "real"]],
    "get FMU state": [["init"], ["getstate"]],
    "parameter after initialisation": [["init"], ["set", "any", "parameter", None]],
    "reset and run again": [["init"], ["step", 0.0, H], ["reset"], ["init"], ["step", 0.0, H]],
    "free twice": [["init"], ["free"], ["free"]],
}


@dataclass(frozen=True)
class Case:
    fmu: str          # path
    label: str
    ops: tuple        # JSON-able call list


def interface(path: str) -> dict:
    """Names, types, causalities and value references of the FMU's variables."""
    from fmpy import read_model_description

    md = read_model_description(path)
    return {"guid": md.guid, "model": md.coSimulation.modelIdentifier,
            "variables": [(v.name, v.type, v.causality, v.valueReference) for v in md.modelVariables]}


def generate_cases(path: str, seed: int = 0) -> list[Case]:
    """Every case for the FMU at ``path``: each parameter with each hostile value of its
    type, each Real input with each hostile Real over a few steps, every call order, and
    random finite input sequences."""
    variables = interface(path)["variables"]
    cases = []
    hostile = {"Real": HOSTILE_REALS, "Integer": HOSTILE_INTEGERS, "String": HOSTILE_STRINGS,
               "Boolean": HOSTILE_BOOLEANS}
    for name, fmi_type, causality, _ in variables:
        if causality == "parameter":
            for value in hostile[fmi_type]:
                cases.append(Case(path, f"parameter {name}={value!r:.40}",
                                  (["set", fmi_type, name, value], ["init"], ["steps", 3, {}])))
        elif causality == "input" and fmi_type == "Real":
            for value in HOSTILE_REALS:
                cases.append(Case(path, f"input {name}={value!r}", (["init"], ["steps", 3, {name: value}])))
    for label, ops in CALL_ORDERS.items():
        cases.append(Case(path, label, tuple(ops)))
    rng = random.Random(seed)
    inputs = [name for name, fmi_type, causality, _ in variables if causality == "input" and fmi_type == "Real"]
    for k in range(10 if inputs else 0):
        chosen = rng.sample(inputs, min(len(inputs), 6))
        cases.append(Case(path, f"random inputs {k}",
                          (["init"], ["steps", 20, {n: rng.uniform(-1000, 1000) for n in chosen}])))
    return cases


def sample(cases: list[Case], count: int, seed: int = 0) -> list[Case]:
    """``count`` cases: every call order first, then a seeded sample of the rest."""
    orders = [c for c in cases if c.label in CALL_ORDERS]
    others = [c for c in cases if c.label not in CALL_ORDERS]
    random.Random(seed).shuffle(others)
    return (orders + others)[:count]


def run_case(case: Case, timeout: float = 60.0) -> tuple[str, dict]:
    """(outcome, details) of one case in its own process."""
    try:
        done = subprocess.run([sys.executable, "-m", "tests.fuzz_harness", "--child"],
                              input=json.dumps({"fmu": case.fmu, "ops": list(case.ops)}), text=True,
                              capture_output=True, timeout=timeout, cwd=Path(__file__).resolve().parents[1])
    except subprocess.TimeoutExpired:
        return "hang", {}
    report = None
    for line in done.stdout.splitlines():
        if line.startswith("{\"report\""):
            report = json.loads(line)["report"]
    if report is None:
        return "crash", {"rc": done.returncode, "stderr": done.stderr[-500:]}
    if done.returncode != 0:
        return "abort at exit", {"rc": done.returncode, "stderr": done.stderr[-500:]}
    if report["silent_non_finite"]:
        return "silent non-finite", report
    refused = [r for r in report["calls"] if r["status"] >= 3]
    if refused:
        return ("error + message" if all(r["logs"] for r in refused) else "error, no message"), report
    return "accepted", report


def fuzz(cases: list[Case], timeout: float = 60.0, jobs: int = 2) -> dict[str, Counter]:
    """Outcome counts per FMU (by file name)."""
    from concurrent.futures import ThreadPoolExecutor

    table: dict[str, Counter] = {}
    with ThreadPoolExecutor(jobs) as pool:
        for case, (outcome, _) in zip(cases, pool.map(lambda c: run_case(c, timeout), cases)):
            table.setdefault(Path(case.fmu).stem, Counter())[outcome] += 1
    return table


def format_table(table: dict[str, Counter]) -> str:
    header = "| FMU | tried | " + " | ".join(OUTCOMES) + " |"
    lines = [header, "|" + "---|" * (len(OUTCOMES) + 2)]
    for fmu, counts in sorted(table.items()):
        lines.append(f"| {fmu} | {sum(counts.values())} | " + " | ".join(str(counts[o]) for o in OUTCOMES) + " |")
    return "\n".join(lines)


# --- the child: one case --------------------------------------------------------------
def _child(spec: dict) -> None:
    from fmpy import calloc, extract, free
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    path = spec["fmu"]
    info = interface(path)
    by_name = {name: (fmi_type, causality, vr) for name, fmi_type, causality, vr in info["variables"]}
    real_outputs = [vr for name, (t, c, vr) in by_name.items() if t == "Real" and c == "output"]
    real_inputs = {name: vr for name, (t, c, vr) in by_name.items() if t == "Real" and c == "input"}
    unknown_vr = max(vr for *_, vr in info["variables"]) + 1000
    logs: list[str] = []

    def logger(env, name, status, category, message):
        logs.append(message.decode(errors="replace") if message else "")

    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    unzipped = extract(path)  # removed at the end: 2,822 cases would leave some 20 GB behind
    slave = FMU2Slave(guid=info["guid"], unzipDirectory=unzipped, modelIdentifier=info["model"],
                      instanceName="fuzz")
    slave.instantiate(loggingOn=False, callbacks=callbacks)
    calls, silent, freed = [], [], False
    clock = {"t": 0.0}

    def call(label, action):
        logs.clear()
        try:
            result = action()
            status = 0
        except FMICallException as exc:
            result, status = None, exc.status
        calls.append({"call": label, "status": status, "logs": list(logs)})
        print(json.dumps(calls[-1]), flush=True)  # what a crash leaves behind
        return status, result

    def check_outputs(label):
        if real_outputs:
            status, values = call(f"{label}: get outputs", lambda: slave.getReal(real_outputs))
            if status == 0 and not all(math.isfinite(v) for v in values):
                silent.append(label)

    def vr_of(kind, fmi_type):
        if kind == "unknown":
            return unknown_vr
        wanted = {"string": "String", "real": "Real"}.get(kind)
        if wanted:
            return next((vr for t, c, vr in by_name.values() if t == wanted), unknown_vr)
        return by_name[kind][2]

    setters = {"Real": slave.setReal, "Integer": slave.setInteger, "Boolean": slave.setBoolean,
               "String": slave.setString}
    getters = {"Real": slave.getReal, "Integer": slave.getInteger, "Boolean": slave.getBoolean,
               "String": slave.getString}
    for op in spec["ops"]:
        kind = op[0]
        if kind == "set":
            _, fmi_type, target, value = op
            if target == "parameter":  # the first parameter, with its own start value type
                name = next((n for n, (t, c, _) in by_name.items() if c == "parameter"), None)
                if name is None:
                    continue
                fmi_type = by_name[name][0]
                value = {"Real": 1.0, "Integer": 1, "Boolean": True, "String": "x"}[fmi_type]
                target = name
            vr = vr_of(target, fmi_type)
            cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[fmi_type]
            call(f"set{fmi_type} {target}", lambda: setters[fmi_type]([vr], [cast(value)]))
        elif kind == "get":
            _, fmi_type, target = op
            vr = vr_of(target, fmi_type)
            call(f"get{fmi_type} {target}", lambda: getters[fmi_type]([vr]))
        elif kind == "setup":
            call("setupExperiment", lambda: slave.setupExperiment(startTime=op[1]))
        elif kind == "enter":
            call("enterInitializationMode", slave.enterInitializationMode)
        elif kind == "exit":
            call("exitInitializationMode", slave.exitInitializationMode)
        elif kind == "init":
            clock["t"] = 0.0
            for label, action in (("setupExperiment", lambda: slave.setupExperiment(startTime=0.0)),
                                  ("enterInitializationMode", slave.enterInitializationMode),
                                  ("exitInitializationMode", slave.exitInitializationMode)):
                if call(label, action)[0] >= 3:
                    break
            else:
                check_outputs("after initialisation")
        elif kind == "step":
            _, t, h = op
            if call(f"doStep({t}, {h})", lambda: slave.doStep(t, h))[0] <= 1:
                check_outputs(f"doStep({t}, {h})")
        elif kind == "steps":
            _, n, inputs = op
            for _ in range(n):
                if inputs:
                    names = list(inputs)
                    if call("setReal inputs", lambda: slave.setReal([real_inputs[k] for k in names],
                                                                     [float(inputs[k]) for k in names]))[0] >= 3:
                        break
                t = clock["t"]
                if call(f"doStep({t:g}, {H})", lambda: slave.doStep(t, H))[0] >= 3:
                    break
                clock["t"] = t + H
                check_outputs(f"doStep at t={t:g}")
        elif kind == "terminate":
            call("terminate", slave.terminate)
        elif kind == "reset":
            call("reset", slave.reset)
        elif kind == "getstate":
            call("getFMUstate", slave.getFMUstate)
        elif kind == "free":
            slave.fmi2FreeInstance(slave.component)
            freed = True
    if not freed:
        try:
            slave.terminate()
        except FMICallException:
            pass
        slave.fmi2FreeInstance(slave.component)
    print(json.dumps({"report": {"calls": calls, "silent_non_finite": silent}}), flush=True)
    import shutil

    shutil.rmtree(unzipped, ignore_errors=True)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("fmu_dir", nargs="?", help="folder of .fmu files")
    parser.add_argument("--per-fmu", type=int, default=0, help="cases per FMU (0: all)")
    parser.add_argument("--timeout", type=float, default=60.0, help="s per case")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(json.loads(sys.stdin.read()))
        return 0
    cases = []
    for fmu in sorted(Path(args.fmu_dir).glob("*.fmu")):
        generated = generate_cases(str(fmu), args.seed)
        cases += sample(generated, args.per_fmu, args.seed) if args.per_fmu else generated
    print(format_table(fuzz(cases, args.timeout, args.jobs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
