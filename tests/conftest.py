"""Shared fixtures: the project's FMUs, built once per test session into a temporary folder."""
from __future__ import annotations

import pytest

from tests.fmu_harness import FmuHarness


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def project_fmu(fmu_dir):
    """``project_fmu("WristPlant")`` -> path of that FMU, built (with the status shim) on
    first use in this session."""
    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import fmu_spec

    built = {}

    def get(name: str):
        if name not in built:
            result = build_fmu(fmu_spec(name), fmu_dir, force=True)
            assert result.status_shim, "the fmi2Error status shim must be built on this platform"
            built[name] = result.path
        return built[name]

    return get


@pytest.fixture(scope="session")
def wristplant_fmu(project_fmu):
    return project_fmu("WristPlant")


@pytest.fixture(scope="session")
def wristplant(wristplant_fmu):
    return FmuHarness(wristplant_fmu)


@pytest.fixture(scope="session")
def test_fmu(fmu_dir):
    """``test_fmu("TestPdController")`` -> path of a test FMU built in this session."""
    from tests.cosim_test_fmus.build import build_test_fmu

    return lambda name: build_test_fmu(name, fmu_dir)
