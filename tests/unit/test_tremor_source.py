"""Unit tests of the synthetic tremor source (no FMI)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_sources.synthetic_tremor import TREMOR_PRESETS
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

H = 0.005
DURATION = 40.0  # s: spectral resolution 0.025 Hz


def band_power_fraction(torque, band):
    """Share of the power (Hann-windowed periodogram) in [f_low, f_high] widened by the
    Hann main-lobe half width (2 bins), per axis."""
    n = len(torque)
    spectrum = np.abs(np.fft.rfft(torque * np.hanning(n)[:, None], axis=0)) ** 2
    frequencies = np.fft.rfftfreq(n, H)
    lobe = 2.0 / (n * H)
    inside = (frequencies >= band.f_low - lobe) & (frequencies <= band.f_high + lobe)
    return spectrum[inside].sum(axis=0) / spectrum.sum(axis=0)


@pytest.mark.parametrize("settings", [
    TremorSourceSettings(preset="parkinsonian", seed=1),
    TremorSourceSettings(preset="essential", seed=2),
    TremorSourceSettings(preset="custom", f_low=7.0, f_high=9.0, components=5, amplitude=0.05,
                         modulation_depth=0.8, modulation_frequency=0.5, seed=3),
], ids=["parkinsonian", "essential", "custom"])
def test_spectral_power_lies_in_the_requested_band(settings):
    tremor = TremorSourceCore(settings).signal
    fraction = band_power_fraction(tremor.torque(H * np.arange(int(DURATION / H))), tremor.band)
    assert np.all(fraction >= 0.99), fraction
    # the check can fail: a band one component narrower leaves power outside
    narrower = type(tremor.band)(tremor.band.f_low + 1.0, tremor.band.f_high, 1, 0, 0, 0)
    assert np.all(band_power_fraction(tremor.torque(H * np.arange(int(DURATION / H))), narrower) < 0.99)


def test_parkinsonian_preset_is_the_authors_tremor():
    tremor = TremorSourceCore(TremorSourceSettings(seed=5)).signal
    assert_allclose(tremor.harmonics.frequencies, np.arange(3.0, 6.01, 0.5))
    amplitudes = np.concatenate([tremor.harmonics.sin_amplitudes, tremor.harmonics.cos_amplitudes])
    assert np.all(np.abs(amplitudes) <= 0.1) and np.abs(amplitudes).max() > 0.05
    torque = tremor.torque(H * np.arange(int(DURATION / H)))
    rms = np.sqrt(np.mean(torque**2, axis=0))
    assert np.all((rms > 0.08) & (rms < 0.25))  # the authors' realised RMS: about 0.15-0.18 N*m
    assert_allclose(tremor.envelope(np.linspace(0, 10, 7)), 1.0, atol=0)


def test_essential_preset_varies_in_amplitude():
    tremor = TremorSourceCore(TremorSourceSettings(preset="essential", seed=0)).signal
    envelope = tremor.envelope(np.linspace(0, 4, 401))  # one envelope period: 1 +- 0.5
    assert_allclose([envelope.min(), envelope.max()], [0.5, 1.5], atol=1e-3)
    assert tremor.harmonics.frequencies[0] >= 4.0 and tremor.harmonics.frequencies[-1] <= 12.0


def test_a_seed_reproduces_the_tremor_exactly_and_another_seed_differs():
    t = H * np.arange(2000)
    a = TremorSourceCore(TremorSourceSettings(preset="essential", seed=42)).signal.torque(t)
    b = TremorSourceCore(TremorSourceSettings(preset="essential", seed=42)).signal.torque(t)
    c = TremorSourceCore(TremorSourceSettings(preset="essential", seed=43)).signal.torque(t)
    assert np.array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.05


def test_the_parkinsonian_torque_is_seven_sinusoids_at_3_to_6_hz_within_the_amplitude():
    """The authors' tremor: per axis, sine and cosine components at 3, 3.5, .., 6 Hz with
    amplitudes in +-0.1 N*m. A least-squares fit on those 14 regressors over 2 s (a whole
    number of periods of each) reproduces what the core outputs step by step, to rounding;
    the EMG envelopes are zero."""
    core = TremorSourceCore(TremorSourceSettings(seed=9))
    t = 1.234 + H * np.arange(400)
    samples = [core.make_step(tk) for tk in t]
    torque = np.array([s.torque for s in samples])
    frequencies = np.arange(3.0, 6.0 + 1e-9, 0.5)
    regressors = np.hstack([np.sin(2 * np.pi * np.outer(t, frequencies)), np.cos(2 * np.pi * np.outer(t, frequencies))])
    amplitudes, *_ = np.linalg.lstsq(regressors, torque, rcond=None)
    assert_allclose(regressors @ amplitudes, torque, rtol=0, atol=1e-12)
    assert np.all(np.abs(amplitudes) <= 0.1 + 1e-12) and np.all(np.abs(amplitudes).max(axis=0) > 0.01)
    assert_allclose([s.emg for s in samples], 0.0, atol=0)


@pytest.mark.parametrize("settings,message", [
    (TremorSourceSettings(mode="replay"), "record_file must name a tremor record in mode 'replay', got ''"),
    (TremorSourceSettings(mode="replay", record_file="r.csv", preset="essential"),
     "preset is set to 'essential' but is not used: mode 'replay' uses only record_file, replay_start, "
     "replay_axes, hand_preset, replay_damping; leave it at 'parkinsonian'"),
    (TremorSourceSettings(mode="replay", record_file="r.csv", replay_axes="rud"),
     "replay_axes must be one of 'fe', 'both', got 'rud'"),
    (TremorSourceSettings(replay_start=2.0),
     "replay_start is set to 2.0 but is not used: preset 'parkinsonian' fixes the band and amplitude "
     "(use preset 'custom') and replay fields need mode 'replay'; leave it at 0.0"),
    (TremorSourceSettings(preset="essential", f_high=7.0),
     "f_high is set to 7.0 but is not used: preset 'essential' fixes the band and amplitude "
     "(use preset 'custom') and replay fields need mode 'replay'; leave it at 6.0"),
    (TremorSourceSettings(preset="tremorish"),
     "preset must be one of 'parkinsonian', 'essential', 'custom', got 'tremorish'"),
    (TremorSourceSettings(preset="custom", f_low=5.0, f_high=4.0), "f_high must be in [5, 50) Hz, got 4.0"),
    (TremorSourceSettings(preset="custom", modulation_depth=0.5, modulation_frequency=2.0),
     "modulation_frequency must be <= (f_high - f_low) / 2 = 1.5 Hz so the envelope's sidebands "
     "stay in the band, got 2.0"),
    (TremorSourceSettings(seed=-1), "seed must be an integer in [0, 2147483647], got -1"),
])
def test_bad_settings_name_the_field(settings, message):
    assert message in settings.validate()
    with pytest.raises(SettingsError):
        TremorSourceCore(settings)


def test_presets_table_matches_the_documented_bands():
    assert (TREMOR_PRESETS["parkinsonian"].f_low, TREMOR_PRESETS["parkinsonian"].f_high) == (3.0, 6.0)
    assert (TREMOR_PRESETS["essential"].f_low, TREMOR_PRESETS["essential"].f_high) == (4.0, 12.0)


def test_torque_rate_is_the_slope_over_the_coming_step():
    from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

    """The ramp to the next sample the plant receives: the true torques of the following step
    on the loop's clock, and for this tremor of sinusoids the mean of its analytic derivative
    over the step (from the least-squares amplitudes on the authors' 3-6 Hz grid)."""
    core = TremorSourceCore(TremorSourceSettings(seed=3))
    h = core.settings.sample_time
    t = 0.4 + h * np.arange(400)
    samples = [core.make_step(tk) for tk in t]
    torque = np.array([s.torque for s in samples])
    rates = np.array([s.torque_rate for s in samples])
    assert_allclose(rates[:-1], np.diff(torque, axis=0) / h, rtol=1e-9, atol=1e-9)
    omega = 2 * np.pi * np.arange(3.0, 6.0 + 1e-9, 0.5)
    regressors = np.hstack([np.sin(np.outer(t, omega)), np.cos(np.outer(t, omega))])
    amplitudes, *_ = np.linalg.lstsq(regressors, torque, rcond=None)
    # the integral of the derivative over [t, t + h] over h: the secant, analytically
    secant = np.hstack([np.sin(np.outer(t + h, omega)) - np.sin(np.outer(t, omega)),
                        np.cos(np.outer(t + h, omega)) - np.cos(np.outer(t, omega))]) / h
    assert_allclose(rates, secant @ amplitudes, rtol=0, atol=1e-9)


def _direct_sample(core, t):
    """The source's outputs at ``t`` from its signal evaluated at the very times asked for
    (what the core computed before it tabulated the signal on the loop's grid)."""
    s, signal, h = core.settings, core.signal, core.settings.sample_time
    times = np.array([t, t + h, core.tremor_sensor.measured_time(t), core.emg_sensor.measured_time(t)])
    torque = signal.torque(np.concatenate([times, t + h * np.arange(1, 21)]))
    emg = signal.envelopes(np.array([t, times[3]]))
    arrived = [t - delay >= -1e-12 for delay in (s.tremor_delay, s.emg_delay)]
    return np.concatenate([torque[0], (torque[1] - torque[0]) / h, emg[0], torque[2] * arrived[0],
                           emg[1] * arrived[1], *(torque[4:] if s.oracle_preview else np.zeros((20, 2)))])


@pytest.mark.parametrize("parameters", [
    {"seed": 3}, {"preset": "essential", "seed": 2, "oracle_preview": True}, {"seed": 6, "tremor_delay": 0.02},
    {"seed": 1, "tremor_delay": 0.0}, {"seed": 1, "tremor_delay": 0.0075}, "replay",
], ids=["parkinsonian", "essential-oracle", "delay-20ms", "no-delay", "delay-off-grid", "replay"])
def test_the_signal_tabulated_on_the_grid_equals_its_direct_evaluation(parameters, tmp_path):
    """On the loop's clock (the master's t0 + k h, plus the step) the core reads its signal
    from a table evaluated block by block; every output equals the signal evaluated at the
    times asked for to 1e-13 N*m (the grid time and the asked-for one differ by a few units
    in the last place), and off the grid (a delay of 1.5 steps) exactly."""
    if parameters == "replay":
        from tremor_data import SubjectSettings, write_subject

        path, _ = write_subject(SubjectSettings(subject="S2", duration_s=4.0), tmp_path)
        parameters = {"mode": "replay", "record_file": str(path), "replay_start": 0.5, "oracle_preview": True,
                      "emg_delay": 0.01}
    core = TremorSourceCore(TremorSourceSettings(**parameters))
    calls = []
    signal_torque = core.signal.torque
    core._torque_table.signal = lambda t: calls.append(len(t)) or signal_torque(t)
    worst = 0.0
    for k in range(600):
        t = k * H + H
        s = core.make_step(t)
        got = np.concatenate([s.torque, s.torque_rate * H, s.emg, s.torque_obs, s.emg_obs, *s.future])
        expected = _direct_sample(core, t)
        expected[2:4] *= H
        worst = max(worst, np.max(np.abs(got - expected)))
    assert worst <= (0.0 if parameters.get("tremor_delay") == 0.0075 else 1e-13), worst
    if parameters.get("tremor_delay") != 0.0075:
        assert 3 <= len(calls) <= 8   # one evaluation per block of 100 steps
