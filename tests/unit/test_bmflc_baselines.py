"""Unit tests of the predictor's baselines and of its sensor-delay handling (no FMI):
backend hold (newest sample over the horizon), backend oracle (the true future, an upper
bound), and BMFLC forecasting t + k h from samples a sensor delivers late."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from predictor_fmu.bmflc import BmflcPredictor, BmflcSettings
from predictor_fmu.evaluation import TorqueTrace, evaluate, observe, signal_record
from predictor_fmu.predictor import PREVIEW_STEPS, PredictorSettings, TremorPredictorCore

H = 0.005


def tremor(t):
    """Two sinusoids on the default BMFLC frequency grid (2-7 Hz, 1/3 Hz apart)."""
    return np.column_stack([0.1 * np.sin(2 * np.pi * 4.0 * t + 0.3), 0.07 * np.sin(2 * np.pi * 5.0 * t + 1.1)])


def test_hold_repeats_the_newest_measured_sample_over_the_horizon():
    core = TremorPredictorCore(PredictorSettings(backend="hold", tremor_delay=0.01))
    data = tremor(H * np.arange(30))
    for i, sample in enumerate(data):
        forecast = core.make_step(i * H, sample)
        assert forecast.shape == (PREVIEW_STEPS, 2)
        if i < 2:  # the first ceil(10 ms / 5 ms) inputs precede the first measurement
            assert not core.ready
            assert_allclose(forecast, 0.0, atol=0)
        else:
            assert core.ready
            assert_allclose(forecast, np.repeat(sample[None], PREVIEW_STEPS, axis=0), atol=0)


def test_oracle_passes_the_true_future_through_and_needs_it():
    core = TremorPredictorCore(PredictorSettings(backend="oracle"))
    assert core.needs_future and core.ready
    future = tremor(H * np.arange(1, 21))
    assert_allclose(core.make_step(0.0, (0.0, 0.0), future), future, atol=0)
    with pytest.raises(ValueError, match="backend 'oracle' needs the true future tremor"):
        core.make_step(H, (0.0, 0.0))
    with pytest.raises(ValueError, match=r"must have shape \(20, 2\), got \(19, 2\)"):
        core.make_step(2 * H, (0.0, 0.0), future[:19])
    assert not TremorPredictorCore(PredictorSettings(backend="bmflc")).needs_future


def test_bmflc_with_a_sensor_delay_forecasts_the_loop_clock():
    """Samples measured 10 ms late: the forecast made at t (newest sample from t - 10 ms)
    is BMFLC's forecast 10 ms + k h past that sample; it waits for a full window of
    measured samples (M + 2 inputs)."""
    bmflc = BmflcSettings(window=400, stride=2, reg=1e-6)  # a negligible ridge: an exact fit on the grid
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.01, history_length=400), bmflc)
    model = BmflcPredictor(bmflc, H, PREVIEW_STEPS, lead=0.01)
    t = H * np.arange(600)
    observed = np.vstack([np.zeros((2, 2)), tremor(t[:-2])])  # what the source's sensor reports
    for i, sample in enumerate(observed):
        forecast = core.make_step(i * H, sample)
        assert core.ready == (i >= 401)
        if i == 401:
            assert_allclose(forecast, model.forecast(observed[2:402]), atol=1e-15)
    truth = tremor(t[-1] + H * np.arange(1, 21))  # for t + k h of the loop's clock
    assert_allclose(forecast, truth, atol=1e-3)
    uncompensated = BmflcPredictor(bmflc, H, PREVIEW_STEPS).forecast(observed[-400:])
    assert np.max(np.abs(uncompensated - truth)) > 0.01


def test_bmflc_lead_is_the_forecast_shifted_in_time():
    bmflc = BmflcSettings(window=400, stride=2, reg=0.01)
    t = H * np.arange(400)
    shifted = BmflcPredictor(bmflc, H, PREVIEW_STEPS, lead=0.015).forecast(tremor(t))
    longer = BmflcPredictor(bmflc, H, PREVIEW_STEPS + 3).forecast(tremor(t))
    assert_allclose(shifted, longer[3:], atol=1e-15)
    with pytest.raises(ValueError, match="BMFLC lead must be >= 0 s, got -0.005"):
        BmflcPredictor(bmflc, H, PREVIEW_STEPS, lead=-0.005)


@pytest.mark.parametrize("settings,message", [
    (PredictorSettings(tremor_delay=-0.005), "tremor_delay must be in [0, 1] s, got -0.005"),
    (PredictorSettings(tremor_delay=float("inf")), "tremor_delay must be a finite number s, got inf"),
])
def test_bad_delay_is_rejected(settings, message):
    assert message in settings.validate(BmflcSettings())


def test_observe_delays_a_record_by_whole_samples_and_adds_seeded_noise():
    record = signal_record("three-component", duration=1.0)
    observed = observe(record, 0.015)
    assert_allclose(observed[:3], 0.0, atol=0)
    assert_allclose(observed[3:], record.torque[:-3], atol=0)
    assert np.array_equal(observe(record, 0.0, 0.01, seed=3), observe(record, 0.0, 0.01, seed=3))
    assert_allclose((observe(record, 0.0, 0.01, seed=3) - record.torque).std(), 0.01, rtol=0.1)
    with pytest.raises(ValueError, match="tremor_delay must be a whole number of samples of the record "
                                         r"\(0.005 s\) to evaluate on a sampled record, got 0.0075 s"):
        observe(record, 0.0075)


def test_hold_scores_are_the_tremor_increments_and_the_oracle_is_exact():
    """The 1-step-ahead error of hold with a delay of d samples is the RMS of the tremor's
    (d + 1)-sample increments; its full-horizon error pools k = 1..N; the oracle is exact."""
    record = signal_record("three-component", duration=6.0)
    hold = evaluate(record, PredictorSettings(backend="hold", tremor_delay=H), BmflcSettings())
    n, origins = len(record.time), np.arange(1, len(record.time) - PREVIEW_STEPS)
    one_step = record.torque[origins + 1] - record.torque[origins - 1]
    assert_allclose(hold.rmse[0], np.sqrt(np.mean(one_step**2, axis=0)), rtol=1e-12)
    every_step = [record.torque[origins + k] - record.torque[origins - 1] for k in range(1, 21)]
    assert_allclose(hold.rmse_horizon, np.sqrt(np.mean(np.square(every_step), axis=(0, 1))), rtol=1e-12)
    assert hold.forecasts == n - PREVIEW_STEPS - 1
    assert np.all(hold.r2[0] > hold.r2_horizon) and np.all(hold.rmse[0] < hold.rmse_horizon)
    oracle = evaluate(record, PredictorSettings(backend="oracle", tremor_delay=H), BmflcSettings())
    assert_allclose(oracle.rmse, 0.0, atol=0)
    assert_allclose(oracle.r2_horizon, 1.0, atol=0)


def test_horizon_scores_pool_the_steps():
    t = H * np.arange(200)
    record = TorqueTrace("ramp", t, np.column_stack([np.sin(t), np.cos(3 * t)]))
    from predictor_fmu.evaluation import score_forecasts

    rng = np.random.default_rng(0)
    forecasts = rng.normal(size=(200, PREVIEW_STEPS, 2))
    scores = score_forecasts(record, forecasts, np.ones(200, dtype=bool), np.zeros(200))
    assert_allclose(scores.rmse_horizon, np.sqrt(np.mean(scores.rmse**2, axis=0)), rtol=1e-12)
    origins = np.arange(200 - PREVIEW_STEPS)
    truth = np.stack([record.torque[origins + k] for k in range(1, 21)])
    guess = np.stack([forecasts[origins, k - 1] for k in range(1, 21)])
    spread = np.sum((truth - truth.mean(axis=1, keepdims=True)) ** 2, axis=(0, 1))
    assert_allclose(scores.r2_horizon, 1 - np.sum((truth - guess) ** 2, axis=(0, 1)) / spread, rtol=1e-12)
