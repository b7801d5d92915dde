"""Package a tremor-cosim facade script as a standard-compliant FMI 2.0 co-simulation FMU.

PythonFMU does the packaging; this module then

* rewrites ``modelDescription.xml`` from the facade's ``Var`` table: units with their
  ``UnitDefinitions``, a ``ModelStructure`` whose ``Outputs`` state direct feedthrough and
  whose ``InitialUnknowns`` list every output (stock PythonFMU omits them, which
  ``fmpy validate`` rejects), and a ``DefaultExperiment`` at 200 Hz;
* on Linux, compiles ``fmi2_status_shim.c`` as the FMU binary in front of the stock
  PythonFMU binary so errors are reported as fmi2Error (see the C file for why);
* stores a hash of the sources in ``resources/tremorcosim_build.json`` so a build is
  redone only when a source changed.

Isolation: PythonFMU runs every FMU of a process in one interpreter with one module cache,
so FMUs carrying the same package names would share (or lose) each other's code. An FMU
therefore carries its project code under a package of its own,
``tremorcosim_<fmu>_<build hash>`` (its imports rewritten to it), and only the modules its
script can reach by import (no CLIs, studies or plotting). Its script loads that package
from its own resources folder; a later instance of the same build unpacked elsewhere points
that package at its own folder (same code; the files of the newest copy).
"""
from __future__ import annotations

import ast
import hashlib
import importlib.util
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from cosim_common.fmi_facade import Var

BUILD_INFO = "resources/tremorcosim_build.json"
SHIM_SOURCE = Path(__file__).with_name("fmi2_status_shim.c")
COMMUNICATION_STEP = 0.005  # s, 200 Hz

# FMI 2.0 unit name -> exponents of the SI base units (and rad)
UNIT_BASE = {
    "1": {},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "m": {"m": 1},
    "m/s2": {"m": 1, "s": -2},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "rad/s3": {"rad": 1, "s": -3},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad": {"kg": 1, "m": 2, "rad": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
}


class FmuBuildError(RuntimeError):
    """The FMU could not be built."""


@dataclass(frozen=True)
class FmuSpec:
    """One FMU of the project.

    Attributes:
        name: model identifier and file stem (``WristPlant`` -> ``WristPlant.fmu``).
        script: the facade script (a module name unique to this project).
        packages: package directories carried in the FMU's resources.
    """

    name: str
    script: Path
    packages: tuple[Path, ...]


@dataclass(frozen=True)
class BuildResult:
    path: Path
    rebuilt: bool
    status_shim: bool


def source_hash(spec: FmuSpec) -> str:
    """SHA-256 over the script, the carried packages' sources and the tool versions."""
    import pythonfmu

    digest = hashlib.sha256()
    files = [spec.script, SHIM_SOURCE]
    for package in spec.packages:
        files += sorted(p for p in Path(package).rglob("*")
                        if p.is_file() and p.suffix in (".py", ".c", ".pt") and "__pycache__" not in p.parts)
    for path in files:
        digest.update(str(Path(path).name).encode())
        digest.update(Path(path).read_bytes())
    digest.update(f"pythonfmu {pythonfmu.__version__}".encode())
    return digest.hexdigest()


def read_build_info(fmu_path: Path) -> dict | None:
    try:
        with zipfile.ZipFile(fmu_path) as archive:
            return json.loads(archive.read(BUILD_INFO))
    except (OSError, KeyError, zipfile.BadZipFile, json.JSONDecodeError):
        return None


def build_fmu(spec: FmuSpec, dest_dir: Path, force: bool = False) -> BuildResult:
    """Build ``spec`` into ``dest_dir/<name>.fmu`` unless it is up to date (or ``force``)."""
    from pythonfmu import FmuBuilder

    dest_dir = Path(dest_dir)
    target = dest_dir / f"{spec.name}.fmu"
    digest = source_hash(spec)
    info = read_build_info(target)
    if not force and info is not None and info.get("source_hash") == digest:
        return BuildResult(target, rebuilt=False, status_shim=bool(info.get("status_shim")))
    dest_dir.mkdir(parents=True, exist_ok=True)
    facade = _load_facade(spec)
    saved_path, saved_modules = list(sys.path), set(sys.modules)
    with tempfile.TemporaryDirectory(prefix="tremorcosim_build_") as tmp:
        tmp = Path(tmp)
        script, package = stage_isolated_sources(spec, namespace(spec, digest), tmp / "stage")
        try:
            stock = FmuBuilder.build_FMU(script, dest=tmp / "stock", project_files=[package])
        except Exception as exc:
            raise FmuBuildError(f"PythonFMU could not package {spec.script}: {exc}") from exc
        finally:
            sys.path[:] = saved_path
            # PythonFMU imported the staged copy, which is deleted with this folder: forget
            # it, or a later instantiation in this process would find the stale module (the
            # modules of an instance of this build already running stay)
            for module in [m for m in set(sys.modules) - saved_modules if m.startswith(namespace(spec, digest))]:
                del sys.modules[module]
        shim = _compile_status_shim(tmp, _stock_guid(Path(stock)))
        # a partial file of its own, so concurrent builds never write into each other's
        handle, partial = tempfile.mkstemp(prefix=f".{spec.name}.", suffix=".fmu.partial", dir=dest_dir)
        os.close(handle)
        partial = Path(partial)
        try:
            _rewrite(Path(stock), partial, facade, spec, shim, digest)
            os.replace(partial, target)
        finally:
            partial.unlink(missing_ok=True)
    return BuildResult(target, rebuilt=True, status_shim=shim is not None)


def namespace(spec: FmuSpec, digest: str) -> str:
    """The package name of ``spec``'s code in the FMU: unique to the FMU and the build."""
    return f"tremorcosim_{spec.name.lower()}_{digest[:12]}"


def carried_files(spec: FmuSpec) -> dict[Path, Path]:
    """Source file -> path inside the namespace package: the modules the script reaches by
    import (at module level or inside functions), their packages' ``__init__.py``, and the
    data files beside them (e.g. shipped network checkpoints, C sources compiled at run time;
    not the status shim's source, which is built into the FMU's binary)."""
    roots = {Path(p).name: Path(p) for p in spec.packages}
    found: dict[Path, Path] = {}
    todo = [Path(spec.script)]
    while todo:
        path = todo.pop()
        for module in _imported_modules(path, roots):
            parts = module.split(".")
            base = roots[parts[0]].parent
            for depth in range(1, len(parts) + 1):
                rel = Path(*parts[:depth])
                for candidate in (base / rel / "__init__.py", (base / rel).with_suffix(".py")):
                    if candidate.is_file() and candidate not in found and candidate != Path(spec.script):
                        found[candidate] = candidate.relative_to(base)
                        todo.append(candidate)
    for package_init in [p for p in found if p.name == "__init__.py"]:
        for data in package_init.parent.iterdir():
            if data.is_file() and data.suffix not in (".py", ".pyc") and data != SHIM_SOURCE:
                found[data] = data.relative_to(roots[found[package_init].parts[0]].parent)
    return found


def _import_nodes(statements, module_level: bool):
    """Import statements among ``statements``: all of them, or (``module_level``) those
    that run when the module is imported (not inside functions)."""
    for node in statements:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if not module_level:
                yield from _import_nodes(node.body, module_level)
        else:
            for field in ("body", "orelse", "finalbody", "handlers"):
                yield from _import_nodes(getattr(node, field, []), module_level)


def _imported_modules(path: Path, roots: dict[str, Path], module_level: bool = False,
                      third_party: set[str] | None = None) -> set[str]:
    """Project modules (and names that may be submodules) imported in ``path`` (anywhere,
    or only at module level); the top-level names of other non-stdlib imports are added to
    ``third_party``."""
    tree = ast.parse(path.read_text(), str(path))
    package = None
    for root in roots.values():
        if Path(path).is_relative_to(root.parent) and Path(path).relative_to(root.parent).parts[0] in roots:
            rel = Path(path).relative_to(root.parent)
            package = ".".join(rel.parts[:-1] if rel.name != "__init__.py" else rel.parts[:-1])
    modules = set()
    for node in _import_nodes(tree.body, module_level):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        else:
            base = node.module or ""
            if node.level:
                if not package:
                    continue
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            names = [base] + [f"{base}.{alias.name}" for alias in node.names]
        modules.update(n for n in names if n and n.split(".")[0] in roots)
        if third_party is not None and not getattr(node, "level", 0):
            third_party.update(t for t in (n.split(".")[0] for n in names if n)
                               if t not in roots and t not in sys.stdlib_module_names and t != "pythonfmu")
    return modules


def requirements(spec: FmuSpec) -> tuple[dict[str, str], list[str]]:
    """The installed distributions the FMU's code imports (name -> version, the build's),
    and the names among them imported when the FMU is instantiated (module level, from the
    script on)."""
    from importlib import metadata

    roots = {Path(p).name: Path(p) for p in spec.packages}
    everywhere: set[str] = set()
    for path in [Path(spec.script), *carried_files(spec)]:
        if path.suffix == ".py":
            _imported_modules(path, roots, third_party=everywhere)
    at_import: set[str] = set()
    seen, todo = set(), [Path(spec.script)]
    while todo:
        path = todo.pop()
        for module in _imported_modules(path, roots, module_level=True, third_party=at_import):
            parts = module.split(".")
            base = roots[parts[0]].parent
            for depth in range(1, len(parts) + 1):
                for candidate in (base / Path(*parts[:depth]) / "__init__.py",
                                  (base / Path(*parts[:depth])).with_suffix(".py")):
                    if candidate.is_file() and candidate not in seen:
                        seen.add(candidate)
                        todo.append(candidate)
    distributions = metadata.packages_distributions()
    project = set(distributions.get("cosim_common", []))  # this project, when installed
    pins, checked = {}, []
    for top in sorted(everywhere):
        for dist in (d for d in distributions.get(top, []) if d not in project):
            pins[dist] = metadata.version(dist)
            if top in at_import and dist not in checked:
                checked.append(dist)
    return pins, checked


_IMPORT = r"^(\s*)(from|import)(\s+)({names})(?=[\s.])"


def rewrite_imports(source: str, tops, ns: str) -> str:
    """``source`` with every absolute import of a package in ``tops`` moved under ``ns``."""
    pattern = re.compile(_IMPORT.format(names="|".join(map(re.escape, tops))), re.MULTILINE)
    bare = [m.group(0) for m in pattern.finditer(source) if m.group(2) == "import"]
    if bare:
        raise FmuBuildError(f"write 'from package.module import name', not {bare[0].strip()!r}: "
                            "the FMU moves its packages under a namespace of its own")
    return pattern.sub(lambda m: f"{m.group(1)}from{m.group(3)}{ns}.{m.group(4)}", source)


_SCRIPT_PREAMBLE = '''
# Generated by cosim_common.fmu_build: load this FMU's own copy of the project code (the
# package {ns} beside this file, unless this build's code is loaded already; each new
# instance points it at its own resources folder, see cosim_common.fmi_facade).
import importlib.util as _util, os as _os, sys as _sys
_NS = "{ns}"
_HERE = _os.path.join(_os.path.dirname(_os.path.abspath(__file__)), _NS)
if _NS not in _sys.modules:
    _spec = _util.spec_from_file_location(_NS, _os.path.join(_HERE, "__init__.py"),
                                          submodule_search_locations=[_HERE])
    _sys.modules[_NS] = _util.module_from_spec(_spec)
    _spec.loader.exec_module(_sys.modules[_NS])
'''


def stage_isolated_sources(spec: FmuSpec, ns: str, stage: Path) -> tuple[Path, Path]:
    """Write the FMU's script and its namespace package into ``stage``; return both paths."""
    tops = [Path(p).name for p in spec.packages]
    package = stage / ns
    package.mkdir(parents=True)
    (package / "__init__.py").write_text(f'"""tremor-cosim code carried by {spec.name}.fmu (this build only)."""\n')
    for source, rel in carried_files(spec).items():
        target = package / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.suffix == ".py":
            target.write_text(rewrite_imports(source.read_text(), tops, ns))
        else:
            shutil.copy2(source, target)
    text = rewrite_imports(Path(spec.script).read_text(), tops, ns)
    docstring_end = ast.parse(text).body[0].end_lineno if ast.get_docstring(ast.parse(text)) else 0
    lines = text.splitlines(keepends=True)
    script = stage / f"{ns}_fmu.py"
    script.write_text("".join(lines[:docstring_end]) + _SCRIPT_PREAMBLE.format(ns=ns)
                      + "".join(lines[docstring_end:]))
    return script, package


def _load_facade(spec: FmuSpec):
    """Import the facade class (the Var table is needed for the model description)."""
    module_name = Path(spec.script).stem
    module = sys.modules.get(module_name)
    if module is None:
        loader_spec = importlib.util.spec_from_file_location(module_name, spec.script)
        module = importlib.util.module_from_spec(loader_spec)
        loader_spec.loader.exec_module(module)
    facade = getattr(module, spec.name, None)
    if facade is None:
        raise FmuBuildError(f"{spec.script} defines no class {spec.name}")
    return facade


def _stock_guid(stock: Path) -> str:
    """The GUID PythonFMU wrote into the FMU's model description."""
    with zipfile.ZipFile(stock) as archive:
        guid = ET.fromstring(archive.read("modelDescription.xml")).get("guid", "")
    if not re.fullmatch(r"[{}\w-]+", guid):
        raise FmuBuildError(f"PythonFMU wrote an unexpected GUID {guid!r} into {stock.name}")
    return guid


def _compile_status_shim(tmp: Path, guid: str) -> Path | None:
    if not (sys.platform.startswith("linux") and platform.machine() in ("x86_64", "AMD64")):
        warnings.warn("the fmi2Error status shim is built on linux64 only; this FMU reports "
                      "errors as PythonFMU does (fmi2Discard from doStep, fmi2Fatal otherwise)")
        return None
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if compiler is None:
        warnings.warn("no C compiler found (set CC): FMUs are built without the fmi2Error status "
                      "shim and report errors as fmi2Discard/fmi2Fatal")
        return None
    out = tmp / "shim.so"
    cmd = [compiler, "-O2", "-shared", "-fPIC", f'-DFMU_GUID="{guid}"', "-o", str(out), str(SHIM_SOURCE), "-ldl"]
    result = subprocess.run(cmd, capture_output=True, text=True)
    if result.returncode != 0:
        raise FmuBuildError(f"compiling the status shim failed ({' '.join(cmd)}):\n{result.stderr}")
    return out


def _rewrite(stock: Path, target: Path, facade, spec: FmuSpec, shim: Path | None, digest: str) -> None:
    import pythonfmu

    binary = f"binaries/linux64/{spec.name}.so"
    with zipfile.ZipFile(stock) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = finalize_model_description(data, facade.VARIABLES, facade.description,
                                                  f"tremor-cosim (PythonFMU {pythonfmu.__version__})",
                                                  facade.VARIABLE_STEP)
            elif item.filename == binary and shim is not None:
                dst.writestr("binaries/linux64/pythonfmu-export.so", data)
                data = shim.read_bytes()
            dst.writestr(item.filename, data)
        pins, checked = requirements(spec)
        dst.writestr("resources/requirements.txt",
                     f"# Python packages {spec.name}.fmu was built and tested with (Python "
                     f"{platform.python_version()}); checked when it is instantiated: "
                     f"{', '.join(checked) or 'none'}; the others only where a feature imports them\n"
                     + "".join(f"{name}=={version}\n" for name, version in pins.items()))
        dst.writestr(BUILD_INFO, json.dumps({
            "source_hash": digest, "namespace": namespace(spec, digest), "status_shim": shim is not None,
            "checked_requirements": checked,
            "pythonfmu": pythonfmu.__version__, "python": platform.python_version()}, indent=1))


def finalize_model_description(xml: bytes, variables: Sequence[Var], description: str,
                               generation_tool: str, variable_step: bool = True) -> bytes:
    """Return ``xml`` with units, a complete ModelStructure, a DefaultExperiment and the
    capability flags that hold (``variable_step``: any communication step size works)."""
    root = ET.fromstring(xml)
    root.set("description", description)
    root.set("generationTool", generation_tool)
    root.find("CoSimulation").set("canHandleVariableCommunicationStepSize", str(variable_step).lower())
    spec = {v.name: v for v in variables}
    model_variables = root.find("ModelVariables")
    names = [sv.get("name") for sv in model_variables]
    unknown = sorted(set(names) ^ set(spec))
    if unknown:
        raise FmuBuildError(f"model description and Var table disagree on {unknown}")
    index = {name: i + 1 for i, name in enumerate(names)}

    for sv in model_variables:
        var = spec[sv.get("name")]
        if var.fmi_type == "Real":
            real = sv.find("Real")
            if var.unit:
                real.set("unit", var.unit)
            if real.get("start") is not None:
                real.set("start", repr(float(var.start)))  # shortest exact form

    units = sorted({v.unit for v in variables if v.unit and v.fmi_type == "Real"})
    missing = [u for u in units if u not in UNIT_BASE]
    if missing:
        raise FmuBuildError(f"no base-unit definition for unit(s) {missing}; add them to UNIT_BASE")
    for old in root.findall("UnitDefinitions") + root.findall("DefaultExperiment"):
        root.remove(old)
    unit_definitions = ET.Element("UnitDefinitions")
    for unit in units:
        ET.SubElement(ET.SubElement(unit_definitions, "Unit", name=unit), "BaseUnit",
                      {k: str(e) for k, e in UNIT_BASE[unit].items()})
    children = list(root)
    root.insert(children.index(root.find("CoSimulation")) + 1, unit_definitions)
    root.insert(list(root).index(model_variables),
                ET.Element("DefaultExperiment", startTime="0", stopTime="2",
                           stepSize=f"{COMMUNICATION_STEP:g}"))

    root.remove(root.find("ModelStructure"))
    structure = ET.SubElement(root, "ModelStructure")
    outputs = [v for v in (spec[n] for n in names) if v.causality == "output"]
    inputs = [v.name for v in variables if v.causality == "input"]
    if outputs:
        outputs_node = ET.SubElement(structure, "Outputs")
        initial_node = ET.SubElement(structure, "InitialUnknowns")
        for var in outputs:
            attrib = {"index": str(index[var.name])}
            if var.feedthrough is not None:
                deps = [n for n in inputs if n in var.feedthrough]
                bad = sorted(set(var.feedthrough) - set(inputs))
                if bad:
                    raise FmuBuildError(f"{var.name}: feedthrough names unknown input(s) {bad}")
                attrib["dependencies"] = " ".join(str(index[n]) for n in deps)
                if deps:
                    attrib["dependenciesKind"] = " ".join("dependent" for _ in deps)
            ET.SubElement(outputs_node, "Unknown", attrib)
            ET.SubElement(initial_node, "Unknown", index=str(index[var.name]))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def c_host_environment() -> dict[str, str]:
    """What a C host (libcosim's C API, a C program) needs in its environment to run
    PythonFMU FMUs built here: libpython preloaded (the FMU binary does not link it), and
    this Python's home and site-packages (the packages of ``requirements.txt``); without
    them the embedded interpreter cannot start or import numpy, and the host aborts."""
    import site
    import sysconfig

    library = Path(sysconfig.get_config_var("LIBDIR") or "") / (sysconfig.get_config_var("INSTSONAME") or "")
    return {"LD_PRELOAD": str(library), "PYTHONHOME": sys.base_prefix,
            "PYTHONPATH": os.pathsep.join(site.getsitepackages())}


if __name__ == "__main__":  # python -m cosim_common.fmu_build: the C host's environment, for eval
    for key, value in c_host_environment().items():
        print(f"export {key}='{value}'")
