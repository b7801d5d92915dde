"""Unit tests of the tremor predictor core: history buffer, backends, warm-up, settings."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from predictor_fmu.bmflc import BmflcPredictor, BmflcSettings
from predictor_fmu.predictor import (PREVIEW_STEPS, PredictorSettings, TremorHistory, TremorPredictorCore,
                                     bmflc_settings_from)

H = 0.005


def samples(n, seed=0):
    t = H * np.arange(n)
    rng = np.random.default_rng(seed)
    return np.column_stack([0.1 * np.sin(2 * np.pi * 4.4 * t + rng.uniform(0, 6)),
                            0.07 * np.sin(2 * np.pi * 5.2 * t + rng.uniform(0, 6))])


def test_history_returns_the_newest_samples_oldest_first():
    history = TremorHistory(5, axes=2)
    for i in range(12):
        history.push((i, -i))
    assert_allclose(history.last(5)[:, 0], [7, 8, 9, 10, 11])
    assert_allclose(history.last(2)[:, 1], [-10, -11])
    assert history.samples_seen == 12


def test_backend_none_forecasts_zero():
    core = TremorPredictorCore(PredictorSettings(backend="none"))
    for i, sample in enumerate(samples(50)):
        assert_allclose(core.make_step(i * H, sample), 0.0, atol=0)
        assert core.ready


def test_bmflc_forecasts_zero_until_a_full_window_then_the_fit():
    """In the first M - 1 steps there is no full window: zero forecast, ready False; from
    the M-th sample on, the forecast of the last M samples."""
    settings = BmflcSettings()
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0), settings)
    model = BmflcPredictor(settings, H, PREVIEW_STEPS)
    data = samples(400)
    for i, sample in enumerate(data):
        forecast = core.make_step(i * H, sample)
        if i < settings.window - 1:
            assert not core.ready
            assert_allclose(forecast, 0.0, atol=0)
        else:
            assert core.ready
            assert_allclose(forecast, model.forecast(data[i - settings.window + 1:i + 1]), atol=1e-15)
    assert np.max(np.abs(forecast)) > 0.01


def test_bmflc_window_longer_than_the_history_buffer_is_rejected():
    problems = PredictorSettings(history_length=100).validate(BmflcSettings(window=150))
    assert problems == ["bmflc_window must be <= history_length (100 samples, the history buffer), got 150"]
    with pytest.raises(SettingsError):
        TremorPredictorCore(PredictorSettings(history_length=100), BmflcSettings(window=150))


@pytest.mark.parametrize("settings,bmflc,message", [
    (PredictorSettings(backend="nn"), BmflcSettings(),
     "model_file must name a tremor_networks checkpoint when backend is 'nn', got ''"),
    (PredictorSettings(backend="kalman"), BmflcSettings(),
     "backend must be one of 'none', 'hold', 'bmflc', 'oracle', 'nn', got 'kalman'"),
    (PredictorSettings(), BmflcSettings(f_high=120.0),
     "bmflc_f_high must be in [2, 100) Hz (from f_low to Nyquist), got 120.0"),
    (PredictorSettings(sample_time=0.01), BmflcSettings(f_high=60.0),
     "bmflc_f_high must be in [2, 50) Hz (from f_low to Nyquist), got 60.0"),
    (PredictorSettings(history_length=0), BmflcSettings(), "history_length must be an integer in [1, 100000] samples, got 0"),
])
def test_bad_predictor_settings_name_the_parameter(settings, bmflc, message):
    assert message in settings.validate(bmflc)


def test_bmflc_settings_from_prefixed_parameters():
    values = {"bmflc_window": 400, "bmflc_stride": 2, "bmflc_components": 12, "bmflc_f_low": 3.0,
              "bmflc_f_high": 6.0, "bmflc_reg": 0.01, "bmflc_weight": 2.0}
    assert bmflc_settings_from(values) == BmflcSettings(400, 2, 12, 3.0, 6.0, 0.01, 2.0)
