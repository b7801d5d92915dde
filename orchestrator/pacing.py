"""Real-time pacing of the master: deadlines from the schedule, a catch-up policy, and the
statistics a control engineer reads (``tremorsim run --realtime``).

Definitions (period ``P = h / factor``, the clock starts after initialisation and warm-up):

* step k (k = 0..n-1) is due to start at its release ``R_k`` and to finish by its deadline
  ``D_k = R_k + P``; ``R_0`` is the start of the clock;
* **step time**: the master's work on step k (every FMU's set, doStep and get, the recording);
* **lateness**: ``max(0, end of step k - D_k)``; a **deadline miss** is a step with lateness > 0;
* **wake-up jitter**: for a step that finished early, how long after ``D_k`` the master
  woke to start the next (it sleeps to 1 ms before the deadline, then spins; with
  ``wait = "spin"`` it spins all the way);
* catch-up policy after a miss: ``skip`` (default) releases the next step at once and moves
  the schedule by the lateness (the missed time is skipped: one late step is one miss, the
  slip is reported); ``run-late`` keeps ``R_k = R_0 + k P`` and runs late steps back to back
  until the schedule is met again (wall time stays aligned with simulated time; a long step
  makes every step behind it late).
"""
from __future__ import annotations

import gc
import math
import os
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from cosim_common.settings import integer_problem

CATCH_UP_POLICIES = ("skip", "run-late")
WAIT_POLICIES = ("sleep", "spin")
SPIN = 0.001  # s: sleep until this long before a deadline, then spin

DEFINITIONS = {
    "step_time": "the master's work on one step: every FMU's set, doStep and get, and the recording (s)",
    "lateness": "max(0, end of step k - its deadline D_k = R_k + h / factor) (s)",
    "deadline_misses": "steps with lateness > 0",
    "wakeup_jitter": "for steps that finished early: wake-up for the next step - D_k (s)",
    "catch_up": "skip: after a miss the next step starts at once and the schedule moves by the "
                "lateness (schedule_slip); run-late: the schedule R_k = R_0 + k h / factor is kept",
}


@dataclass(frozen=True)
class RealtimeOptions:
    """How to pace: ``factor`` times real time (> 0), a catch-up policy, optionally the
    master's thread pinned to one CPU and run under SCHED_FIFO at ``priority`` (1..99), and
    how to wait for the next release: ``"sleep"`` (to 1 ms before it, then spin) or
    ``"spin"`` (busy-wait the whole time: one CPU at 100 %, but nothing else runs on it
    between steps and evicts what the step needs from its caches, which made a paced step
    1.2-1.6x the unpaced one here, ``benchmarks/paced_step.py``)."""

    factor: float = 1.0
    catch_up: str = "skip"
    pin_cpu: int | None = None
    priority: int | None = None
    wait: str = "sleep"

    def validate(self) -> list[str]:
        problems = []
        if isinstance(self.factor, bool) or not isinstance(self.factor, (int, float)) \
                or not math.isfinite(self.factor) or self.factor <= 0:
            problems.append(f"realtime factor must be a finite number > 0, got {self.factor!r}")
        if self.catch_up not in CATCH_UP_POLICIES:
            problems.append(f"catch_up must be one of {', '.join(CATCH_UP_POLICIES)}, got {self.catch_up!r}")
        if self.wait not in WAIT_POLICIES:
            problems.append(f"wait must be one of {', '.join(WAIT_POLICIES)}, got {self.wait!r}")
        cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
        if self.pin_cpu is not None and self.pin_cpu not in cpus:
            problems.append(f"pin_cpu must be one of the CPUs this process may use {cpus}, got {self.pin_cpu!r}")
        if self.priority is not None and (problem := integer_problem("priority", self.priority, 1, 99,
                                                                     "(SCHED_FIFO)")):
            problems.append(problem)
        return problems

    def validate_or_raise(self) -> None:
        problems = self.validate()
        if problems:
            raise ValueError("invalid real-time options: " + "; ".join(problems))


def _percentiles(values) -> dict:
    data = np.asarray(values, dtype=float)
    if data.size == 0:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    return {"p50": float(np.percentile(data, 50)), "p99": float(np.percentile(data, 99)),
            "max": float(data.max())}


@dataclass
class RealtimeReport:
    """The statistics of one paced run (seconds; see ``DEFINITIONS``)."""

    factor: float
    catch_up: str
    steps: int
    deadline_misses: int
    lateness: dict
    step_time: dict
    wakeup_jitter: dict
    schedule_slip: float
    warmup: float              # s before the clock: instantiation, initialisation, the FMUs' warm-up
    setup: list[str] = field(default_factory=list)
    definitions: dict = field(default_factory=lambda: dict(DEFINITIONS))

    def to_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> list[str]:
        ms = lambda d: f"p50 {d['p50'] * 1e3:.3f} ms, p99 {d['p99'] * 1e3:.3f} ms, max {d['max'] * 1e3:.3f} ms"
        lines = [f"real time x{self.factor:g} (catch-up: {self.catch_up}): {self.deadline_misses} deadline "
                 f"miss(es) in {self.steps} steps; the clock started after {self.warmup:.3f} s of set-up "
                 "and warm-up",
                 f"  lateness (end of step - its deadline; 0 when on time): {ms(self.lateness)}",
                 f"  step time (the master's work per step): {ms(self.step_time)}",
                 f"  wake-up jitter (wake-up - deadline, steps that finished early): {ms(self.wakeup_jitter)}"]
        if self.catch_up == "skip":
            lines.append(f"  schedule slip (time skipped after misses): {self.schedule_slip * 1e3:.3f} ms")
        lines += [f"  {line}" for line in self.setup]
        return lines


class Pacer:
    """``start()`` when the clock starts, then ``finish_step(work_start)`` after each step's
    work: records the step and waits for the next release; ``report()`` at the end."""

    def __init__(self, step_size: float, options: RealtimeOptions, warmup: float = 0.0):
        options.validate_or_raise()
        self.options, self.period, self.warmup = options, step_size / options.factor, warmup
        self.setup: list[str] = []
        self._saved_affinity = self._saved_policy = None
        self._froze = False
        self.work, self.lateness, self.jitter = [], [], []
        self.slip = 0.0
        self.release = 0.0

    def claim_cpu(self) -> None:
        """Freeze the garbage collector's view of the set-up, pin and raise priority as asked
        (each said in ``setup``; undone by ``release_cpu``).

        ``gc.freeze`` moves every object made so far (the FMUs, their interpreters' modules,
        torch, numpy: about 2e5 here) out of the collector's generations, so a collection
        during the run scans only what the run made: the first collection after set-up took
        1.9-3.7 ms of one step, frozen 0.03 ms, and a full collection would take tens. Nothing
        is collected here (a forced collection corrupted PythonFMU's heap, see ``run``)."""
        o = self.options
        if gc.isenabled():
            gc.freeze()
            self._froze = True
            self.setup.append(f"garbage collector: the {gc.get_freeze_count()} objects of the set-up "
                              "frozen (gc.freeze), collections during the run scan only what it makes")
        if o.wait == "spin":
            self.setup.append("the master waits for each release by spinning (one CPU busy throughout)")
        if o.pin_cpu is not None:
            self._saved_affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, {o.pin_cpu})
            self.setup.append(f"master thread pinned to CPU {o.pin_cpu}")
        if o.priority is not None:
            try:
                self._saved_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(o.priority))
                self.setup.append(f"master thread under SCHED_FIFO priority {o.priority}")
            except (PermissionError, OSError) as exc:
                self._saved_policy = None
                self.setup.append(f"priority not raised (SCHED_FIFO {o.priority}: {exc.strerror or exc}); "
                                  f"running at the normal priority")

    def release_cpu(self) -> None:
        if self._froze:
            gc.unfreeze()
            self._froze = False
        if self._saved_policy is not None:
            policy, param = self._saved_policy
            os.sched_setscheduler(0, policy, param)
            self._saved_policy = None
        if self._saved_affinity is not None:
            os.sched_setaffinity(0, self._saved_affinity)
            self._saved_affinity = None

    def start(self) -> float:
        self.release = time.perf_counter()
        return self.release

    def finish_step(self, work_start: float) -> None:
        end = time.perf_counter()
        self.work.append(end - work_start)
        deadline = self.release + self.period
        late = end - deadline
        if late > 0.0:
            self.lateness.append(late)
            if self.options.catch_up == "skip":
                self.slip += late
                self.release = end
            else:
                self.release = deadline
            return
        self.lateness.append(0.0)
        if -late > SPIN + 0.001 and self.options.wait == "sleep":
            time.sleep(-late - SPIN)
        now = time.perf_counter()
        while now < deadline:
            now = time.perf_counter()
        self.jitter.append(now - deadline)
        self.release = deadline

    def report(self) -> RealtimeReport:
        lateness = np.asarray(self.lateness)
        return RealtimeReport(self.options.factor, self.options.catch_up, len(self.work),
                              int(np.count_nonzero(lateness > 0)), _percentiles(lateness),
                              _percentiles(self.work), _percentiles(self.jitter), self.slip, self.warmup,
                              list(self.setup))
