"""Known-answer tests of the section-2.2 filters (tremor_data.preprocessing)."""
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_data.analysis import dominant_frequency, lag_of_max_correlation
from tremor_data.preprocessing import (PreprocessSettings, angle_from_rate, bandpass, emg_envelope,
                                    filter_emg, moving_rms, resample)
from tremor_data.record import PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ

FS_EMG = PINHEIRO_EMG_RATE_HZ
NOTCH_MIN_ATTENUATION_DB = 40.0
BAND_GAIN_TOL_DB = 0.1
ZERO_PHASE_LAG_TOL_S = 1e-3
ENVELOPE_TOL = 0.05
SETTINGS = PreprocessSettings()


def tone(f, fs, seconds, phase=0.0):
    t = np.arange(int(seconds * fs)) / fs
    return t, np.sin(2 * np.pi * f * t + phase)


def rms_inner(x, fs, margin_s=1.0):
    """RMS away from the ends, where forward-backward filtering has its edge transients."""
    m = int(margin_s * fs)
    return np.sqrt(np.mean(x[m:-m] ** 2))


def test_notch_removes_a_60_hz_tone_by_at_least_40_db():
    _, x = tone(60.0, FS_EMG, 10.0)
    y = filter_emg(x, FS_EMG, SETTINGS)
    attenuation = 20 * np.log10(rms_inner(x, FS_EMG) / rms_inner(y, FS_EMG))
    assert attenuation >= NOTCH_MIN_ATTENUATION_DB, f"{attenuation:.1f} dB"


def test_notch_follows_the_power_line_setting():
    _, x = tone(50.0, FS_EMG, 10.0)
    kept = filter_emg(x, FS_EMG, SETTINGS)
    removed = filter_emg(x, FS_EMG, PreprocessSettings(notch_hz=50.0))
    assert rms_inner(kept, FS_EMG) / rms_inner(x, FS_EMG) > 0.95   # 60 Hz notch leaves 50 Hz alone
    assert 20 * np.log10(rms_inner(x, FS_EMG) / rms_inner(removed, FS_EMG)) >= NOTCH_MIN_ATTENUATION_DB


def test_emg_filter_passes_the_emg_band_and_removes_dc():
    _, x = tone(150.0, FS_EMG, 10.0)
    y = filter_emg(x + 0.003, FS_EMG, SETTINGS)   # 3 mV DC offset
    assert_allclose(rms_inner(y, FS_EMG), rms_inner(x, FS_EMG), rtol=1e-3)
    assert abs(np.mean(y[2000:-2000] - x[2000:-2000])) < 1e-6   # the 3 mV are gone


@pytest.mark.parametrize("fs", [PINHEIRO_IMU_RATE_HZ, 1000.0])
def test_band_pass_keeps_a_5_hz_tone_within_0_1_db_and_without_lag(fs):
    t, x = tone(5.0, fs, 20.0, phase=0.3)
    y = bandpass(x, fs, SETTINGS.angle_low_hz, SETTINGS.angle_high_hz, SETTINGS.filter_order)
    gain_db = 20 * np.log10(rms_inner(y, fs, 3.0) / rms_inner(x, fs, 3.0))
    assert abs(gain_db) <= BAND_GAIN_TOL_DB, f"{gain_db:.4f} dB"
    # phase by projection on the tone (exact, not limited to the sample spacing)
    inner = slice(int(3 * fs), -int(3 * fs))
    basis = np.exp(-2j * np.pi * 5.0 * t[inner])
    lag = -np.angle(np.sum(y[inner] * basis) / np.sum(x[inner] * basis)) / (2 * np.pi * 5.0)
    assert abs(lag) < ZERO_PHASE_LAG_TOL_S, f"{lag * 1e3:.3f} ms"


def test_band_pass_removes_drift_and_out_of_band_noise():
    fs = PINHEIRO_IMU_RATE_HZ
    t, x = tone(5.0, fs, 30.0)
    y = bandpass(x + 0.5 * t + np.sin(2 * np.pi * 0.2 * t) + np.sin(2 * np.pi * 40 * t), fs, 1.0, 20.0, 5)
    assert_allclose(y[int(3 * fs):-int(3 * fs)], x[int(3 * fs):-int(3 * fs)], atol=0.02)


def test_envelope_of_an_amplitude_modulated_carrier_matches_the_modulation():
    fs = FS_EMG
    t = np.arange(int(10 * fs)) / fs
    modulation = 1e-4 * (1.0 + 0.5 * np.sin(2 * np.pi * 2.0 * t))   # V, slow against 50 ms
    carrier = np.sin(2 * np.pi * 150.0 * t)
    envelope = emg_envelope(modulation * carrier, fs, SETTINGS)
    inner = slice(int(fs), -int(fs))
    # the RMS of a sinusoid of amplitude A is A / sqrt(2)
    assert_allclose(envelope[inner] * np.sqrt(2), modulation[inner], rtol=ENVELOPE_TOL)


def test_envelope_is_not_delayed():
    fs = FS_EMG
    t = np.arange(int(20 * fs)) / fs
    modulation = 1.0 + 0.8 * np.sin(2 * np.pi * 5.0 * t)
    rng = np.random.default_rng(0)
    envelope = emg_envelope(modulation * rng.standard_normal(t.size), fs, SETTINGS)
    assert abs(lag_of_max_correlation(modulation, envelope, fs, 0.05, -0.05)) < ZERO_PHASE_LAG_TOL_S


def test_moving_rms_of_a_constant_and_its_window():
    assert_allclose(moving_rms(np.full(1000, -3.0), 1000.0, 0.05), 3.0, rtol=1e-12)
    step = np.r_[np.zeros(500), np.ones(500)]
    rms = moving_rms(step, 1000.0, 0.05)                      # 51 samples, centred
    assert_allclose(rms[[474, 525]], [0.0, 1.0], atol=1e-12)
    assert_allclose(rms[500] ** 2, 26 / 51, rtol=1e-12)


def test_angle_from_rate_integrates_the_gyroscope():
    fs = PINHEIRO_IMU_RATE_HZ
    t = np.arange(int(30 * fs)) / fs
    angle = 0.05 * np.sin(2 * np.pi * 4.5 * t)
    rate = 0.05 * 2 * np.pi * 4.5 * np.cos(2 * np.pi * 4.5 * t) + 0.02  # with a gyroscope bias
    estimate = angle_from_rate(t, rate, fs, SETTINGS)
    inner = slice(int(3 * fs), -int(3 * fs))
    assert_allclose(estimate[inner], angle[inner], atol=0.002 * 0.05 + 2e-4)


def test_resample_is_exact_for_band_limited_signals():
    fs = PINHEIRO_IMU_RATE_HZ
    t = np.arange(int(10 * fs)) / fs
    t_new = np.arange(int(1000 * t[-1])) / 1000.0
    x = np.sin(2 * np.pi * 5.0 * t)
    assert_allclose(resample(t, x, fs, t_new, 1000.0), np.sin(2 * np.pi * 5.0 * t_new), atol=2e-4)
    # going down in rate: a 150 Hz component is removed before sampling at 200 Hz
    t_fast = np.arange(int(10 * 1000)) / 1000.0
    fast = np.sin(2 * np.pi * 5.0 * t_fast) + np.sin(2 * np.pi * 150.0 * t_fast)
    t_slow = np.arange(int(200 * 9.99)) / 200.0
    slow = resample(t_fast, fast, 1000.0, t_slow, 200.0)
    assert_allclose(slow[200:-200], np.sin(2 * np.pi * 5.0 * t_slow[200:-200]), atol=1e-3)


def test_dominant_frequency_resolves_below_the_bin_width():
    for f in (4.43, 5.07, 8.91):
        _, x = tone(f, 1000.0, 30.0)
        assert abs(dominant_frequency(x, 1000.0) - f) < 0.01


def test_settings_report_every_problem_at_once():
    bad = PreprocessSettings(emg_highpass_hz=0.0, filter_order=2.5, rate_hz=1e5, angle_low_hz=30.0)
    problems = bad.validate()
    assert len(problems) == 4
    assert any("emg_highpass_hz must be in (0, 100] Hz, got 0.0" in p for p in problems)
    assert any("angle_low_hz must be in (0, 20) Hz, got 30.0" in p for p in problems)


def test_settings_against_the_record_rates_and_unknown_options():
    with pytest.raises(SettingsError, match="unknown option 'notch'"):
        PreprocessSettings.from_mapping({"notch": 50.0})

    slow_record = SimpleNamespace(emg_rate_hz=800.0, imu_rate_hz=30.0, source=Path("slow.csv"))
    problems = PreprocessSettings().validate(slow_record)
    assert any(p.startswith("emg_lowpass_hz") and "Nyquist frequency of slow.csv" in p for p in problems)
    assert any(p.startswith("angle_high_hz") and "IMU Nyquist" in p for p in problems)
