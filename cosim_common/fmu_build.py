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
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import platform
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
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m/s": {"kg": 1, "m": 2, "s": -3},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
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
    saved_path = list(sys.path)
    with tempfile.TemporaryDirectory(prefix="tremorcosim_build_") as tmp:
        tmp = Path(tmp)
        try:
            stock = FmuBuilder.build_FMU(spec.script, dest=tmp / "stock", project_files=spec.packages)
        except Exception as exc:
            raise FmuBuildError(f"PythonFMU could not package {spec.script}: {exc}") from exc
        finally:
            sys.path[:] = saved_path
        shim = _compile_status_shim(tmp)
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


def _compile_status_shim(tmp: Path) -> Path | None:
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
    cmd = [compiler, "-O2", "-shared", "-fPIC", "-o", str(out), str(SHIM_SOURCE), "-ldl"]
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
                                                  f"tremor-cosim (PythonFMU {pythonfmu.__version__})")
            elif item.filename == binary and shim is not None:
                dst.writestr("binaries/linux64/pythonfmu-export.so", data)
                data = shim.read_bytes()
            dst.writestr(item.filename, data)
        dst.writestr(BUILD_INFO, json.dumps({
            "source_hash": digest, "status_shim": shim is not None,
            "pythonfmu": pythonfmu.__version__, "python": platform.python_version()}, indent=1))


def finalize_model_description(xml: bytes, variables: Sequence[Var], description: str,
                               generation_tool: str) -> bytes:
    """Return ``xml`` with units, a complete ModelStructure and a DefaultExperiment."""
    root = ET.fromstring(xml)
    root.set("description", description)
    root.set("generationTool", generation_tool)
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
