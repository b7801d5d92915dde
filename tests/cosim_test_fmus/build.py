"""Build the test FMUs (they are not part of the project's catalogue)."""
from __future__ import annotations

import sys
from pathlib import Path

from cosim_common.fmu_build import FmuSpec, build_fmu

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
TEST_FMUS = ("TestPdController", "TestGain", "TestFailing")
FMI3_TEST_FMUS = ("TestFmi3Gain",)


def build_test_fmu(name: str, dest: Path) -> Path:
    if name in FMI3_TEST_FMUS:
        return _build_fmi3(name, Path(dest))
    if name not in TEST_FMUS:
        raise KeyError(f"unknown test FMU {name!r}; known: {', '.join(TEST_FMUS + FMI3_TEST_FMUS)}")
    if str(HERE.parent) not in sys.path:  # the scripts import cosim_test_fmus, as inside the FMU
        sys.path.insert(0, str(HERE.parent))
    spec = FmuSpec(name, HERE / f"tremorcosim_{name.lower()}.py",
                   (HERE, ROOT / "cosim_common", ROOT / "wrist_model"))
    return build_fmu(spec, dest).path


def _build_fmi3(name: str, dest: Path) -> Path:
    """FMI 3.0 test FMUs are packaged by PythonFMU3 as they come (no model-description
    rewrite: they only exercise the master's FMI 3 path)."""
    from pythonfmu3 import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    saved = list(sys.path)
    try:
        return Path(FmuBuilder.build_FMU(HERE / f"tremorcosim_{name.lower()}.py", dest=dest))
    finally:
        sys.path[:] = saved
