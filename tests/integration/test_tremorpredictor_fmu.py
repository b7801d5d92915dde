"""Integration tests: the built TremorPredictor.fmu under FMPy."""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore
from tests.fmu_harness import FMI2_ERROR, FmuHarness

H = 0.005
INPUTS = ["tau_tremor_obs_rud", "tau_tremor_obs_fe"]
PREVIEW = [f"pred_tremor_{axis}[{k}]" for axis in ("rud", "fe") for k in range(1, 21)]
FUTURE = [f"tau_tremor_future_{axis}[{k}]" for axis in ("rud", "fe") for k in range(1, 21)]


@pytest.fixture(scope="module")
def predictor_fmu(project_fmu):
    return project_fmu("TremorPredictor")


@pytest.fixture(scope="module")
def predictor(predictor_fmu):
    return FmuHarness(predictor_fmu)


def tremor(n, seed=0):
    t = H * np.arange(n)
    rng = np.random.default_rng(seed)
    return np.column_stack([0.1 * np.sin(2 * np.pi * 4.15 * t + 1) + 0.03 * np.sin(2 * np.pi * 5.5 * t),
                            0.08 * np.sin(2 * np.pi * 4.85 * t + 2)]) + 0.002 * rng.normal(size=(n, 2))


def run_fmu(inst, samples):
    previews, ready = [], []
    for k, row in enumerate(samples):
        inst.slave.setReal([inst.vr[n] for n in INPUTS], [row[0], row[1]])
        previews.append(np.array(inst.get(*PREVIEW)).reshape(2, 20).T)  # on get, from the sample at t
        ready.append(inst.slave.getBoolean([inst.vr["prediction_ready"]])[0])
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    return np.array(previews), np.array(ready)


def test_fmpy_validate_reports_no_problem(predictor_fmu):
    assert validate_fmu(str(predictor_fmu)) == []


def test_model_description_declares_units_and_feedthrough(predictor):
    variables = {v.name: v for v in predictor.md.modelVariables}
    assert variables["pred_tremor_fe[20]"].unit == "N.m"
    assert variables["bmflc_f_high"].unit == "Hz"
    assert variables["bmflc_window"].type == "Integer"
    outputs = {u.variable.name: u for u in predictor.md.outputs}
    assert set(PREVIEW) < set(outputs)
    assert sorted(d.name for d in outputs["pred_tremor_rud[1]"].dependencies) == sorted(INPUTS + FUTURE)
    assert variables["tremor_delay"].unit == "s" and variables["tau_tremor_future_fe[7]"].unit == "N.m"
    assert "upper bound only simulations have" in variables["tau_tremor_future_rud[1]"].description
    assert sorted(d.name for d in outputs["prediction_ready"].dependencies) == ["tau_tremor_obs_fe", "tau_tremor_obs_rud"]


def test_backend_none_outputs_zeros(predictor):
    inst = predictor.initialized("none", backend="none")
    previews, ready = run_fmu(inst, tremor(60))
    assert_allclose(previews, 0.0, atol=0)
    assert ready.all()
    inst.slave.freeInstance()


@pytest.mark.parametrize("parameters,bmflc,history", [
    ({}, BmflcSettings(), 400),
    ({"bmflc_window": 400, "bmflc_stride": 2, "bmflc_reg": 0.01, "history_length": 500},
     BmflcSettings(window=400, stride=2, reg=0.01), 500),
], ids=["thesis", "tuned"])
def test_bmflc_matches_the_core(predictor, parameters, bmflc, history):
    samples = tremor(600)
    inst = predictor.initialized("bmflc", backend="bmflc", tremor_delay=0.0, **parameters)
    previews, ready = run_fmu(inst, samples)
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0, history_length=history), bmflc)
    expected = np.array([core.make_step(k * H, row).copy() for k, row in enumerate(samples)])
    assert np.max(np.abs(previews - expected)) <= 1e-12
    assert not ready[bmflc.window - 2] and ready[bmflc.window - 1]
    assert np.max(np.abs(previews)) > 0.02  # real forecasts (the thesis ridge shrinks them)
    inst.slave.freeInstance()


@pytest.mark.parametrize("parameters,message", [
    ({"backend": "nn"}, "model_file must name a tremor_networks checkpoint when backend is 'nn', got ''"),
    ({"bmflc_window": 600}, "bmflc_window must be <= history_length (400 samples, the history buffer), got 600"),
    ({"bmflc_f_high": 100.0}, "bmflc_f_high must be in [2, 100) Hz (from f_low to Nyquist), got 100.0"),
    ({"bmflc_f_low": 0.0}, "bmflc_f_low must be in (0, 100) Hz (Nyquist at 0.005 s), got 0.0"),
])
def test_bad_parameters_are_an_fmi2_error_at_initialization(predictor, parameters, message):
    assert (FMI2_ERROR, message) in predictor.initialization_error_logs(**parameters)


def test_step_size_other_than_the_sample_time_is_an_fmi2_error(predictor):
    inst = predictor.initialized("coarse")
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert info.value.status == FMI2_ERROR
    assert any("communicationStepSize must equal sample_time (0.005 s), got 0.01 s" in m for _, m in inst.logs)
    inst.slave.freeInstance()


def test_non_finite_tremor_input_is_an_fmi2_error(predictor):
    inst = predictor.initialized("nan")
    with pytest.raises(FMICallException) as info:
        inst.set(tau_tremor_obs_fe=math.nan)
    assert info.value.status == FMI2_ERROR
    assert (FMI2_ERROR, "tau_tremor_obs_fe must be a finite number (N.m), got nan") in inst.logs
    inst.slave.freeInstance()


@pytest.mark.parametrize("backend", ["hold", "oracle"])
def test_baselines_match_the_core(predictor, backend):
    samples = tremor(80)
    future = np.stack([tremor(100)[k + 1:k + 21] for k in range(80)])  # the true tremor at t + k h
    inst = predictor.initialized(backend, backend=backend, tremor_delay=0.01)
    previews = []
    for k, row in enumerate(samples):
        inst.set(tau_tremor_obs_rud=row[0], tau_tremor_obs_fe=row[1], **dict(zip(FUTURE, future[k].T.reshape(-1).tolist())))
        previews.append(np.array(inst.get(*PREVIEW)).reshape(2, 20).T)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    core = TremorPredictorCore(PredictorSettings(backend=backend, tremor_delay=0.01))
    assert_allclose(previews, [core.make_step(k * H, row, f).copy() for k, (row, f) in enumerate(zip(samples, future))], atol=0)
    if backend == "oracle":
        assert_allclose(previews, future, atol=0)
    else:
        assert_allclose(previews[2], np.repeat(samples[2][None], 20, axis=0), atol=0)
    inst.slave.freeInstance()


def test_predictor_fmu_fed_by_the_tremor_source_fmu(project_fmu, predictor):
    """TremorSource -> TremorPredictor in one process as in the loop: the predictor reads
    the observed tremor (one step old, the source's default) and compensates that delay;
    its forecasts equal the core's, and with the tuned settings they track the true
    tremor 100 ms ahead of the loop's clock."""
    from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

    source = FmuHarness(project_fmu("TremorSource")).initialized("source", seed=4)
    inst = predictor.initialized("fed", bmflc_window=400, bmflc_stride=2, bmflc_reg=0.01, tremor_delay=H)
    steps = 800
    forecasts, observed = [], []
    for k in range(steps):
        observed.append(source.get("tau_tremor_obs_rud", "tau_tremor_obs_fe"))  # the source's reading at t = k h
        inst.set(tau_tremor_obs_rud=observed[-1][0], tau_tremor_obs_fe=observed[-1][1])
        forecasts.append(np.array(inst.get(*PREVIEW)).reshape(2, 20).T)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        source.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    truth = TremorSourceCore(TremorSourceSettings(seed=4)).signal.torque(H * np.arange(steps + 20))
    assert_allclose(observed[1:], truth[:steps - 1], atol=1e-13)
    core = TremorPredictorCore(PredictorSettings(tremor_delay=H), BmflcSettings(window=400, stride=2, reg=0.01))
    assert_allclose(forecasts, [core.make_step(k * H, row).copy() for k, row in enumerate(observed)], atol=1e-12)
    ahead = np.array([f[19] for f in forecasts[401:]])
    assert_allclose(ahead, truth[421:steps + 20], atol=0.05)  # made at k h, for (k + 20) h
    for instance in (source, inst):
        instance.slave.freeInstance()


def test_oracle_fed_by_the_source_preview_is_the_true_future(project_fmu, predictor):
    source = FmuHarness(project_fmu("TremorSource")).initialized("source", seed=9, oracle_preview=True)
    inst = predictor.initialized("oracle", backend="oracle")
    forecasts, true = [], []
    for k in range(60):
        true.append(source.get("tau_tremor_rud", "tau_tremor_fe"))
        inst.set(**dict(zip(FUTURE, source.get(*FUTURE))))
        forecasts.append(np.array(inst.get(*PREVIEW)).reshape(2, 20).T)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        source.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    forecasts, true = np.array(forecasts), np.array(true)
    for k in (1, 5, 20):  # made at step j for step j + k: what the plant will integrate then
        assert_allclose(forecasts[:60 - k, k - 1], true[k:], atol=1e-15)
    for instance in (source, inst):
        instance.slave.freeInstance()


def test_nn_backend_in_the_fmu_matches_the_core(tmp_path, predictor):
    from tests.nn_fixtures import make_checkpoint
    from tremor_networks.checkpoint import save_checkpoint

    path = save_checkpoint(tmp_path / "inloop.pt", make_checkpoint(horizon=21))
    samples = tremor(260)
    inst = predictor.initialized("nn", backend="nn", model_file=str(path), tremor_delay=0.005)
    previews, ready = run_fmu(inst, samples)
    core = TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path), tremor_delay=0.005))
    expected = [core.make_step(k * H, row).copy() for k, row in enumerate(samples)]
    assert ready[-1] and not ready[0]
    assert_allclose(previews, expected, rtol=0, atol=1e-12)
    inst.slave.freeInstance()


def test_next_step_timing_publishes_the_forecast_of_the_step_being_entered(predictor):
    """output_timing = next_step: doStep(t) takes the sample at t and publishes the core's
    forecast one sample further (t + 2h .., the preview the controller needs at t + h);
    nothing follows the inputs within a step."""
    samples = tremor(460)
    inst = predictor.initialized("ahead", bmflc_window=400, bmflc_stride=2, bmflc_reg=0.01,
                                 tremor_delay=H, output_timing="next_step")
    core = TremorPredictorCore(PredictorSettings(tremor_delay=H), BmflcSettings(window=400, stride=2, reg=0.01),
                               lead_samples=1)
    expected = np.zeros((20, 2))
    for k, row in enumerate(samples):
        inst.slave.setReal([inst.vr[n] for n in INPUTS], [row[0], row[1]])
        assert_allclose(np.array(inst.get(*PREVIEW)).reshape(2, 20).T, expected, atol=1e-12)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        expected = core.make_step(k * H, row).copy()
    assert np.abs(expected).max() > 0.01  # the forecast is running
    lead0 = TremorPredictorCore(PredictorSettings(tremor_delay=2 * H), BmflcSettings(window=400, stride=2, reg=0.01))
    for k, row in enumerate(samples):
        same = lead0.make_step(k * H, row)
    assert_allclose(same, expected, atol=1e-12)  # one sample of lead = one more sample of delay
    inst.slave.freeInstance()
