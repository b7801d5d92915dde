"""Integration tests: the built TremorSource.fmu under FMPy."""
import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from tests.fmu_harness import FMI2_ERROR, FMI2_WARNING, FmuHarness
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

H = 0.005
OUTPUTS = ["tau_tremor_rud", "tau_tremor_fe", "emg_flexor", "emg_extensor"]
RATES = ["dtau_tremor_rud", "dtau_tremor_fe"]
OBSERVED = ["tau_tremor_obs_rud", "tau_tremor_obs_fe", "emg_obs_flexor", "emg_obs_extensor"]
FUTURE = [f"tau_tremor_future_{axis}[{k}]" for axis in ("rud", "fe") for k in range(1, 21)]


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
    assert [u.variable.name for u in outputs] == OUTPUTS[:2] + RATES + OUTPUTS[2:] + OBSERVED + FUTURE
    assert all(u.dependencies == [] for u in outputs)
    variables = {v.name: v for v in source.md.modelVariables}
    units = {name: variables[name].unit for name in ("tau_tremor_fe", "tau_tremor_obs_rud", "emg_obs_extensor",
                                                     "tau_tremor_future_fe[20]", "tremor_delay", "emg_delay",
                                                     "tremor_noise", "sample_time")}
    assert units == {"tau_tremor_fe": "N.m", "tau_tremor_obs_rud": "N.m", "emg_obs_extensor": "V",
                     "tau_tremor_future_fe[20]": "N.m", "tremor_delay": "s", "emg_delay": "s",
                     "tremor_noise": "N.m", "sample_time": "s"}
    assert variables["oracle_preview"].type == "Boolean" and variables["tremor_delay"].start == "0.005"
    assert "upper bound only simulations have" in variables["tau_tremor_future_rud[1]"].description


@pytest.mark.parametrize("parameters", [{"seed": 7}, {"preset": "essential", "seed": 3}], ids=["pd", "et"])
def test_fmu_reproduces_the_core_at_each_communication_point(source, parameters):
    inst = source.initialized("source", **parameters)
    values = [inst.get(*OUTPUTS)]  # after initialisation: the value at the start time
    rates = [inst.get(*RATES)]
    for k in range(200):
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        values.append(inst.get(*OUTPUTS))
        rates.append(inst.get(*RATES))
    values = np.array(values)
    expected = TremorSourceCore(TremorSourceSettings(**parameters)).signal.torque(H * np.arange(202))
    assert_allclose(values[:, :2], expected[:-1], atol=1e-15)
    assert_allclose(rates, np.diff(expected, axis=0) / H, rtol=1e-9, atol=1e-9)  # the slope to the next sample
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
    """Mode replay: a synthetic subject (tremor_data.synthetic), replayed under FMPy, equals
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


def run_source(source, steps, names, **parameters):
    inst = source.initialized("observed", **parameters)
    values = [inst.get(*names)]
    for k in range(steps):
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        values.append(inst.get(*names))
    return inst, np.array(values)


def test_observed_tremor_is_delayed_and_noisy_as_the_core(source):
    """tremor_delay = 10 ms with noise: the FMU's tau_tremor_obs_* equal the core's at every
    communication point (seeded noise included), two steps behind the true torque."""
    parameters = {"seed": 6, "tremor_delay": 0.01, "tremor_noise": 0.01}
    inst, values = run_source(source, 100, OUTPUTS[:2] + OBSERVED[:2], **parameters)
    core = TremorSourceCore(TremorSourceSettings(**parameters))
    expected = [core.make_step(k * H).torque_obs for k in range(101)]
    assert_allclose(values[:, 2:], expected, rtol=0, atol=1e-15)
    assert_allclose(values[:2, 2:], 0.0, atol=0)
    assert_allclose(values[2:, 2:] - values[:-2, :2], 0.0, atol=0.05)  # noise around the 10 ms old torque
    assert not any(status == FMI2_WARNING for status, _ in inst.logs)
    inst.slave.freeInstance()


def test_zero_tremor_delay_is_logged_as_a_warning(source):
    inst, values = run_source(source, 20, OUTPUTS[:2] + OBSERVED[:2], seed=1, tremor_delay=0.0)
    assert_allclose(values[:, 2:], values[:, :2], atol=0)
    warnings = [m for status, m in inst.logs if status == FMI2_WARNING]
    assert len(warnings) == 1 and "the very sample the plant integrates" in warnings[0]
    inst.slave.freeInstance()


def test_oracle_preview_is_the_true_tremor_at_the_next_communication_points(source):
    inst, values = run_source(source, 60, OUTPUTS[:2] + FUTURE, seed=2, oracle_preview=True)
    future = values[:, 2:].reshape(-1, 2, 20).transpose(0, 2, 1)  # (time, k - 1, axis)
    assert_allclose(future[:-20, 19], values[20:, :2], atol=1e-15)
    assert_allclose(future[:-1, 0], values[1:, :2], atol=1e-15)
    inst.slave.freeInstance()
    inst, values = run_source(source, 3, FUTURE, seed=2)
    assert_allclose(values, 0.0, atol=0)  # without oracle_preview
    inst.slave.freeInstance()


def test_step_size_other_than_the_sample_time_is_an_fmi2_error(source):
    from fmpy.fmi1 import FMICallException

    inst = source.initialized("coarse")
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert info.value.status == FMI2_ERROR
    assert any("communicationStepSize must equal sample_time (0.005 s), got 0.01 s" in m for _, m in inst.logs)
    inst.slave.freeInstance()


def test_a_delay_shorter_than_one_step_is_an_fmi2_error_at_initialization(source):
    assert (FMI2_ERROR, "tremor_delay must be 0 (on purpose) or in [0.005, 1] s (at least one communication "
                        "step, sample_time), got 0.001") in source.initialization_error_logs(tremor_delay=0.001)
