"""The project's catalogue: the FMUs this project builds, where built FMUs go, and the
shipped scenarios (``tremorsim/scenarios/*.toml``). The generic loader
(``orchestrator.scenario``) resolves names through ``PROJECT``."""
from __future__ import annotations

import os
import tomllib
from pathlib import Path

from cosim_common.fmu_build import FmuSpec

PROJECT_ROOT = Path(__file__).resolve().parent.parent
SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"


def _fmu(name: str, package: str, *carried: str) -> FmuSpec:
    """An FMU whose script is ``<package>/tremorcosim_<name lower-case>.py``; it carries its
    own package, ``cosim_common``, ``wrist_model`` and the packages in ``carried``."""
    packages = (package, "cosim_common", "wrist_model", *carried)
    return FmuSpec(name, PROJECT_ROOT / package / f"tremorcosim_{name.lower()}.py",
                   tuple(PROJECT_ROOT / p for p in packages))


def project_fmus() -> tuple[FmuSpec, ...]:
    """Every FMU of the project, in build order."""
    return (
        _fmu("WristPlant", "plant_exudyn"),
        _fmu("MPCController", "controller_fmu"),
        _fmu("TremorPredictor", "predictor_fmu", "tremor_networks"),
        _fmu("TremorSource", "tremor_sources", "tremor_data"),
        _fmu("ReferenceTrajectory", "tremor_sources"),
        _fmu("UserIntent", "tremor_sources"),
        _fmu("DeviceBridge", "device_bridge"),
        _fmu("Sensors", "exo_hardware", "tremor_sources"),
        _fmu("Actuator", "exo_hardware", "tremor_sources"),
        _fmu("StateEstimator", "state_estimator", "controller_fmu", "exo_hardware", "tremor_sources"),
    )


def default_fmu_dir() -> Path:
    """``$TREMORSIM_FMU_DIR``, else ``fmus/`` of a source checkout, else ``./fmus``."""
    if os.environ.get("TREMORSIM_FMU_DIR"):
        return Path(os.environ["TREMORSIM_FMU_DIR"])
    if (PROJECT_ROOT / "pyproject.toml").exists():
        return PROJECT_ROOT / "fmus"
    return Path.cwd() / "fmus"


def build_named_fmu(name: str, dest: Path | None = None) -> Path:
    """The path of the project FMU ``name`` (built if stale), the C plant included."""
    dest = default_fmu_dir() if dest is None else dest
    if name == "WristPlantC":
        from plant_c.build import build_c_plant

        return build_c_plant(dest)[0]
    from cosim_common.fmu_build import build_fmu

    return build_fmu(fmu_spec(name), dest).path


def fmu_spec(name: str) -> FmuSpec:
    for spec in project_fmus():
        if spec.name == name:
            return spec
    known = ", ".join(s.name for s in project_fmus())
    raise KeyError(f"unknown FMU {name!r}; this project builds: {known}")


def shipped_scenarios() -> list[tuple[str, str]]:
    """(name, description) of every scenario shipped with the package."""
    found = []
    for path in sorted(SCENARIO_DIR.glob("*.toml")):
        definition = tomllib.loads(path.read_text())
        found.append((path.stem, str(definition.get("description", ""))))
    return found


class ProjectCatalogue:
    """The project's FMUs (built into ``fmu_dir`` when stale) and shipped scenarios."""

    def __init__(self, fmu_dir: Path | None = None):
        self.fmu_dir = fmu_dir

    def fmu_path(self, name: str) -> Path:
        return build_named_fmu(name, self.fmu_dir)

    def scenario_path(self, name: str) -> Path:
        from orchestrator.scenario import did_you_mean

        path = SCENARIO_DIR / f"{name}.toml"
        if not path.exists():
            names = [n for n, _ in shipped_scenarios()]
            raise KeyError(f"a shipped scenario{did_you_mean(name, names)}; `tremorsim scenarios` lists "
                           f"all {len(names)}")
        return path

    def check(self, scenario) -> tuple[list[str], list[str]]:
        """The signal contract's checks (``tremorsim.contract_checks``)."""
        from tremorsim.contract_checks import contract_findings

        return contract_findings(scenario)


PROJECT = ProjectCatalogue()
