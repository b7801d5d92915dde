"""The co-simulation master: FMI 2.0 and 3.0 co-simulation FMUs stepped at fixed
communication points ``t_k = t0 + k*h`` on FMPy's ``FMU2Slave`` / ``FMU3Slave``
(``orchestrator.fmi_connections``).

Order within a step (Gauss-Seidel, the default), by FMI 2.0's step semantics: outputs read
at t_k are values at t_k; an output with direct feedthrough (declared in the model
description) follows the inputs set at t_k. Each FMU in turn gets its inputs, gives its
feedthrough outputs (computed on get from those inputs), then steps t_k -> t_k+1; an FMU
whose feedthrough outputs feed others comes before them. Outputs without feedthrough are
read after doStep: values at t_k+1, for the next step. For the loop of the thesis: sources
(values at t_k), the predictor (forecast from the sample at t_k), the controller (reads the
plant state at t_k, gives u_k), the plant (integrates t_k -> t_k+1 with u_k held): no
extra delay, through standard calls only. With ``algorithm = "jacobi"`` (libcosim's and
FMPy's SSP runner's order) every FMU steps first, then all outputs are read and passed on:
a feedthrough output then reaches its consumers one step late.

Per FMU and step the master makes one set call for its connected Real inputs and one get
call for its needed Real outputs, on ctypes arrays prepared once; recorded Integer or
Boolean outputs (diagnostics such as a QP status) add one get call of their type. Values
move between those arrays and the master's table of every connected or recorded output
by numpy index arrays over the ctypes memory (one gather or scatter per array and step,
not a Python loop over the 40- and 80-value previews).
"""
from __future__ import annotations

import datetime
import hashlib
import platform
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from orchestrator.fmi_connections import connect, status_name
from orchestrator.pacing import Pacer, RealtimeOptions, RealtimeReport
from orchestrator.recorder import RUN_LOG, Recorder, RunFolder
from orchestrator.scenario import FmuInstance, Scenario

MASTER_PACKAGES = ("fmpy", "numpy")        # recorded in run.json with the FMUs' own requirements
REQUIREMENT_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")   # a requirement line's project name


class CosimulationError(RuntimeError):
    """An FMU failed during the run; the message names the instance, the time and its log."""

    def __init__(self, instance: str, function: str, time_s: float, status: int, log: list[str],
                 version: str = "2"):
        self.instance, self.function, self.time, self.status, self.log = instance, function, time_s, status, log
        self.version = version
        lines = "".join(f"\n    {line}" for line in log[-20:]) or "\n    (no log lines)"
        super().__init__(f"{instance}: {function} returned {status_name(version, status)} at "
                         f"t = {time_s:.6g} s; its log:{lines}")

    def __reduce__(self):
        # rebuilt from its fields: a run in a worker process reports it in the parent intact
        return type(self), (self.instance, self.function, self.time, self.status, self.log, self.version)


class AlgebraicLoopError(ValueError):
    """Direct-feedthrough FMUs feed each other in a cycle: no Gauss-Seidel order exists."""


@dataclass
class _OutputGroup:
    """Outputs of one FMI type, read with one call per step into a prepared array."""

    read: object               # callable filling ``values``
    values: object             # the ctypes array
    slots: np.ndarray          # table slot of each value
    fresh: bool                # direct feedthrough: read before doStep, at t_k

    def __post_init__(self):
        self.view = np.ctypeslib.as_array(self.values)  # the same memory, as numpy


@dataclass
class _Runtime:
    """One instantiated FMU and its prepared per-step transfers."""

    instance: FmuInstance
    fmu: object                # an orchestrator.fmi_connections connection
    in_values: object = None   # the ctypes array sent by ``send_inputs``, and its numpy view
    in_view: np.ndarray | None = None
    send_inputs: object = None
    in_slots: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    outputs: list[_OutputGroup] = field(default_factory=list)  # Real first; others only if recorded
    fresh_outputs: list[_OutputGroup] = field(default_factory=list)  # read before doStep
    later_outputs: list[_OutputGroup] = field(default_factory=list)  # read after doStep

    @property
    def log(self) -> list[str]:
        return self.fmu.log


@dataclass
class RunResult:
    out_dir: Path | None
    steps_done: int
    completed: bool
    wall_time: float  # s
    message: str = ""
    realtime: RealtimeReport | None = None
    log: list[str] = field(default_factory=list)
    columns: list[str] = field(default_factory=list)
    rows: np.ndarray | None = None  # the recorded rows when no out_dir was given
    status: str = "completed"       # or "failed", "interrupted" (SIGINT)


def gauss_seidel_order(scenario: Scenario) -> list[str]:
    """Instance names ordered so that every direct-feedthrough output is computed before
    its consumers step (Kahn's algorithm, ties in scenario order).

    A connection into an input on which no output of its FMU depends directly (a state
    update's input, such as an estimator's record of the torque it applied) is not ordered
    when its FMU feeds, through feedthrough, the FMU that sends it: that input then reads
    the value sent in the previous step, and the loop is no algebraic loop."""
    names = [i.name for i in scenario.instances]
    edges = {n: set() for n in names}
    later = []
    for c in scenario.connections:
        if c.source != c.target and scenario.instance(c.source).interface.variables[c.output].feedthrough:
            if scenario.instance(c.target).interface.variables[c.input].feedthrough:
                edges[c.source].add(c.target)
            else:
                later.append(c)
    for c in later:
        if not _reaches(edges, c.target, c.source):
            edges[c.source].add(c.target)
    indegree = {n: 0 for n in names}
    for targets in edges.values():
        for t in targets:
            indegree[t] += 1
    ready = [n for n in names if indegree[n] == 0]
    order = []
    while ready:
        n = ready.pop(0)
        order.append(n)
        for t in sorted(edges[n], key=names.index):
            indegree[t] -= 1
            if indegree[t] == 0:
                ready.append(t)
        ready.sort(key=names.index)
    if len(order) < len(names):
        loop = [n for n in names if n not in order]
        raise AlgebraicLoopError("algebraic loop between direct-feedthrough FMUs: "
                                 + ", ".join(loop) + " (break it with a non-feedthrough FMU or "
                                 "algorithm = \"jacobi\")")
    return order


def _reaches(edges: dict[str, set[str]], start: str, goal: str) -> bool:
    seen, todo = set(), [start]
    while todo:
        n = todo.pop()
        if n == goal:
            return True
        if n not in seen:
            seen.add(n)
            todo.extend(edges[n])
    return False


class CoSimulation:
    """Set up at construction (instantiate, parameters, initialisation), then
    ``make_step()`` per communication step, or ``run()`` for the whole scenario."""

    def __init__(self, scenario: Scenario, out_dir: Path | None = None):
        from fmpy import extract

        self.scenario = scenario
        self.out_dir = Path(out_dir) if out_dir is not None else None
        self.h = scenario.step_size
        self.t0 = scenario.start_time
        self.k = 0
        self.run_log: list[str] = list(scenario.notes) + [f"warning: {w}" for w in scenario.warnings]
        self.order = (gauss_seidel_order(scenario) if scenario.algorithm == "gauss-seidel"
                      else [i.name for i in scenario.instances])
        self._unzipped = {}
        self.runtimes: dict[str, _Runtime] = {}
        self._stepping: list[_Runtime] = []   # the runtimes in stepping order, once initialised
        self._finished = False
        self.recorder: Recorder | None = None
        # the folder first: a busy or unwritable one is refused before any FMU is set up
        self.folder = RunFolder(self.out_dir).open(self.metadata()) if self.out_dir is not None else None
        try:
            if self.folder is not None:
                (self.out_dir / RUN_LOG).write_text("\n".join(self.run_log) + "\n")
            for inst in scenario.instances:
                key = str(inst.interface.path)
                if key not in self._unzipped:
                    self._unzipped[key] = extract(key)
            self._slots: dict[tuple[str, str], int] = {}
            self._plan_slots()
            self.table = np.zeros(len(self._slots))
            self._pending: list[tuple[np.ndarray, np.ndarray]] = []
            self.dostep_times = [0.0] * len(self.order)
            self._record_slots = np.array([self._slots[tuple(s.split(".", 1))] for s in scenario.record],
                                          dtype=np.intp)
            setup_start = time.perf_counter()
            self._instantiate_and_initialize()
            self.setup_time = time.perf_counter() - setup_start  # s: instantiation, initialisation (the FMUs' warm-up)
        except BaseException as exc:
            self.__exit__(type(exc), exc, None)
            raise

    @property
    def time(self) -> float:
        return self.t0 + self.k * self.h

    # --- setup ---------------------------------------------------------------------------
    def _plan_slots(self) -> None:
        needed = [(c.source, c.output) for c in self.scenario.connections]
        needed += [tuple(s.split(".", 1)) for s in self.scenario.record]
        for key in needed:
            self._slots.setdefault(key, len(self._slots))

    def _instantiate_and_initialize(self) -> None:
        for inst in self.scenario.instances:
            self.runtimes[inst.name] = self._instantiate(inst)
        for name in self.order:
            rt = self.runtimes[name]
            self._call(rt, "enterInitializationMode", lambda: rt.fmu.enter_initialization(self.t0))
        self._stepping = [self.runtimes[name] for name in self.order]
        for name in self.order:  # upstream FMUs first, so inputs see initialised outputs
            rt = self.runtimes[name]
            self._prepare_transfers(rt)
            if rt.in_slots.size:
                self.table.take(rt.in_slots, out=rt.in_view)
                self._call(rt, "set inputs", rt.send_inputs)
            self._call(rt, "exitInitializationMode", rt.fmu.exit_initialization)
            for group in rt.outputs:
                self._call(rt, "get outputs", group.read)
                self.table[group.slots] = group.view

    def _instantiate(self, inst: FmuInstance) -> _Runtime:
        interface = inst.interface
        try:
            fmu = connect(interface, self._unzipped[str(interface.path)], inst.name)
        except Exception as exc:
            raise CosimulationError(inst.name, "instantiate", self.t0, 4, [str(exc)],
                                    interface.fmi_version[0]) from None
        rt = _Runtime(inst, fmu)
        parameters = dict(inst.parameters)
        if "seed" in interface.variables and "seed" not in parameters:
            parameters["seed"] = self.scenario.seed
        for name, value in parameters.items():
            var = interface.variables[name]
            self._call(rt, f"setting {name}", lambda: fmu.set_parameter(var, value))
        return rt

    def _prepare_transfers(self, rt: _Runtime) -> None:
        name, variables = rt.instance.name, rt.instance.interface.variables
        inputs = [c for c in self.scenario.connections if c.target == name]
        rt.in_slots = np.array([self._slots[(c.source, c.output)] for c in inputs], dtype=np.intp)
        if inputs:
            rt.in_values, rt.send_inputs = rt.fmu.real_setter([variables[c.input].value_reference for c in inputs])
            rt.in_view = np.ctypeslib.as_array(rt.in_values)
        jacobi = self.scenario.algorithm == "jacobi"
        rt.outputs = []
        for fmi_type in ("Real", "Integer", "Boolean"):
            for fresh in (True, False):
                keys = [key for key in self._slots if key[0] == name and variables[key[1]].type == fmi_type
                        and bool(variables[key[1]].feedthrough and not jacobi) == fresh]
                if keys:
                    values, read = rt.fmu.getter(fmi_type, [variables[v].value_reference for _, v in keys])
                    rt.outputs.append(_OutputGroup(
                        read, values, np.array([self._slots[key] for key in keys], dtype=np.intp), fresh))
        rt.fresh_outputs = [group for group in rt.outputs if group.fresh]
        rt.later_outputs = [group for group in rt.outputs if not group.fresh]

    def _call(self, rt: _Runtime, function: str, action):
        from fmpy.fmi1 import FMICallException

        try:
            return action()
        except FMICallException as exc:
            raise CosimulationError(rt.instance.name, function, self.time, exc.status, rt.log,
                                    rt.fmu.version) from None

    # --- stepping ------------------------------------------------------------------------
    def make_step(self) -> list[float]:
        """Advance every FMU from t_k to t_k+1; return the row recorded for t_k."""
        from fmpy.fmi1 import FMICallException

        t, h, table, pending = self.time, self.h, self.table, self._pending
        start = table.copy() if self.scenario.algorithm == "jacobi" else table
        times, clock = self.dostep_times, time.perf_counter
        rt, function = None, ""
        try:
            for i, rt in enumerate(self._stepping):
                t_start = clock()
                if rt.in_view is not None:
                    start.take(rt.in_slots, out=rt.in_view)
                    function = "set inputs"
                    rt.send_inputs()
                function = "get outputs"
                for group in rt.fresh_outputs:   # computed from the inputs just set: values at t_k
                    group.read()
                    table.put(group.slots, group.view)
                function = "doStep"
                rt.fmu.do_step(t, h)
                function = "get outputs"
                for group in rt.later_outputs:   # values at t_k+1, passed on after this step (a
                    group.read()                 # copy: the next read refills the view)
                    pending.append((group.slots, group.view.copy()))
                times[i] = clock() - t_start
        except FMICallException as exc:
            self._pending.clear()
            label = f"fmi{rt.fmu.version}DoStep" if function == "doStep" else function
            raise CosimulationError(rt.instance.name, label, t, exc.status, rt.log, rt.fmu.version) from None
        row = [t] + table[self._record_slots].tolist() + self.dostep_times
        for slots, values in pending:
            table.put(slots, values)
        pending.clear()
        self.k += 1
        return row

    def columns(self) -> list[str]:
        return (["time"] + list(self.scenario.record)
                + [f"{name}.dostep_time" for name in self.order] + ["master.step_time"])

    def run(self, stop_time: float | None = None, realtime: float | RealtimeOptions | None = None,
            progress: bool = True) -> RunResult:
        """Run to ``stop_time`` (default: the scenario's), recording to ``out_dir`` when set.

        ``realtime``: pace steps to the wall clock, ``factor`` times faster than real time (a
        number > 0, or ``RealtimeOptions`` with a catch-up policy, CPU pinning, priority);
        the clock starts after everything is warm (``orchestrator.pacing`` defines the
        statistics of ``RunResult.realtime``).
        """
        stop = self.scenario.stop_time if stop_time is None else stop_time
        n_steps = int(round((stop - self.time) / self.h))
        if n_steps <= 0 or abs(self.time + n_steps * self.h - stop) > 1e-9 * max(1.0, abs(stop)):
            raise ValueError(f"stop_time must be a whole number of {self.h:g} s steps after "
                             f"t = {self.time:g} s, got {stop!r}")
        options = None
        if realtime is not None:
            options = realtime if isinstance(realtime, RealtimeOptions) else RealtimeOptions(factor=realtime)
            options.validate_or_raise()
        warm_start = time.perf_counter()
        recorder = Recorder(self.out_dir, self.columns()) if self.out_dir is not None else None
        rows: list[list[float]] = []
        bar = _progress_bar(n_steps, progress)
        pacer = None
        if options is not None:
            # no forced gc.collect() here: with one, 2 of 12 paced runs aborted at exit on a
            # corrupted heap (PythonFMU's module references are unbalanced, see
            # plant_exudyn/tremorcosim_wristplant.py)
            pacer = Pacer(self.h, options)
            pacer.warmup = self.setup_time + time.perf_counter() - warm_start
            pacer.claim_cpu()
        wall_start = pacer.start() if pacer is not None else time.perf_counter()
        failure, status, row_time = "", "completed", self.time
        stop_requested = _SigintStop()
        try:
            for k in range(n_steps):
                if stop_requested():
                    raise KeyboardInterrupt
                step_start, row_time = time.perf_counter(), self.time
                row = self.make_step()
                row.append(time.perf_counter() - step_start)
                if recorder is not None:
                    recorder.append(row)
                else:
                    rows.append(row)
                if bar is not None and k % 100 == 99:
                    bar.update(100)
                if pacer is not None:
                    pacer.finish_step(step_start)
        except CosimulationError as exc:
            failure, status = str(exc), "failed"
        except KeyboardInterrupt:
            failure, status = f"interrupted (SIGINT) at t = {self.time:.6g} s", "interrupted"
        except OSError as exc:  # the recording itself failed: disk full, folder removed
            failure, status = (f"recording into {self.out_dir} failed at t = {row_time:.6g} s: "
                               f"{exc.strerror or exc}"), "failed"
        finally:
            stop_requested.restore()
            if pacer is not None:
                pacer.release_cpu()
            if bar is not None:
                bar.close()
        if failure:
            self.run_log.append(failure)
        wall = time.perf_counter() - wall_start
        report = pacer.report() if pacer is not None else None
        if report is not None:
            self.run_log += report.setup
        result = RunResult(self.out_dir, self.k, not failure, wall, failure, report, self.run_log,
                           self.columns(), np.array(rows) if recorder is None else None, status)
        if recorder is not None:
            try:
                recorder.finalize(self.metadata(result))
                (self.out_dir / RUN_LOG).write_text("\n".join(self.run_log + self._fmu_logs()) + "\n")
            except OSError as exc:
                recorder.close()
                result.message = (f"{failure + '; ' if failure else ''}finalising {self.out_dir} failed: "
                                  f"{exc.strerror or exc} (the recorded rows stay in its results.journal)")
                result.completed, result.status = False, "failed"
                self._write_final_metadata(result)
        self._finished = True
        if result.message:
            raise CosimulationFailed(result)
        return result

    def _write_final_metadata(self, result: RunResult) -> None:
        """run.json for a run that ends without results.csv (best effort: the disk may be full)."""
        try:
            self.folder.write_metadata(self.metadata(result))
        except OSError:
            pass

    def _fmu_logs(self) -> list[str]:
        return [f"{name}: {line}" for name, rt in self.runtimes.items() for line in rt.log]

    def metadata(self, result: RunResult | None = None) -> dict:
        """run.json: the scenario, the FMUs and versions, and how the run ended (``result``;
        None: not yet, ``status: running``)."""
        s = self.scenario
        if result is None:
            result = RunResult(self.out_dir, 0, False, 0.0, status="running")
        return {
            "scenario": s.name, "description": s.description,
            "source_file": str(s.source_file) if s.source_file else None,
            "definition": s.definition,
            "start_time": s.start_time, "stop_time": s.stop_time, "step_size": s.step_size,
            "algorithm": s.algorithm, "seed": s.seed, "order": getattr(self, "order", None),
            "status": result.status,
            "steps_done": result.steps_done, "completed": result.completed, "failure": result.message,
            "wall_time_s": result.wall_time,
            "real_time_factor": (result.steps_done * s.step_size / result.wall_time) if result.wall_time else None,
            "realtime": result.realtime.to_dict() if result.realtime else None,
            "fmus": {i.name: {"source": i.source, "path": str(i.interface.path),
                              "sha256": _sha256(i.interface.path), "model": i.interface.model_name,
                              "parameters": i.parameters} for i in s.instances},
            "connections": [str(c) for c in s.connections],
            "notes": list(s.notes), "warnings": list(s.warnings),
            "versions": _versions(self._unzipped.values()),
            "finished_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }

    def close(self) -> None:
        """Terminate and free every instance (safe to call after a failure). The unpacked
        FMUs are removed when the process exits, not now: a PythonFMU FMU runs in this
        interpreter, whose module cache keeps pointing into its resources (a later run may
        import a submodule or read a data file from there)."""
        import atexit
        import shutil

        for rt in self.runtimes.values():
            rt.fmu.close()
        self.runtimes.clear()
        self._stepping = []
        for folder in self._unzipped.values():
            atexit.register(shutil.rmtree, folder, True)
        self._unzipped.clear()
        if self.folder is not None:
            self.folder.close()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback):
        if self.folder is not None and not self._finished and exc is not None:
            interrupted = isinstance(exc, KeyboardInterrupt)
            self._write_final_metadata(RunResult(
                self.out_dir, self.k, False, 0.0, "interrupted (SIGINT) before the run ended" if interrupted
                else f"stopped before the run ended: {exc}", status="interrupted" if interrupted else "failed"))
        self.close()


class CosimulationFailed(RuntimeError):
    """The run stopped on an FMU failure; ``result`` holds what was done (recorded)."""

    def __init__(self, result: RunResult):
        self.result = result
        super().__init__(result.message)

    def __reduce__(self):
        # a run in a worker process (``tremorsim.run.run_many``) raises it in the parent intact
        return type(self), (self.result,)


class _SigintStop:
    """While a run steps, SIGINT (Ctrl-C) asks it to stop between two steps, so that no
    KeyboardInterrupt is raised inside an FMU's code; a second SIGINT interrupts at once.
    Installed only in the main thread and where SIGINT has Python's default handler."""

    def __init__(self):
        import signal
        import threading

        self._requested, self._previous = False, None
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)

    def _on_sigint(self, signum, frame):
        if self._requested:
            raise KeyboardInterrupt
        self._requested = True

    def __call__(self) -> bool:
        return self._requested

    def restore(self) -> None:
        import signal

        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", delay=2.0, mininterval=0.5, leave=False)


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _versions(unpacked_fmus) -> dict:
    """The installed versions (None: not installed) of Python, of the master's own packages
    and of every package an unpacked FMU declares in ``resources/requirements.txt`` (the
    PythonFMU convention: one requirement a line), in that order."""
    from importlib.metadata import PackageNotFoundError, version

    packages = list(MASTER_PACKAGES)
    for folder in unpacked_fmus:
        try:
            lines = (Path(folder) / "resources" / "requirements.txt").read_text().splitlines()
        except OSError:
            continue
        packages += [m.group(0) for m in (REQUIREMENT_NAME.match(line.strip()) for line in lines) if m]
    found = {"python": platform.python_version()}
    for package in dict.fromkeys(packages):
        try:
            found[package] = version(package)
        except PackageNotFoundError:
            found[package] = None
    return found
