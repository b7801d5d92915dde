"""The master's view of a scenario: its FMUs' interfaces, instances, connections and times.

``orchestrator.scenario`` builds these from a TOML file (or ``orchestrator.ssp`` from an SSP
archive); ``orchestrator.master`` runs them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# FMI 3.0 types as the master handles them (FMI 2.0 names)
FMI3_KINDS = {"Float64": "Real", "Int32": "Integer"}


class ScenarioError(ValueError):
    """The scenario is invalid; ``problems`` lists every problem found."""

    def __init__(self, problems: list[str], source: str):
        self.problems = list(problems)
        self.source = source
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{source}: {len(self.problems)} problem(s):\n{lines}")


@dataclass(frozen=True)
class Variable:
    """One FMU variable as the master sees it."""

    name: str
    value_reference: int
    causality: str
    type: str
    unit: str
    start: Any
    feedthrough: bool  # outputs: depends directly on an input within a step; inputs: an output depends on it so


@dataclass(frozen=True)
class FmuInterface:
    """What the master needs from one FMU's model description."""

    path: Path
    model_name: str
    fmi_version: str
    guid: str
    model_identifier: str
    variables: dict[str, Variable]
    # unit name -> (exponents of kg, m, s, A, K, mol, cd, rad; factor, offset), from the
    # model description's UnitDefinitions
    unit_bases: dict[str, tuple] = field(default_factory=dict)

    def outputs(self) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == "output"]

    def inputs(self) -> list[Variable]:
        return [v for v in self.variables.values() if v.causality == "input"]


@dataclass(frozen=True)
class FmuInstance:
    """An FMU instance of the scenario."""

    name: str
    source: str       # as written in the scenario (project name or path)
    interface: FmuInterface
    parameters: dict[str, Any]


@dataclass(frozen=True)
class Connection:
    source: str   # instance
    output: str
    target: str   # instance
    input: str

    def __str__(self) -> str:
        return f"{self.source}.{self.output} -> {self.target}.{self.input}"


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    start_time: float
    stop_time: float
    step_size: float
    seed: int
    algorithm: str
    instances: tuple[FmuInstance, ...]
    connections: tuple[Connection, ...]
    record: tuple[str, ...]          # "instance.variable"
    notes: tuple[str, ...] = ()      # facts for the run log (unconnected inputs, skips)
    source_file: Path | None = None
    definition: dict = field(default_factory=dict)  # the parsed file, for the run metadata
    warnings: tuple[str, ...] = ()   # what the catalogue's checks found suspicious (run log, CLI)

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step_size))

    def instance(self, name: str) -> FmuInstance:
        return next(i for i in self.instances if i.name == name)


def read_interface(path: Path) -> FmuInterface:
    """Read an FMU's model description into the master's view of it."""
    from fmpy import read_model_description

    md = read_model_description(str(path))
    feedthrough = {u.variable.name for u in md.outputs if u.dependencies is None or u.dependencies}
    if any(u.dependencies is None for u in md.outputs):   # no list: on every input
        feedthrough |= {v.name for v in md.modelVariables if v.causality == "input"}
    else:
        feedthrough |= {d.name for u in md.outputs for d in u.dependencies}
    variables = {}
    for v in md.modelVariables:
        variables[v.name] = Variable(v.name, v.valueReference, v.causality, FMI3_KINDS.get(v.type, v.type),
                                     v.unit or (v.declaredType.unit if v.declaredType else "") or "",
                                     v.start, v.name in feedthrough)
    identifier = md.coSimulation.modelIdentifier if md.coSimulation else ""
    unit_bases = {}
    for unit in getattr(md, "unitDefinitions", None) or []:
        base = unit.baseUnit
        if base is not None:
            unit_bases[unit.name] = tuple(getattr(base, k, 0) or 0 for k in BASE_UNIT_KEYS) + (
                float(getattr(base, "factor", 1.0) or 1.0), float(getattr(base, "offset", 0.0) or 0.0))
    return FmuInterface(Path(path), md.modelName, md.fmiVersion, md.guid, identifier, variables, unit_bases)


BASE_UNIT_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_base(interface: FmuInterface, unit: str) -> tuple | None:
    """The base units of ``unit`` as ``interface`` defines them, else as this project
    spells SI units (``N.m``, also written ``N*m``), else None (unknown)."""
    if unit in interface.unit_bases:
        return interface.unit_bases[unit]
    from cosim_common.fmu_build import UNIT_BASE

    known = UNIT_BASE.get(unit) or UNIT_BASE.get(unit.replace("*", "."))
    if known is None:
        return None
    return tuple(known.get(k, 0) for k in BASE_UNIT_KEYS) + (1.0, 0.0)


def same_unit(a: FmuInterface, unit_a: str, b: FmuInterface, unit_b: str) -> bool:
    """Equal names, or the same base units (``N*m`` and ``N.m``: kg m^2 s^-2)."""
    if unit_a == unit_b:
        return True
    base_a, base_b = unit_base(a, unit_a), unit_base(b, unit_b)
    return base_a is not None and base_a == base_b
