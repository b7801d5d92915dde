"""Facades of the test FMUs: a PD law, a gain, and an FMU that fails at a given time."""
from __future__ import annotations

from dataclasses import dataclass

from cosim_common.contract import AXES, STATE_NAMES
from cosim_common.fmi_facade import CosimFacade, Var


@dataclass
class PdLaw:
    """tau = kp (q_ref - q) - kd dq + tau_ff per axis (N*m); the core the tests also call."""

    kp: float = 5.0
    kd: float = 0.3
    q_ref: tuple[float, float] = (0.0, 0.0)
    tau_ff: tuple[float, float] = (0.0, 0.0)

    def make_step(self, t, state) -> tuple[float, float]:
        return tuple(self.kp * (self.q_ref[i] - state[i]) - self.kd * state[2 + i] + self.tau_ff[i]
                     for i in range(2))


class TestPdControllerFacade(CosimFacade):
    description = "test PD controller (tremor-cosim tests)"
    VARIABLES = (
        *(Var(name, "input", 0.0, "rad" if name.startswith("q") else "rad/s") for name in STATE_NAMES),
        *(Var(f"tau_exo_{a}", "output", 0.0, "N.m", feedthrough=None) for a in AXES),
        Var("kp", "parameter", 5.0, "N.m/rad"), Var("kd", "parameter", 0.3, "N.m.s/rad"),
        *(Var(f"q_ref_{a}", "parameter", 0.0, "rad") for a in AXES),
        *(Var(f"tau_ff_{a}", "parameter", 0.0, "N.m") for a in AXES),
    )

    def make_core(self):
        v = self.values
        return PdLaw(v["kp"], v["kd"], (v["q_ref_rud"], v["q_ref_fe"]), (v["tau_ff_rud"], v["tau_ff_fe"]))

    def evaluate(self, current_time):
        tau = self.core.make_step(current_time, [self.values[n] for n in STATE_NAMES])
        self.values["tau_exo_rud"], self.values["tau_exo_fe"] = tau

    def step(self, current_time, step_size):
        pass


class TestGainFacade(CosimFacade):
    description = "test gain y = k*u, with an Integer and a Boolean output (tremor-cosim tests)"
    VARIABLES = (Var("u", "input", 0.0, "1"), Var("y", "output", 0.0, "1", feedthrough=None),
                 Var("steps", "output", 0, "", "doStep calls so far", feedthrough=()),
                 Var("negative", "output", False, "", "y < 0", feedthrough=None),
                 Var("k", "parameter", 1.0, "1"))

    def make_core(self):
        return self.values["k"]

    def evaluate(self, current_time):
        v = self.values
        v["y"] = self.core * v["u"]
        v["negative"] = v["y"] < 0

    def step(self, current_time, step_size):
        self.values["steps"] += 1


class TestFailingFacade(CosimFacade):
    description = "test FMU that fails from fail_time on (tremor-cosim tests)"
    VARIABLES = (Var("u", "input", 0.0, "1"), Var("y", "output", 0.0, "1", feedthrough=()),
                 Var("fail_time", "parameter", 1.0, "s"))

    def make_core(self):
        return self.values["fail_time"]

    def step(self, current_time, step_size):
        if current_time >= self.core - 1e-12:
            raise ValueError(f"deliberate failure at t = {current_time:g} s (fail_time = {self.core:g} s)")
        self.values["y"] = self.values["u"]
