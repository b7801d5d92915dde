"""The in-loop forecaster: the predictor's forecast(history) contract, the torch model's
forecast to 1e-5 by either engine (ONNX Runtime, TorchScript), and refusal of a checkpoint
for another rate or horizon or of an unknown engine."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tests.nn_fixtures import eager_forecast as _eager
from tests.nn_fixtures import make_checkpoint as _checkpoint
from tests.nn_fixtures import observed_history as _history
from tremor_networks.checkpoint import save_checkpoint
from tremor_networks.forecaster import NetworkForecast


@pytest.mark.parametrize("via_file, engine", [(False, "onnxruntime"), (True, "onnxruntime"),
                                              (False, "torchscript"), (True, "compiled")])
def test_forecast_reproduces_the_torch_model(tmp_path, via_file, engine):
    checkpoint = _checkpoint()
    source = save_checkpoint(tmp_path / "inloop.pt", checkpoint) if via_file else checkpoint
    backend = NetworkForecast(source, sample_time=0.005, horizon=20, engine=engine)
    assert backend.engine == engine
    history = _history(300)
    forecast = backend.forecast(history)
    assert forecast.shape == (20, 2)
    assert_allclose(forecast[:, 1], _eager(checkpoint, history.last(200)[:, 1]), rtol=0, atol=1e-5)
    assert_allclose(forecast[:, 0], 0.0)   # axes 'fe': RUD tremor taken as zero, as the thesis
    assert np.ptp(forecast[:, 1]) > 0
    history.push([0.0, 0.3])    # the next step sees the new sample
    assert_allclose(backend.forecast(history)[:, 1], _eager(checkpoint, history.last(200)[:, 1]), atol=1e-5)


@pytest.mark.parametrize("engine", ["onnxruntime", "torchscript", "compiled"])
def test_both_axes_use_the_same_network(engine):
    checkpoint = _checkpoint()
    backend = NetworkForecast(checkpoint, 0.005, 20, axes="both", engine=engine)
    history = _history(250, seed=2)
    forecast = backend.forecast(history)
    for column in (0, 1):
        assert_allclose(forecast[:, column], _eager(checkpoint, history.last(200)[:, column]), atol=1e-5)


def test_zero_until_one_second_of_history():
    backend = NetworkForecast(_checkpoint(), 0.005, 20)
    assert backend.input_samples == 200
    history = _history(199)
    assert not backend.ready(history)
    assert_allclose(backend.forecast(history), 0.0)
    history.push([0.0, 0.1])
    assert backend.ready(history)
    assert np.any(backend.forecast(history) != 0.0)


def test_other_rate_and_horizon_are_refused_naming_both_values():
    checkpoint = _checkpoint(rate_hz=1000.0, horizon=100)
    with pytest.raises(SettingsError) as error:
        NetworkForecast(checkpoint, sample_time=0.005, horizon=20)
    problems = error.value.problems
    assert len(problems) == 2
    assert "1000 Hz" in problems[0] and "200 Hz" in problems[0]
    assert "100 samples" in problems[1] and "20 samples" in problems[1]
    with pytest.raises(SettingsError, match="trained at 200 Hz, but the predictor samples at 100 Hz"):
        NetworkForecast(_checkpoint(), sample_time=0.01, horizon=20)


def test_multichannel_checkpoint_is_refused():
    with pytest.raises(SettingsError, match="one-channel network"):
        NetworkForecast(_checkpoint(inputs=("emg_flexor", "tau_fe")), 0.005, 20)


def test_unknown_engine_is_refused_naming_the_engines():
    with pytest.raises(SettingsError, match=r"engine must be one of 'onnxruntime', 'torchscript', 'compiled', got 'tvm'"):
        NetworkForecast(_checkpoint(), 0.005, 20, engine="tvm")


def test_int8_weights_quantise_the_large_dense_layers_only_and_stay_close():
    from tremor_networks import NetworkSettings
    from tremor_networks.architectures import build_network
    from tremor_networks.inference import OnnxRuntimeRunner

    torch.manual_seed(0)
    model = build_network(NetworkSettings("mlp", output_activation="linear"), 200, 1, 20).eval()
    x = np.random.default_rng(0).uniform(0, 1, (1, 200, 1)).astype(np.float32)
    outputs = {}
    for weights in ("float32", "int8"):
        runner = OnnxRuntimeRunner(model, 200, 1, weights=weights)
        runner.input[:] = x
        outputs[weights] = runner.run().copy()
    with torch.no_grad():
        eager = model(torch.from_numpy(x)).numpy()
    assert_allclose(outputs["float32"], eager, atol=1e-5)
    error = np.abs(outputs["int8"] - eager).max()
    # quantised (not equal), the forecast still there: the accuracy cost is measured by benchmarks/nn_inference.py
    assert 0 < error < 0.5 * np.sqrt(np.mean(eager**2))
    # the in-loop fixture's Dense layers are all small: int8 leaves it exact
    checkpoint, history = _checkpoint(), _history(300)
    exact = NetworkForecast(checkpoint, sample_time=0.005, horizon=20).forecast(history)[:, 1].copy()
    assert_allclose(NetworkForecast(checkpoint, 0.005, 20, weights="int8").forecast(history)[:, 1], exact, atol=1e-6)
    with pytest.raises(SettingsError, match="onnxruntime"):
        NetworkForecast(checkpoint, sample_time=0.005, horizon=20, engine="torchscript", weights="int8")
    with pytest.raises(SettingsError, match="weights must be one of"):
        NetworkForecast(checkpoint, sample_time=0.005, horizon=20, weights="bfloat16")
    with pytest.raises(SettingsError, match="weights 'float16' need engine 'compiled'"):
        NetworkForecast(checkpoint, sample_time=0.005, horizon=20, engine="onnxruntime", weights="float16")


def test_low_rank_weights_are_the_truncated_svd_of_the_large_dense_layers():
    """Eckart-Young: each large layer's rank-r weight is its best rank-r approximation, the
    error (Frobenius) the root sum of squares of the singular values left out; the small
    layer stays as it was; both engines run that function under ``weights='rank8'``."""
    from tremor_networks import NetworkSettings
    from tremor_networks.architectures import build_network
    from tremor_networks.inference import batch_runner, low_rank_copy

    torch.manual_seed(0)
    # Dense 200 -> 400 (80000 weights), 400 -> 300 (120000): large; 300 -> 20: small
    model = build_network(NetworkSettings("mlp", output_activation="linear", mlp_units=(400, 300)), 200, 1, 20).eval()
    low = low_rank_copy(model, 8)
    for layer, factorised in zip(model.hidden, low.hidden):
        first, second = factorised
        weight = layer.weight.detach().double()
        sigma = torch.linalg.svdvals(weight)
        error = torch.linalg.matrix_norm((second.weight @ first.weight).detach().double() - weight)
        assert float(error) == pytest.approx(float(torch.sqrt((sigma[8:] ** 2).sum())), rel=1e-4)
        assert torch.equal(second.bias, layer.bias)
    assert torch.equal(low.out.weight, model.out.weight)
    x = np.random.default_rng(0).uniform(0, 1, (1, 200, 1)).astype(np.float32)
    with torch.no_grad():
        want = low(torch.from_numpy(x)).numpy()
        assert not np.allclose(want, model(torch.from_numpy(x)).numpy(), atol=1e-3)
    for engine in ("onnxruntime", "torchscript"):
        runner = batch_runner(model, 200, 1, engine=engine, weights="rank8")
        runner.input[:] = x
        assert_allclose(runner.run(), want, atol=1e-5)
