"""The predictor's nn backend: the network's forecast on the loop's clock."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore
from tests.nn_fixtures import eager_forecast, make_checkpoint
from tremor_networks.checkpoint import save_checkpoint


def feed(core, n, seed=0):
    """The core's last forecast after ``n`` samples, and the FE samples it was fed."""
    rng = np.random.default_rng(seed)
    t = 0.005 * np.arange(n)
    fe = 0.2 * np.sin(2 * np.pi * 5.0 * t) + 0.01 * rng.standard_normal(n)
    out = None
    for k in range(n):
        out = core.make_step(t[k], [0.1 * np.sin(2 * np.pi * 4.0 * t[k]), fe[k]])
    return out.copy(), fe


@pytest.mark.parametrize("delay_samples", [0, 1])
def test_nn_backend_forecasts_the_loops_horizon(tmp_path, delay_samples):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint(horizon=20 + delay_samples))
    core = TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path),
                                                 tremor_delay=0.005 * delay_samples))
    assert not core.ready
    forecast, fe = feed(core, 300)
    assert core.ready and forecast.shape == (20, 2)
    # the network's forecast from the newest 200 samples, past the delay: t + k h of the loop
    expected = eager_forecast(make_checkpoint(horizon=20 + delay_samples), fe[-200:])
    assert_allclose(forecast[:, 1], expected[delay_samples:], rtol=0, atol=1e-5)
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
    for delay_samples in (1, 4, 8):
        core = TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path),
                                                     tremor_delay=0.005 * delay_samples))
        forecast, fe = feed(core, 250)
        full = eager_forecast(make_checkpoint(horizon=28), fe[-200:])
        assert_allclose(forecast[:, 1], full[delay_samples:delay_samples + 20], rtol=0, atol=1e-5)


def test_history_shorter_than_the_network_window_is_refused(tmp_path):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint())
    with pytest.raises(ValueError, match=r"history_length must be >= 200 samples .* got 100"):
        TremorPredictorCore(PredictorSettings(backend="nn", model_file=str(path), history_length=100, tremor_delay=0.0),
                            BmflcSettings(window=100))


@pytest.mark.parametrize("engine", ["onnxruntime", "torchscript", "compiled"])
def test_nn_engine_setting_selects_the_engine(tmp_path, engine):
    path = tmp_path / "net.pt"
    save_checkpoint(path, make_checkpoint())
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0, backend="nn", model_file=str(path), nn_engine=engine))
    assert core.backend.network.engine == engine
    forecast, fe = feed(core, 210)
    assert_allclose(forecast[:, 1], eager_forecast(make_checkpoint(), fe[-200:]), rtol=0, atol=1e-5)


def test_unknown_nn_engine_is_rejected_with_the_allowed_set():
    problems = PredictorSettings(backend="nn", model_file="x.pt", nn_engine="onnx").validate()
    assert problems == ["nn_engine must be one of 'onnxruntime', 'torchscript', 'compiled', got 'onnx'"]


def test_nn_weights_that_the_engine_cannot_run_are_rejected():
    assert PredictorSettings(backend="nn", model_file="x.pt", nn_engine="onnxruntime",
                             nn_weights="float16").validate() == ["nn_weights 'float16' need engine 'compiled'"]
    assert PredictorSettings(backend="nn", model_file="x.pt", nn_weights="float16").validate() == []   # compiled


def test_default_nn_engine_is_the_compiled_kernel():
    assert PredictorSettings().nn_engine == "compiled"
