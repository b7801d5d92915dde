"""Integration tests: the built TremorSource.fmu under FMPy."""
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from tests.fmu_harness import FMI2_ERROR, FmuHarness
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

H = 0.005
OUTPUTS = ["tau_tremor_rud", "tau_tremor_fe", "emg_flexor", "emg_extensor"]


@pytest.fixture(scope="module")
def source_fmu(project_fmu):
    return project_fmu("TremorSource")


@pytest.fixture(scope="module")
def source(source_fmu):
    return FmuHarness(source_fmu)


def test_fmpy_validate_reports_no_problem(source_fmu):
    assert validate_fmu(str(source_fmu)) == []


def test_outputs_are_sources_without_feedthrough(source):
    outputs = source.md.outputs
    assert [u.variable.name for u in outputs] == OUTPUTS
    assert all(u.dependencies == [] for u in outputs)
    assert {v.name: v for v in source.md.modelVariables}["tau_tremor_fe"].unit == "N.m"


@pytest.mark.parametrize("parameters", [{"seed": 7}, {"preset": "essential", "seed": 3}], ids=["pd", "et"])
def test_fmu_reproduces_the_core_at_each_communication_point(source, parameters):
    inst = source.initialized("source", **parameters)
    values = [inst.get(*OUTPUTS)]  # after initialisation: the value at the start time
    for k in range(200):
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        values.append(inst.get(*OUTPUTS))
    values = np.array(values)
    expected = TremorSourceCore(TremorSourceSettings(**parameters)).signal.torque(H * np.arange(201))
    assert_allclose(values[:, :2], expected, atol=1e-15)
    assert_allclose(values[:, 2:], 0.0, atol=0)
    assert np.max(np.abs(values[:, :2])) > 0.1
    inst.slave.freeInstance()


def test_seeds_reproduce_under_fmpy_simulate(source_fmu):
    def run(seed):
        return simulate_fmu(str(source_fmu), stop_time=1.0, step_size=H, output_interval=H,
                            start_values={"seed": seed, "preset": "essential"})
    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a["tau_tremor_fe"], b["tau_tremor_fe"])
    assert np.max(np.abs(a["tau_tremor_fe"] - c["tau_tremor_fe"])) > 0.05


@pytest.mark.parametrize("parameters,message", [
    ({"mode": "replay", "record_file": "no/such/record.csv"}, None),
    ({"preset": "essential", "f_high": 7.0}, "f_high is set to 7.0 but is not used: preset 'essential' "
                                             "fixes the band and amplitude (use preset 'custom') and replay "
                                             "fields need mode 'replay'; leave it at 6.0"),
])
def test_bad_parameters_are_an_fmi2_error_at_initialization(source, parameters, message):
    logs = source.initialization_error_logs(**parameters)
    if message is None:  # a missing record: the loader's message names the file
        assert any(status == FMI2_ERROR and "no/such/record.csv" in m for status, m in logs), logs
    else:
        assert (FMI2_ERROR, message) in logs


def test_replay_of_a_subject_recording_matches_the_core(source, tmp_path):
    """Mode replay: a synthetic subject of the [data] issue, replayed under FMPy, equals
    the core's torque and EMG envelopes at every communication point."""
    from tremor_data import SubjectSettings, write_subject

    from tremor_sources.tremor_source import TremorSourceCore

    path, _ = write_subject(SubjectSettings(subject="S2", duration_s=3.0), tmp_path)
    parameters = {"mode": "replay", "record_file": str(path), "replay_start": 0.5}
    inst = source.initialized("replay", **parameters)
    values = [inst.get(*OUTPUTS)]
    for k in range(100):
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        values.append(inst.get(*OUTPUTS))
    core = TremorSourceCore(TremorSourceSettings(**parameters))
    expected = [np.concatenate([s.torque, s.emg]) for s in (core.make_step(k * H) for k in range(101))]
    assert_allclose(values, expected, rtol=1e-12, atol=1e-15)
    assert np.max(np.abs(np.array(values)[:, 1])) > 0.01 and np.all(np.array(values)[:, 2:] > 0)
    inst.slave.freeInstance()
