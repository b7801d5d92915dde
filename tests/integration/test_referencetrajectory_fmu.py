"""Integration tests: the built ReferenceTrajectory.fmu under FMPy."""
import numpy as np
import pytest
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from tests.fmu_harness import FMI2_ERROR, FmuHarness
from tremor_sources.harmonics import quasi_periodic_reference

H = 0.005
CURRENT = ["ref_q_rud", "ref_q_fe", "ref_dq_rud", "ref_dq_fe"]


def preview_names(quantity, axis):
    return [f"ref_{quantity}_{axis}[{k}]" for k in range(1, 21)]


@pytest.fixture(scope="module")
def reference_fmu(project_fmu):
    return project_fmu("ReferenceTrajectory")


@pytest.fixture(scope="module")
def reference(reference_fmu):
    return FmuHarness(reference_fmu)


def test_fmpy_validate_reports_no_problem(reference_fmu):
    assert validate_fmu(str(reference_fmu)) == []


def test_outputs_current_reference_and_preview_without_feedthrough(reference):
    names = [u.variable.name for u in reference.md.outputs]
    assert names[:4] == CURRENT and len(names) == 4 + 4 * 20
    assert all(u.dependencies == [] for u in reference.md.outputs)
    units = {v.name: v.unit for v in reference.md.modelVariables}
    assert units["ref_q_fe[20]"] == "rad" and units["ref_dq_rud[1]"] == "rad/s"


def test_quasi_periodic_preview_under_fmpy(reference):
    inst = reference.initialized("qp", seed=5)
    signal = quasi_periodic_reference(seed=5)
    for k in range(3):
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    now = 3 * H
    assert_allclose(inst.get(*CURRENT), [*signal.value(now), *signal.rate(now)], atol=1e-15)
    times = now + H * np.arange(1, 21)
    assert_allclose(inst.get(*preview_names("q", "fe")), signal.value(times)[:, 1], atol=1e-15)
    assert_allclose(inst.get(*preview_names("dq", "rud")), signal.rate(times)[:, 0], atol=1e-15)
    inst.slave.freeInstance()


def test_replay_of_a_csv_file(reference, tmp_path):
    path = tmp_path / "ref.csv"
    t = np.arange(0.0, 1.0, 0.001)
    np.savetxt(path, np.column_stack([t, 0.2 * t, -0.1 * t]), delimiter=",",
               header="time_s,q_rud_rad,q_fe_rad", comments="")
    inst = reference.initialized("file", mode="file", file=str(path))
    inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    assert_allclose(inst.get(*preview_names("q", "fe")), -0.1 * (H + H * np.arange(1, 21)), atol=1e-12)
    assert_allclose(inst.get("ref_dq_rud"), [0.2], atol=1e-9)
    inst.slave.freeInstance()


def test_missing_file_column_is_an_fmi2_error_naming_file_and_column(reference, tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time_s,q_rud_rad\n0,0\n1,0\n")
    logs = reference.initialization_error_logs(mode="file", file=str(path))
    assert any(str(path) in m and "missing column 'q_fe_rad'" in m for status, m in logs if status == FMI2_ERROR)
