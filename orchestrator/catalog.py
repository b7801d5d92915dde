"""The FMUs this project builds, and where built FMUs go."""
from __future__ import annotations

import os
from pathlib import Path

from cosim_common.fmu_build import FmuSpec

PROJECT_ROOT = Path(__file__).resolve().parent.parent
_COMMON = PROJECT_ROOT / "cosim_common"


def project_fmus() -> tuple[FmuSpec, ...]:
    """Every FMU of the project, in build order."""
    plant = PROJECT_ROOT / "plant_exudyn"
    return (
        FmuSpec("WristPlant", plant / "tremorcosim_wristplant.py", (plant, _COMMON)),
    )


def default_fmu_dir() -> Path:
    """``$TREMORSIM_FMU_DIR``, else ``fmus/`` of a source checkout, else ``./fmus``."""
    if os.environ.get("TREMORSIM_FMU_DIR"):
        return Path(os.environ["TREMORSIM_FMU_DIR"])
    if (PROJECT_ROOT / "pyproject.toml").exists():
        return PROJECT_ROOT / "fmus"
    return Path.cwd() / "fmus"


def fmu_spec(name: str) -> FmuSpec:
    for spec in project_fmus():
        if spec.name == name:
            return spec
    known = ", ".join(s.name for s in project_fmus())
    raise KeyError(f"unknown FMU {name!r}; this project builds: {known}")
