"""The predictor's nn backend: the network's forecast on the loop's clock."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore
from tests.nn_fixtures import make_checkpoint
from tremor_networks.checkpoint import save_checkpoint
from tremor_networks.forecaster import NetworkForecast


def feed(core, n, seed=0):
    rng = np.random.default_rng(seed)
    t = 0.005 * np.arange(n)
    out = None
    for k in range(n):
        out = core.make_step(t[k], [0.1 * np.sin(2 * np.pi * 4.0 * t[k]), 0.2 * np.sin(2 * np.pi * 5.0 * t[k])
                              + 0.01 * rng.standard_normal()])
    return out.copy()


@pytest.mark.parametrize("delay_samples", [0, 1])
def test_nn_backend_forecasts_the_loops_horizon(tmp_path, delay_samples):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint(horizon=20 + delay_samples))
    core = TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path),
                                                 tremor_delay=0.005 * delay_samples))
    assert not core.ready
    forecast = feed(core, 300)
    assert core.ready and forecast.shape == (20, 2)
    expected = NetworkForecast(str(path), 0.005, 20 + delay_samples).forecast(core.history)
    assert_allclose(forecast, expected[delay_samples:], rtol=0, atol=1e-12)
    assert np.all(forecast[:, 0] == 0.0)  # axes 'fe': the RUD tremor forecast is zero, as the thesis


def test_checkpoint_with_too_short_a_horizon_is_refused(tmp_path):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint(horizon=20))
    with pytest.raises(ValueError, match="forecasts 20 samples, but 20 samples behind a tremor_delay of 1 "
                                         "samples need at least 21"):
        TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path), tremor_delay=0.005))


def test_a_long_horizon_checkpoint_serves_several_delays(tmp_path):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint(horizon=28))
    full = NetworkForecast(str(path), 0.005, 28)
    for delay_samples in (1, 4, 8):
        core = TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path),
                                                     tremor_delay=0.005 * delay_samples))
        forecast = feed(core, 250)
        assert_allclose(forecast, full.forecast(core.history)[delay_samples:delay_samples + 20], rtol=0, atol=1e-12)


def test_history_shorter_than_the_network_window_is_refused(tmp_path):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint())
    with pytest.raises(ValueError, match=r"history_length must be >= 200 samples .* got 100"):
        TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path), history_length=100, tremor_delay=0.0),
                            BmflcSettings(window=100))


@pytest.mark.parametrize("engine", ["onnxruntime", "torchscript"])
def test_nn_engine_setting_selects_the_engine(tmp_path, engine):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint())
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0, backend="nn", model_file=str(path), nn_engine=engine))
    assert core.backend.network.engine == engine
    forecast = feed(core, 210)
    expected = NetworkForecast(str(path), 0.005, 20, engine="torchscript").forecast(core.history)
    assert_allclose(forecast, expected, rtol=0, atol=1e-5)


def test_unknown_nn_engine_is_rejected_with_the_allowed_set():
    problems = PredictorSettings(backend="nn", model_file="x.pt", nn_engine="onnx").validate()
    assert problems == ["nn_engine must be one of 'onnxruntime', 'torchscript', got 'onnx'"]


def test_default_nn_engine_is_onnxruntime():
    assert PredictorSettings().nn_engine == "onnxruntime"
