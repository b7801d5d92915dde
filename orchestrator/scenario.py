"""Scenario files: which FMUs, how they are connected, how long, what to record.

A scenario is a TOML file (or an SSP archive, see ``orchestrator.ssp``)::

    name = "pd_posture"                   # default: the file name
    description = "PD holds the wrist at zero"
    start_time = 0.0                      # s
    stop_time = 5.0                       # s
    step_size = 0.005                     # s, the communication step (200 Hz)
    seed = 0                              # given to every FMU with a 'seed' parameter
    algorithm = "gauss-seidel"            # or "jacobi"
    record = ["plant.*", "controller.tau_exo_*"]   # glob patterns; default: see below

    [fmus.plant]                          # the instance name
    fmu = "WristPlant"                    # a project FMU, or a path relative to this file
    parameters = { hand_preset = "cad" }  # parameters, or constant values of inputs

    [[connections]]
    from = "plant.*"                      # every output of plant ...
    to = "controller.*"                   # ... into the controller input of the same name

    [[connections]]
    from = "reference.ref_q_fe[*]"        # '*' matches the same text on both sides
    to = "controller.ref_q_fe[*]"

Loading checks everything and reports every problem at once (``ScenarioError``).
By default every Real, Integer and Boolean output whose name is not a preview element
(``name[k]``) is recorded, with each FMU's doStep wall time.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import re
import tomllib
from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol

from cosim_common.settings import integer_problem
from orchestrator.scenario_types import (Connection, FmuInstance, FmuInterface, ScenarioError, Scenario, Variable,
                                         read_interface, same_unit)
from orchestrator.ssp import read_ssp_definition

__all__ = ["Catalogue", "Connection", "FmuInstance", "FmuInterface", "Scenario", "ScenarioError", "Variable",
           "apply_overrides", "compact_names", "did_you_mean", "glob_regex", "load_scenario", "read_interface",
           "resolve_fmu_source", "resolve_scenario_path", "scenario_from_definition"]

ALGORITHMS = ("gauss-seidel", "jacobi")
TOP_LEVEL_KEYS = {"name", "description", "start_time", "stop_time", "step_size", "seed",
                  "algorithm", "record", "fmus", "connections"}
FMU_KEYS = {"fmu", "parameters"}
CONNECTION_KEYS = {"from", "to"}
PYTHON_TYPES = {"Real": (float, int), "Integer": (int,), "Boolean": (bool,), "String": (str,)}
RECORDABLE = ("Real", "Integer", "Boolean")

# a scenario's name becomes a folder name: one path component, nothing hidden or special
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1  # FMI 2.0 fmi2Integer


# --- loading ---------------------------------------------------------------------------

class Catalogue(Protocol):
    """Names an application lends the loader: ``fmu = "WristPlant"`` and ``tremorsim run
    pd_posture`` resolve through it. The loader itself knows only files."""

    def fmu_path(self, name: str) -> Path:
        """The .fmu file of FMU ``name`` (built if the application builds it); KeyError
        naming the known FMUs if there is none."""

    def scenario_path(self, name: str) -> Path:
        """The scenario file shipped as ``name``; KeyError naming the known ones if none."""

    def check(self, scenario: Scenario) -> tuple[list[str], list[str]]:
        """``(problems, warnings)`` the application finds in a scenario that is valid for the
        master (its signal contract: timing, wiring); problems refuse the scenario,
        warnings go with it into the run log."""


def load_scenario(source: str | Path, overrides: dict[str, Any] | None = None,
                  catalogue: Catalogue | None = None, swaps: dict[str, str] | None = None,
                  drop_missing: bool = False) -> Scenario:
    """Load a scenario from a TOML file, an SSP archive (.ssp) or an SSD file (.ssd), or,
    with a ``catalogue``, a scenario it names.

    ``overrides`` set values before validation: ``{"stop_time": 5.0}`` for a top-level key,
    ``{"plant.hand_preset": "p95_male"}`` for an FMU instance's parameter. An instance's
    ``fmu`` is a path to an .fmu file (relative to the scenario's folder) or a name the
    ``catalogue`` resolves. ``swaps`` replace instances' FMUs: ``{"plant": "WristPlantC.fmu"}``
    (a path, or a name the ``catalogue`` resolves). The parameters the new FMU lacks, and the
    connections and recorded signals of variables it lacks, are a ScenarioError listing them,
    or with ``drop_missing`` dropped and listed in the notes.
    """
    path = resolve_scenario_path(source, catalogue)
    if path.suffix in (".ssp", ".ssd"):
        definition, base = read_ssp_definition(path)
    else:
        try:
            definition = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError([f"not valid TOML: {exc}"], str(path)) from None
        definition.setdefault("name", path.stem)
        base = path.parent
    apply_overrides(definition, overrides or {}, str(path))
    notes = apply_swaps(definition, swaps or {}, drop_missing, str(path), catalogue)
    try:
        scenario = scenario_from_definition(definition, base, path, catalogue, set(overrides or ()))
    except ScenarioError as exc:
        if not overrides:
            raise
        # the file may be fine: say which values came from the caller
        given = ", ".join(f"{key}={value!r}" for key, value in overrides.items())
        raise ScenarioError(exc.problems, f"{path} with the override(s) {given}") from None
    return replace(scenario, notes=tuple(notes) + scenario.notes) if notes else scenario


def apply_swaps(definition: dict, swaps: dict[str, str], drop_missing: bool, source: str,
                catalogue: Catalogue | None = None) -> list[str]:
    """Put each swapped FMU in its instance; return the notes of what was dropped."""
    import fnmatch

    problems, notes = [], []
    fmus = definition.get("fmus", {})
    for instance, fmu in swaps.items():
        entry = fmus.get(instance)
        if not isinstance(entry, dict):
            problems.append(f"swap {instance}={fmu}: no FMU instance {instance!r}{did_you_mean(instance, fmus)}")
            continue
        try:
            interface = read_interface(resolve_fmu_source(str(fmu), Path.cwd(), catalogue))
        except (FileNotFoundError, KeyError, OSError) as exc:
            problems.append(f"swap {instance}={fmu}: {exc.args[0] if exc.args else exc}")
            continue
        entry["fmu"] = str(interface.path.resolve())
        lacking = [name for name in entry.get("parameters", {}) if name not in interface.variables]
        dead = []
        for connection in definition.get("connections", []):
            for side in ("from", "to"):
                endpoint = connection.get(side) if isinstance(connection, dict) else None
                if isinstance(endpoint, str) and endpoint.split(".", 1)[0] == instance and "." in endpoint:
                    pattern = endpoint.split(".", 1)[1]
                    if not fnmatch.filter(interface.variables, pattern):
                        dead.append(connection)
        record = definition.get("record")
        unrecorded = [r for r in record if isinstance(r, str) and r.split(".", 1)[0] == instance and "." in r
                      and not fnmatch.filter(interface.variables, r.split(".", 1)[1])] if isinstance(record, list) else []
        what = [f"parameter(s) {', '.join(lacking)}"] if lacking else []
        if unrecorded:
            what.append(f"recorded signal(s) {', '.join(unrecorded)}")
        if dead:
            what.append("connection(s) " + ", ".join(f"{c['from']} -> {c['to']}" for c in dead))
        if not what:
            continue
        if not drop_missing:
            problems.append(f"swap {instance}={fmu}: {interface.model_name} has no variable for the "
                            f"{' and the '.join(what)}; drop them with --drop-missing (check that the "
                            "scenario still means what it says without them)")
            continue
        for name in lacking:
            del entry["parameters"][name]
        definition["connections"] = [c for c in definition.get("connections", []) if c not in dead]
        if unrecorded:
            definition["record"] = [r for r in record if r not in unrecorded]
        notes.append(f"{instance}: swapped to {interface.path.name}, which lacks them: dropped the "
                     + " and the ".join(what))
    if problems:
        raise ScenarioError(problems, source)
    return notes


def apply_overrides(definition: dict, overrides: dict[str, Any], source: str) -> None:
    problems = []
    for key, value in overrides.items():
        if "." not in key:
            definition[key] = value  # unknown keys are reported by the validation
            continue
        instance, parameter = key.split(".", 1)
        entry = definition.get("fmus", {}).get(instance)
        if not isinstance(entry, dict):
            problems.append(f"override {key!r}: no FMU instance {instance!r}"
                            f"{did_you_mean(instance, definition.get('fmus', {}))}")
            continue
        entry.setdefault("parameters", {})[parameter] = value
    if problems:
        raise ScenarioError(problems, source)


def resolve_scenario_path(source: str | Path, catalogue: Catalogue | None = None) -> Path:
    """``source`` itself if it names a .toml, .ssp or .ssd file, else the ``catalogue``'s
    scenario of that name."""
    path = Path(source)
    if path.suffix in (".toml", ".ssp", ".ssd"):
        if not path.exists():
            raise ScenarioError([f"no such scenario file: {path}"], str(path))
        return path
    if catalogue is None:
        raise ScenarioError([f"{source!r} is not a scenario file (.toml, .ssp, .ssd)"], str(source))
    try:
        return catalogue.scenario_path(str(source))
    except KeyError as exc:
        raise ScenarioError([f"{source!r} is neither a scenario file (.toml, .ssp, .ssd) nor "
                             f"{exc.args[0] if exc.args else 'a known scenario'}"], str(source)) from None


def scenario_from_definition(definition: dict, base: Path, source_file: Path | None = None,
                             catalogue: Catalogue | None = None, overridden: set[str] = frozenset()) -> Scenario:
    """Validate a parsed scenario and resolve its FMUs (paths, or names through
    ``catalogue``); every problem is reported at once. ``overridden`` names the
    ``instance.parameter`` keys the caller set (their problems say so)."""
    label = str(source_file) if source_file else "scenario"
    problems: list[str] = []
    notes: list[str] = []
    for key in sorted(set(definition) - TOP_LEVEL_KEYS):
        problems.append(f"unknown key {key!r}; allowed: {', '.join(sorted(TOP_LEVEL_KEYS))}")

    start = _number(definition, "start_time", 0.0, problems)
    stop = _number(definition, "stop_time", None, problems)
    step = _number(definition, "step_size", 0.005, problems)
    if step is not None and step <= 0:
        problems.append(f"step_size must be > 0 s, got {step!r}")
    if None not in (start, stop, step) and step > 0:
        if stop <= start:
            problems.append(f"stop_time must be > start_time ({start!r} s), got {stop!r}")
        elif abs((stop - start) / step - round((stop - start) / step)) > 1e-9 * max(1.0, (stop - start) / step):
            problems.append(f"stop_time - start_time ({stop - start!r} s) must be a whole number of "
                            f"steps of {step!r} s")
    name = definition.get("name", "scenario")
    if not isinstance(name, str) or not SAFE_NAME.fullmatch(name):
        problems.append(f"name must be 1-100 letters, digits, '_', '-' or '.', starting with a letter "
                        f"or digit (it names the run folder runs/<name>), got {name!r}")
    seed = definition.get("seed", 0)
    if problem := integer_problem("seed", seed, 0, INT32_MAX):
        problems.append(problem)
    algorithm = definition.get("algorithm", "gauss-seidel")
    if algorithm not in ALGORITHMS:
        problems.append(f"algorithm must be one of {', '.join(ALGORITHMS)}, got {algorithm!r}")

    instances = _instances(definition.get("fmus"), base, catalogue, problems, overridden)
    by_name = {i.name: i for i in instances}
    # an instance whose FMU could not be read is reported once, not again by each use of it
    unreadable = set(definition.get("fmus") or {}) - set(by_name) if isinstance(definition.get("fmus"), dict) else set()
    connections = _connections(definition.get("connections", []), by_name, problems, notes, unreadable)
    _check_inputs_fed_once(connections, instances, problems)
    record = _record(definition.get("record"), by_name, problems, unreadable)
    for inst in instances:
        fed = {c.input for c in connections if c.target == inst.name} | set(inst.parameters)
        free = [v.name for v in inst.interface.inputs() if v.name not in fed]
        if free:
            notes.append(f"{inst.name}: {len(free)} unconnected input(s) keep their start values: "
                         + ", ".join(compact_names(free)))
    if problems:
        raise ScenarioError(problems, label)
    scenario = Scenario(name, str(definition.get("description", "")),
                        float(start), float(stop), float(step), int(seed), algorithm, tuple(instances),
                        tuple(connections), tuple(record), tuple(notes), source_file=source_file,
                        definition=definition)
    if catalogue is None:
        return scenario
    problems, warnings = catalogue.check(scenario)
    if problems:
        raise ScenarioError(problems, label)
    return dataclasses.replace(scenario, warnings=tuple(warnings))


def _number(definition, key, default, problems):
    value = definition.get(key, default)
    if value is None:
        problems.append(f"{key} is required (s)")
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        problems.append(f"{key} must be a finite number (s), got {value!r}")
        return None
    return float(value)


def _instances(fmus, base: Path, catalogue: Catalogue | None, problems: list[str],
               overridden: set[str] = frozenset()) -> list[FmuInstance]:
    if not isinstance(fmus, dict) or not fmus:
        problems.append("[fmus] must define at least one FMU instance, e.g. [fmus.plant] fmu = \"WristPlant\"")
        return []
    instances = []
    for name, entry in fmus.items():
        where = f"fmus.{name}"
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            problems.append(f"{where}: instance names must be identifiers (letters, digits, _)")
        if not isinstance(entry, dict):
            problems.append(f"{where} must be a table with 'fmu' and optional 'parameters'")
            continue
        for key in sorted(set(entry) - FMU_KEYS):
            problems.append(f"{where}: unknown key {key!r}; allowed: fmu, parameters")
        source = entry.get("fmu")
        if not isinstance(source, str):
            problems.append(f"{where}.fmu must name a project FMU or a path to an .fmu file")
            continue
        try:
            path = resolve_fmu_source(source, base, catalogue)
            interface = read_interface(path)
        except (FileNotFoundError, KeyError, OSError) as exc:
            problems.append(f"{where}.fmu: {exc.args[0] if exc.args else exc}")
            continue
        except Exception as exc:  # a corrupt archive or model description
            problems.append(f"{where}.fmu: cannot read {source}: {exc}")
            continue
        if not interface.fmi_version.startswith(("2.", "3.")):
            problems.append(f"{where}: FMI {interface.fmi_version} FMUs are not supported "
                            "(this master runs FMI 2.0 and 3.0 co-simulation FMUs)")
            continue
        if not interface.model_identifier:
            problems.append(f"{where}: {path.name} is not a co-simulation FMU")
            continue
        parameters = entry.get("parameters", {})
        if not isinstance(parameters, dict):
            problems.append(f"{where}.parameters must be a table of name = value")
            parameters = {}
        _check_parameters(where, interface, parameters, problems, {k.split(".", 1)[1] for k in overridden
                                                                   if k.split(".", 1)[0] == name})
        instances.append(FmuInstance(name, source, interface, dict(parameters)))
    return instances


def resolve_fmu_source(source: str, base: Path, catalogue: Catalogue | None = None) -> Path:
    """A path to an .fmu (relative to the scenario's folder), or a name the ``catalogue``
    resolves."""
    if source.endswith(".fmu"):
        path = (base / source) if not Path(source).is_absolute() else Path(source)
        if not path.exists():
            raise FileNotFoundError(f"no such FMU file: {path}")
        return path
    if catalogue is None:
        raise FileNotFoundError(f"{source!r} is not a path to an .fmu file (no FMU catalogue resolves names here)")
    return catalogue.fmu_path(source)


def compact_names(names: list[str]) -> list[str]:
    """Preview elements written as ranges: ``x[1], x[2], .., x[20]`` -> ``x[1..20]``."""
    groups: dict[str, list[int]] = {}
    order: list[str] = []
    for name in names:
        m = re.fullmatch(r"(.+)\[(\d+)\]", name)
        key = m.group(1) if m else name
        if key not in groups:
            groups[key] = []
            order.append(key)
        if m:
            groups[key].append(int(m.group(2)))
    out = []
    for key in order:
        indices = groups[key]
        if not indices:
            out.append(key)
        elif indices == list(range(indices[0], indices[0] + len(indices))) and len(indices) > 1:
            out.append(f"{key}[{indices[0]}..{indices[-1]}]")
        else:
            out += [f"{key}[{i}]" for i in indices]
    return out


def glob_regex(pattern: str, capture: bool = False) -> re.Pattern:
    """``*`` matches any text; everything else (brackets of preview names too) is literal."""
    star = "(.*)" if capture else ".*"
    return re.compile(re.escape(pattern).replace(r"\*", star) + r"\Z")


def did_you_mean(name: str, candidates) -> str:
    """`` (did you mean ...?)`` with the near names among ``candidates``: close spellings, else
    the names that contain ``name`` as a part (``kp`` -> ``pd_kp_rud``)."""
    candidates = list(candidates)
    close = difflib.get_close_matches(name, candidates, n=3)
    if not close and len(name) >= 2:
        parts = re.compile(rf"(^|[_.\[]){re.escape(name)}($|[_.\]])", re.IGNORECASE)
        close = [c for c in candidates if parts.search(c)][:4]
    return f" (did you mean {', '.join(close)}?)" if close else ""


def _check_parameters(where: str, interface: FmuInterface, parameters: dict, problems: list[str],
                      overridden: set[str] = frozenset()) -> None:
    for name, value in parameters.items():
        if name in overridden:
            where_ = f"override {where.removeprefix('fmus.')}.{name}"
        else:
            where_ = f"{where}.parameters"
        _check_parameter(where_, interface, name, value, problems)


def _check_parameter(where: str, interface: FmuInterface, name: str, value, problems: list[str]) -> None:
    var = interface.variables.get(name)
    if var is None:
        problems.append(f"{where}: {interface.model_name} has no variable {name!r}"
                        f"{did_you_mean(name, interface.variables)}")
    elif var.causality not in ("parameter", "input"):
        problems.append(f"{where}: {name} is an {var.causality}, only parameters and inputs can be set")
    elif not isinstance(value, PYTHON_TYPES.get(var.type, ())) or (var.type != "Boolean" and isinstance(value, bool)):
        allowed = " (true or false)" if var.type == "Boolean" else ""
        problems.append(f"{where}: {name} is {var.type}{allowed}, got {type(value).__name__} {value!r}")
    elif var.type == "Integer" and not INT32_MIN <= value <= INT32_MAX:
        problems.append(f"{where}: {name} is a 32-bit Integer, in [{INT32_MIN}, {INT32_MAX}], got {value!r}")
    elif var.type == "Real" and not _finite(value):
        problems.append(f"{where}: {name} must be a finite number, got {value!r}")


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except OverflowError:  # an integer beyond the float range
        return False


def _split(endpoint, where: str, problems: list[str]) -> tuple[str, str] | None:
    if not isinstance(endpoint, str) or "." not in endpoint:
        problems.append(f"{where}: endpoints are written 'instance.variable', got {endpoint!r}")
        return None
    instance, variable = endpoint.split(".", 1)
    return instance, variable


def _connections(entries, instances: dict[str, FmuInstance], problems, notes,
                 unreadable: set[str] = frozenset()) -> list[Connection]:
    if not isinstance(entries, list):
        problems.append("connections must be an array of tables [[connections]] with 'from' and 'to'")
        return []
    found: list[Connection] = []
    for n, entry in enumerate(entries, 1):
        where = f"connection {n}"
        if not isinstance(entry, dict):
            problems.append(f"{where} must be a table with 'from' and 'to'")
            continue
        for key in sorted(set(entry) - CONNECTION_KEYS):
            problems.append(f"{where}: unknown key {key!r}; allowed: from, to")
        ends = [_split(entry.get(k), f"{where}.{k}", problems) for k in ("from", "to")]
        if None in ends:
            continue
        (src, out_pattern), (dst, in_pattern) = ends
        missing = [i for i in (src, dst) if i not in instances]
        for inst in missing:
            if inst not in unreadable:
                problems.append(f"{where}: no FMU instance {inst!r}{did_you_mean(inst, instances)}")
        if missing:
            continue
        where = f"{where} ({entry['from']} -> {entry['to']})"
        pairs = _expand(out_pattern, in_pattern, instances[src], instances[dst], where, problems, notes)
        for output, input_ in pairs:
            _check_pair(instances[src], output, instances[dst], input_, where, problems)
            found.append(Connection(src, output, dst, input_))
    return found


def _expand(out_pattern, in_pattern, src: FmuInstance, dst: FmuInstance, where, problems, notes):
    if out_pattern.count("*") != in_pattern.count("*") or out_pattern.count("*") > 1:
        problems.append(f"{where}: use one '*' on both sides or none")
        return []
    if "*" not in out_pattern:
        return [(out_pattern, in_pattern)]
    regex = glob_regex(out_pattern, capture=True)
    matched, pairs = [], []
    for var in src.interface.outputs():
        m = regex.match(var.name)
        if m:
            matched.append(var.name)
            target = in_pattern.replace("*", m.group(1))
            if target in dst.interface.variables and dst.interface.variables[target].causality == "input":
                pairs.append((var.name, target))
    if not pairs:
        problems.append(f"{where}: the pattern connects nothing (outputs matched: {len(matched)}, "
                        f"none has a matching input in {dst.name})")
    elif len(pairs) < len(matched):
        notes.append(f"{where}: {len(pairs)} connection(s); {len(matched) - len(pairs)} matching "
                     f"output(s) have no input of that name in {dst.name}")
    return pairs


def _check_pair(src: FmuInstance, output: str, dst: FmuInstance, input_: str, where, problems) -> None:
    out_var = src.interface.variables.get(output)
    in_var = dst.interface.variables.get(input_)
    if out_var is None:
        problems.append(f"{where}: {src.name} ({src.interface.model_name}) has no variable {output!r}"
                        f"{did_you_mean(output, src.interface.variables)}")
    elif out_var.causality != "output":
        problems.append(f"{where}: {src.name}.{output} is an {out_var.causality}, not an output")
    if in_var is None:
        problems.append(f"{where}: {dst.name} ({dst.interface.model_name}) has no variable {input_!r}"
                        f"{did_you_mean(input_, dst.interface.variables)}")
    elif in_var.causality != "input":
        problems.append(f"{where}: {dst.name}.{input_} is an {in_var.causality}, not an input")
    if out_var is None or in_var is None:
        return
    if out_var.type != in_var.type:
        problems.append(f"{where}: type mismatch, {out_var.type} output into {in_var.type} input")
    elif out_var.type != "Real":
        problems.append(f"{where}: only Real variables can be connected, got {out_var.type}")
    if out_var.unit and in_var.unit and not same_unit(src.interface, out_var.unit, dst.interface, in_var.unit):
        problems.append(f"{where}: unit mismatch, {out_var.unit} output into {in_var.unit} input "
                        "(not the same base units)")


def _check_inputs_fed_once(connections: list[Connection], instances, problems) -> None:
    feeders: dict[tuple[str, str], list[str]] = {}
    for c in connections:
        feeders.setdefault((c.target, c.input), []).append(f"{c.source}.{c.output}")
    for inst in instances:
        for name in inst.parameters:
            if (inst.name, name) in feeders:
                feeders[(inst.name, name)].append("a constant in its parameters")
    for (target, input_), sources in feeders.items():
        if len(sources) > 1:
            problems.append(f"input {target}.{input_} is fed twice: by {' and by '.join(sources)}")


def _record(patterns, instances: dict[str, FmuInstance], problems, unreadable: set[str] = frozenset()) -> list[str]:
    if patterns is None:
        return [f"{i.name}.{v.name}" for i in instances.values() for v in i.interface.outputs()
                if v.type in RECORDABLE and not v.name.endswith("]")]
    if not isinstance(patterns, list) or not all(isinstance(p, str) for p in patterns):
        problems.append("record must be a list of 'instance.variable' patterns")
        return []
    chosen: list[str] = []
    for pattern in patterns:
        if "." not in pattern:
            problems.append(f"record: {pattern!r} must be written 'instance.variable'")
            continue
        inst_pattern, var_pattern = pattern.split(".", 1)
        inst_regex, var_regex = glob_regex(inst_pattern), glob_regex(var_pattern)
        hits = [f"{i.name}.{v.name}" for i in instances.values() if inst_regex.match(i.name)
                for v in i.interface.variables.values()
                if v.causality == "output" and v.type in RECORDABLE and var_regex.match(v.name)]
        if not hits and not any(inst_regex.match(name) for name in unreadable):
            problems.append(f"record: {pattern!r} matches no Real, Integer or Boolean output")
        chosen += [h for h in hits if h not in chosen]
    return chosen
