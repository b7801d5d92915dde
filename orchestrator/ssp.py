"""SSP 1.0 export and import of scenarios (System Structure and Parameterization).

``export_ssp`` writes a standard ``.ssp`` archive: ``SystemStructure.ssd`` (one system whose
components are the scenario's FMU instances, with their connectors, units and
connections), and the FMUs under ``resources/``. Every value the master would set is an
inline parameter binding: the scenario's parameters, the scenario seed of every FMU with a
``seed`` parameter, and ``output_timing = "next_step"`` for every FMU that offers it
(unless the scenario sets it), so that no output follows the inputs within a step and a
Jacobi master (libcosim, FMPy's SSP runner) gives the answer ``tremorsim run`` gives for
the same bindings. Start and stop time are in ``DefaultExperiment``; the communication step
(which SSP 1.0 has no attribute for, and which every FMU's own ``DefaultExperiment``
states) is also in libcosim's ``com.opensimulationplatform`` annotation of it
(``osp:FixedStepAlgorithm baseStepSize``), so ``CosimExecution.from_ssp_file(path)`` runs
it as is. The master algorithm and the recorded signals travel in an ``ssc:Annotation`` of
type ``org.tremor-cosim.experiment``; other tools ignore it.

``read_ssp_definition`` reads an ``.ssp`` archive or a plain ``.ssd`` file (FMU sources
relative to it) back into the same definition a TOML scenario gives, so ``tremorsim run``
treats both alike. Flat systems of FMU components are supported.
"""
from __future__ import annotations

import atexit
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from orchestrator.scenario_types import Scenario

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV}
ANNOTATION = "org.tremor-cosim.experiment"
OSP_ANNOTATION = "com.opensimulationplatform"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
FMU_MIME = "application/x-fmu-sharedlibrary"
for _prefix, _uri in {**NS, "osp": OSP}.items():
    ET.register_namespace(_prefix, _uri)


def bound_parameters(scenario: Scenario, inst) -> dict:
    """Every parameter value the master sets on ``inst``: the scenario's, the seed, and
    the timing that gives the same answer under every master (see the module doc)."""
    parameters = dict(inst.parameters)
    variables = inst.interface.variables
    if "seed" in variables and "seed" not in parameters:
        parameters["seed"] = scenario.seed
    if "output_timing" in variables and "output_timing" not in parameters:
        parameters["output_timing"] = "next_step"
    return parameters


class SspError(ValueError):
    """The SSP/SSD file cannot be read as a scenario (names the file and the element)."""


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def export_ssp(scenario: Scenario, out_path: Path) -> Path:
    """Write ``scenario`` as an SSP archive at ``out_path``."""
    from cosim_common.fmu_build import UNIT_BASE

    out_path = Path(out_path)
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": scenario.name, "generationTool": "tremor-cosim"})
    if scenario.description:
        root.set("description", scenario.description)
    system = ET.SubElement(root, _q("ssd", "System"), name=scenario.name)
    elements = ET.SubElement(system, _q("ssd", "Elements"))
    sources: dict[str, str] = {}  # FMU path -> resource name
    units: set[str] = set()
    for inst in scenario.instances:
        path = inst.interface.path
        sources.setdefault(str(path), f"resources/{path.stem}_{len(sources)}.fmu" if
                           any(Path(p).name == path.name for p in sources) else f"resources/{path.name}")
        component = ET.SubElement(elements, _q("ssd", "Component"),
                                  {"name": inst.name, "type": FMU_MIME, "source": sources[str(path)]})
        connectors = ET.SubElement(component, _q("ssd", "Connectors"))
        used = {c.output for c in scenario.connections if c.source == inst.name}
        used |= {c.input for c in scenario.connections if c.target == inst.name}
        for var in inst.interface.variables.values():
            if var.causality in ("input", "output") and (var.name in used or var.causality == "output"):
                connector = ET.SubElement(connectors, _q("ssd", "Connector"), name=var.name, kind=var.causality)
                type_element = ET.SubElement(connector, _q("ssc", var.type))
                if var.type == "Real" and var.unit:
                    type_element.set("unit", var.unit)
                    units.add(var.unit)
        bound = bound_parameters(scenario, inst)
        if bound:
            bindings = ET.SubElement(component, _q("ssd", "ParameterBindings"))
            values = ET.SubElement(ET.SubElement(bindings, _q("ssd", "ParameterBinding")), _q("ssd", "ParameterValues"))
            parameter_set = ET.SubElement(values, _q("ssv", "ParameterSet"), version="1.0", name=inst.name)
            parameters = ET.SubElement(parameter_set, _q("ssv", "Parameters"))
            for name, value in bound.items():
                var = inst.interface.variables[name]
                parameter = ET.SubElement(parameters, _q("ssv", "Parameter"), name=name)
                ET.SubElement(parameter, _q("ssv", var.type), value=_ssv_text(var.type, value))
    connections = ET.SubElement(system, _q("ssd", "Connections"))
    for c in scenario.connections:
        ET.SubElement(connections, _q("ssd", "Connection"), startElement=c.source, startConnector=c.output,
                      endElement=c.target, endConnector=c.input)
    if units:
        units_element = ET.SubElement(root, _q("ssd", "Units"))
        for unit in sorted(units):
            unit_element = ET.SubElement(units_element, _q("ssc", "Unit"), name=unit)
            ET.SubElement(unit_element, _q("ssc", "BaseUnit"), {k: str(e) for k, e in UNIT_BASE.get(unit, {}).items()})
    default = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=repr(scenario.start_time),
                            stopTime=repr(scenario.stop_time))
    osp = ET.SubElement(ET.SubElement(default, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                        type=OSP_ANNOTATION)
    ET.SubElement(ET.SubElement(osp, f"{{{OSP}}}Algorithm"), f"{{{OSP}}}FixedStepAlgorithm",
                  baseStepSize=repr(scenario.step_size))
    annotation = ET.SubElement(ET.SubElement(root, _q("ssd", "Annotations")), _q("ssc", "Annotation"), type=ANNOTATION)
    experiment = ET.SubElement(annotation, "Experiment", stepSize=repr(scenario.step_size),
                               algorithm=scenario.algorithm, seed=str(scenario.seed))
    for signal in scenario.record:
        ET.SubElement(experiment, "Record", signal=signal)
    ET.indent(root, space="  ")
    out_path.parent.mkdir(parents=True, exist_ok=True)
    partial = out_path.with_name(f".{out_path.name}.partial")
    with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for path, resource in sources.items():
            archive.write(path, resource)
    partial.replace(out_path)
    return out_path


def _ssv_text(fmi_type: str, value) -> str:
    if fmi_type == "Boolean":
        return "true" if value else "false"
    if fmi_type == "Real":
        return repr(float(value))
    return str(value)


def read_ssp_definition(path: Path) -> tuple[dict, Path]:
    """Read an .ssp or .ssd file into a scenario definition (as a TOML scenario would give)
    and the folder its FMU sources are relative to (an .ssp is unpacked first)."""
    path = Path(path)
    if path.suffix == ".ssp":
        base = Path(tempfile.mkdtemp(prefix=f"tremorcosim_{path.stem}_"))
        atexit.register(shutil.rmtree, base, True)  # the run needs the FMUs until the end
        try:
            with zipfile.ZipFile(path) as archive:
                archive.extractall(base)
        except zipfile.BadZipFile:
            shutil.rmtree(base)
            raise SspError(f"{path}: not a zip archive (an .ssp is a zip with SystemStructure.ssd)") from None
        ssd_path = base / "SystemStructure.ssd"
    else:
        ssd_path, base = path, path.parent
    try:
        root = ET.parse(ssd_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SspError(f"{path}: cannot read SystemStructure.ssd: {exc}") from None
    system = root.find("ssd:System", NS)
    if system is None:
        raise SspError(f"{path}: SystemStructure.ssd has no ssd:System")
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise SspError(f"{path}: nested systems are not supported; flatten them into one system")
    fmus = {}
    for component in system.findall("ssd:Elements/ssd:Component", NS):
        kind = component.get("type", FMU_MIME)
        if kind != FMU_MIME:
            raise SspError(f"{path}: component {component.get('name')!r} is {kind}; only FMUs are supported")
        parameters = {}
        for binding in component.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if binding.get("source"):
                raise SspError(f"{path}: component {component.get('name')!r}: parameter files "
                               "(ParameterBinding source=...) are not supported; inline the values")
            for parameter in binding.findall("ssd:ParameterValues/ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
                parameters[parameter.get("name")] = _ssv_value(parameter, path)
        fmus[component.get("name")] = {"fmu": component.get("source"), "parameters": parameters}
    definition: dict = {"name": root.get("name", path.stem), "fmus": fmus,
                        "connections": [{"from": f"{c.get('startElement')}.{c.get('startConnector')}",
                                         "to": f"{c.get('endElement')}.{c.get('endConnector')}"}
                                        for c in system.findall("ssd:Connections/ssd:Connection", NS)]}
    if root.get("description"):
        definition["description"] = root.get("description")
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        for key, attribute in (("start_time", "startTime"), ("stop_time", "stopTime")):
            if experiment.get(attribute) is not None:
                definition[key] = float(experiment.get(attribute))
    osp = root.find(f"ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/"
                    "osp:Algorithm/osp:FixedStepAlgorithm", {**NS, "osp": OSP})
    if osp is not None and osp.get("baseStepSize") is not None:
        definition["step_size"] = float(osp.get("baseStepSize"))
    ours = root.find(f"ssd:Annotations/ssc:Annotation[@type='{ANNOTATION}']/Experiment", NS)
    if ours is not None:
        definition["step_size"] = float(ours.get("stepSize"))
        definition["algorithm"] = ours.get("algorithm")
        definition["seed"] = int(ours.get("seed"))
        definition["record"] = [r.get("signal") for r in ours.findall("Record")]
    return definition, base


def _ssv_value(parameter: ET.Element, path: Path):
    for child in parameter:
        kind = child.tag.split("}")[-1]
        text = child.get("value")
        if kind == "Real":
            return float(text)
        if kind == "Integer":
            return int(text)
        if kind == "Boolean":
            return text in ("true", "1")
        if kind in ("String", "Enumeration"):
            return text
    raise SspError(f"{path}: parameter {parameter.get('name')!r} has no value")
