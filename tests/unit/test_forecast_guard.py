"""Tests of the forecast guard (``predictor_fmu.forecast_guard``) against independent
references: its high-pass is scipy's Butterworth design, its measured share of a two-tone
signal is the one the filter's frequency response (scipy.signal.sosfreqz) gives, and on
the predictor it leaves every forecast of an in-band signal as it is and hands over the
hold, on the ringing axis only, once a tone above the band takes more than its share."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy import signal

from cosim_common.settings import SettingsError
from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.forecast_guard import ForecastGuard, highpass_sections
from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore

H = 0.005


@pytest.mark.parametrize("frequency", [5.0, 12.0, 40.0])
def test_the_highpass_is_scipys_fourth_order_butterworth(frequency):
    reference = signal.butter(4, frequency, "highpass", fs=1 / H, output="sos")
    ours = highpass_sections(frequency, H)
    w = np.linspace(0.1, 99.0, 400)
    _, h_ours = signal.sosfreqz(ours, worN=w, fs=1 / H)
    _, h_ref = signal.sosfreqz(reference, worN=w, fs=1 / H)
    assert_allclose(h_ours, h_ref, rtol=1e-10, atol=1e-13)


def two_tones(steps, low=(0.1, 5.0), high=(0.0, 20.0)):
    t = np.arange(steps) * H
    return np.sin(2 * math.pi * low[1] * t) * low[0] + np.sin(2 * math.pi * high[1] * t + 0.3) * high[0]


def test_the_measured_share_is_the_filters_response_to_two_tones():
    (a, f_low), (b, f_high) = (0.1, 5.0), (0.02, 20.0)
    guard = ForecastGuard(12.0, 0.99, 0.0, 1.0, H, axes=1)
    x = two_tones(4000, (a, f_low), (b, f_high))
    shares = []
    for k, value in enumerate(x):
        guard.update([value], armed=True)
        if k >= 2000:
            shares.append(guard.share[0] ** 2)
    _, response = signal.sosfreqz(signal.butter(4, 12.0, "highpass", fs=1 / H, output="sos"),
                                  worN=[f_low, f_high], fs=1 / H)
    expected = (abs(response[0]) ** 2 * a * a + abs(response[1]) ** 2 * b * b) / (a * a + b * b)
    assert math.sqrt(np.mean(shares)) == pytest.approx(math.sqrt(expected), rel=0.02)
    assert not guard.tripped[0]


def guarded_predictor(**overrides):
    settings = PredictorSettings(backend="bmflc", tremor_delay=0.02, **overrides)
    return TremorPredictorCore(settings, BmflcSettings(window=400, stride=2, reg=0.01))


def test_in_band_forecasts_pass_unchanged_and_a_ringing_axis_gets_the_hold():
    guarded, plain = guarded_predictor(guard_frequency=12.0, guard_share=0.15), guarded_predictor()
    steps = 1200
    calm = two_tones(steps)                                    # 5 Hz, nothing above the band
    ring = calm + two_tones(steps, (0.0, 5.0), (0.1, 14.0)) * (np.arange(steps) >= 700)
    tripped_at = None
    for k in range(steps):
        sample = (calm[k], ring[k])
        forecast = guarded.make_step(k * H, sample).copy()
        reference = plain.make_step(k * H, sample)
        assert_array_equal(forecast[:, 0], reference[:, 0])    # the calm axis: never touched
        if guarded.guard_tripped[1]:
            tripped_at = k if tripped_at is None else tripped_at
            assert_array_equal(forecast[:, 1], np.full(len(forecast), ring[k]))
        else:
            assert_array_equal(forecast[:, 1], reference[:, 1])
    assert not guarded.guard_tripped[0]
    # a 14 Hz tone as large as the 5 Hz one: through the high-pass (|H| = 0.88) a share of 0.62
    # and a mean square of 0.0039 (N.m)^2 in steady state, which the running mean (0.25 s)
    # brings past the floor's 0.05^2 after 0.25 ln(1 / (1 - 0.0025 / 0.0039)) = 0.26 s, plus
    # the high-pass's own delay (about 0.03 s)
    assert tripped_at is not None and 0.24 < (tripped_at - 700) * H < 0.33


def test_an_axis_of_noise_alone_stays_below_the_floor_whatever_its_share():
    guard = ForecastGuard(12.0, 0.15, 0.05, 0.25, H)
    noise = np.random.default_rng(0).normal(0.0, 0.01, (2000, 2))   # white: most of it above 12 Hz
    for k, sample in enumerate(noise):
        guard.update(sample * (1.0 if k < 1000 else 8.0), armed=True)
        if k == 999:
            assert (guard.share > 0.5).all() and not guard.tripped.any()
    assert guard.tripped.all()                                       # 0.08 N.m of it: past the floor


def test_the_guard_waits_for_the_backend_and_a_replaced_sample_counts_once():
    guard_a, guard_b = (ForecastGuard(12.0, 0.15, 0.02, 0.25, H) for _ in range(2))
    x = two_tones(300, (0.1, 5.0), (0.1, 30.0))
    for value in x:
        guard_a.update([value, value], armed=False)
        guard_b.update([0.0, 0.0], armed=False)
        guard_b.update([value, value], armed=False, replace=True)
    assert not guard_a.tripped.any()                            # ringing, but not armed
    assert_array_equal(guard_a.share, guard_b.share)
    guard_a.update([x[-1]] * 2, armed=True)
    assert guard_a.tripped.all()


def test_guard_settings_are_checked():
    with pytest.raises(SettingsError) as error:
        guarded_predictor(guard_frequency=150.0, guard_share=1.0, guard_floor=-1.0, guard_window=0.0)
    text = str(error.value)
    for field in ("guard_frequency", "guard_share", "guard_floor", "guard_window"):
        assert field in text
    assert guarded_predictor().guard is None
