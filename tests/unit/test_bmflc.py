"""Unit tests of the BMFLC fit and forecast (thesis eq. 3.16-3.26), no FMI."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from predictor_fmu.bmflc import (BmflcPredictor, BmflcSettings, IllConditionedFit, fit_amplitudes_qp,
                                 model_frequencies, regressor)
from predictor_fmu.evaluation import evaluate, signal_record
from predictor_fmu.predictor import PredictorSettings

H = 0.005
TUNED = BmflcSettings(window=400, stride=2, reg=0.01)  # the tuned settings the shipped scenarios use


def window_of(signal, t_now, settings):
    """The last M samples of ``signal`` (a function of time) up to ``t_now``, and their times."""
    times = t_now + H * np.arange(-settings.window + 1, 1)
    return signal(times), times


def tremor(t):
    t = np.asarray(t)
    return np.column_stack([0.1 * np.sin(2 * np.pi * 4.3 * t) + 0.05 * np.cos(2 * np.pi * 5.1 * t),
                            0.08 * np.sin(2 * np.pi * 3.7 * t + 1.0) - 0.02 * np.cos(2 * np.pi * 6.4 * t)])


@pytest.mark.parametrize("settings", [BmflcSettings(), TUNED, BmflcSettings(window=60, stride=1, reg=0.5, components=8)],
                         ids=["thesis", "tuned", "short"])
@pytest.mark.parametrize("t_now", [0.0, 12.345, 3600.0])
def test_closed_form_equals_the_cvxpy_piqp_qp(settings, t_now):
    """The Cholesky solution in relative time, rotated to absolute time, equals the QP of
    eq. 3.25 solved in absolute time (as the thesis writes it) to 1e-8."""
    samples, times = window_of(tremor, t_now, settings)
    predictor = BmflcPredictor(settings, H, 20)
    fitted = np.arange(settings.window)[predictor.window_slice]
    phi_qp = fit_amplitudes_qp(samples[fitted], times[fitted], settings)
    phi = predictor.absolute_amplitudes(samples, t_now)
    assert np.max(np.abs(phi - phi_qp)) < 1e-8
    assert np.max(np.abs(phi)) > 1e-3  # a real fit, not two zero vectors


def test_forecast_is_the_fitted_model_at_future_times():
    """eq. 3.26: the forecast is J(t + k h)^T phi with phi in absolute time."""
    settings, t_now = BmflcSettings(), 7.3
    samples, _ = window_of(tremor, t_now, settings)
    predictor = BmflcPredictor(settings, H, 20)
    phi = predictor.absolute_amplitudes(samples, t_now).reshape(2, -1)
    future = regressor(t_now + H * np.arange(1, 21), model_frequencies(settings))
    assert_allclose(predictor.forecast(samples), future @ phi.T, atol=1e-12)


def test_fit_uses_every_stride_th_sample_back_from_the_newest():
    settings = BmflcSettings(window=150, stride=5)
    predictor = BmflcPredictor(settings, H, 20)
    assert settings.fit_points == 30  # the thesis defaults: 30 samples fit 32 amplitudes per axis
    indices = np.arange(150)[predictor.window_slice]
    assert indices[-1] == 149 and np.all(np.diff(indices) == 5) and len(indices) == 30
    assert_allclose(predictor.fit_times, -H * 5 * np.arange(29, -1, -1))
    samples = np.random.default_rng(0).normal(size=(150, 2))
    perturbed = samples.copy()
    perturbed[np.setdiff1d(np.arange(150), indices)] += 1.0  # samples between the fitted ones
    assert_allclose(predictor.forecast(perturbed), predictor.forecast(samples), atol=0)


def test_forecast_late_in_a_long_run_matches_the_absolute_time_fit():
    """After 10^5 s of run the core still fits a window of relative times (its normal
    matrix is the one factored at construction); the thesis's absolute-time model,
    evaluated at the future times, gives the same forecast to 1e-9 N*m (the absolute
    phases themselves lose digits at such t, which is why the core avoids them)."""
    predictor = BmflcPredictor(TUNED, H, 20)
    t_now = 100000.0
    late, _ = window_of(tremor, t_now, TUNED)
    phi = predictor.absolute_amplitudes(late, t_now).reshape(2, -1)
    future = regressor(t_now + H * np.arange(1, 21), model_frequencies(TUNED))
    assert_allclose(predictor.forecast(late), future @ phi.T, atol=1e-9)
    assert_allclose(predictor.forecast(late), tremor(t_now + H * np.arange(1, 21)), atol=0.02)
    assert predictor.condition < 1e5


def test_axes_are_fitted_independently():
    settings = BmflcSettings()
    samples, _ = window_of(tremor, 3.0, settings)
    predictor = BmflcPredictor(settings, H, 20)
    only_rud = samples.copy()
    only_rud[:, 1] = 0.0
    assert_allclose(predictor.forecast(only_rud)[:, 0], predictor.forecast(samples)[:, 0], atol=1e-15)
    assert_allclose(predictor.forecast(only_rud)[:, 1], 0.0, atol=1e-15)


def test_noise_free_sinusoids_on_the_model_grid_are_predicted_100_ms_ahead():
    """R^2 > 0.999 at t + 20 h (100 ms) on a sum of sinusoids at the model's own
    frequencies, with a long window and a negligible ridge."""
    scores = evaluate(signal_record("grid", duration=10.0), PredictorSettings(tremor_delay=0.0, history_length=400),
                      BmflcSettings(window=400, stride=2, reg=1e-6))
    assert np.all(scores.r2[19] > 0.999)
    assert np.all(scores.r2 > 0.999)


def test_thesis_defaults_and_tuned_settings_on_a_clean_three_component_tremor():
    """A quick check: R^2 at 100 ms about 0.24 with the thesis defaults (30
    samples fit 32 amplitudes under S = 50), about 0.98 with M = 400, Delta = 2, S = 0.01."""
    record = signal_record("three-component", duration=10.0)
    thesis = evaluate(record, PredictorSettings(tremor_delay=0.0), BmflcSettings())
    tuned = evaluate(record, PredictorSettings(tremor_delay=0.0, history_length=400), TUNED)
    assert_allclose(thesis.r2[19], 0.24, atol=0.03)
    assert_allclose(tuned.r2[19], 0.98, atol=0.01)
    assert np.all(np.diff(thesis.r2[:, 0]) < 0.02)  # the error grows with the horizon


@pytest.mark.parametrize("changes,message", [
    ({"window": 3, "stride": 5}, "window must be >= stride (5 samples) so that at least one sample is fitted, got 3"),
    ({"f_low": 0.0}, "f_low must be in (0, 100) Hz (Nyquist at 0.005 s), got 0.0"),
    ({"f_high": 100.0}, "f_high must be in [2, 100) Hz (from f_low to Nyquist), got 100.0"),
    ({"f_low": 8.0}, "f_high must be in [8, 100) Hz (from f_low to Nyquist), got 7.0"),
    ({"components": 0}, "components must be an integer in [1, 200], got 0"),
    ({"stride": 2.5}, "stride must be an integer in [1, 10000] samples, got 2.5"),
    ({"reg": -1.0}, "reg must be in [0, 1e+06] (-), got -1.0"),
    ({"weight": 0.0}, "weight must be in (0, 1e+06] (-), got 0.0"),
])
def test_bad_settings_are_rejected_with_the_field_range_and_value(changes, message):
    settings = BmflcSettings(**changes)
    assert message in settings.validate(H)
    with pytest.raises(SettingsError):
        BmflcPredictor(settings, H, 20)


def test_every_problem_is_reported_at_once():
    problems = BmflcSettings(window=0, f_low=-1.0, reg=-2.0, weight=-1.0).validate(H)
    assert len(problems) == 4


def test_an_unregularised_underdetermined_fit_is_refused():
    with pytest.raises(IllConditionedFit, match="raise bmflc_reg above 0"):
        BmflcPredictor(BmflcSettings(reg=0.0), H, 20)  # 30 samples, 32 amplitudes per axis
