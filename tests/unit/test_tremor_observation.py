"""Unit tests of what the tremor source shows the predictor (no FMI): the observed tremor
torque and EMG envelopes (sensor delay, noise) and the oracle's preview of the true future."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_sources.observation import DelayedSensor
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

H = 0.005


def run(settings, steps, start_time=0.0):
    core = TremorSourceCore(settings, start_time)
    return core, [core.make_step(start_time + k * H) for k in range(steps)]


@pytest.mark.parametrize("delay", [0.005, 0.02, 0.04])
def test_observed_tremor_is_the_true_tremor_whole_steps_earlier(delay):
    """Default one step; the sample the plant integrates at step k reaches the predictor
    at step k + delay / h; before the first measurement the sensor reports 0."""
    lag = round(delay / H)
    _, samples = run(TremorSourceSettings(seed=3, tremor_delay=delay), 400)
    true = np.array([s.torque for s in samples])
    observed = np.array([s.torque_obs for s in samples])
    assert_allclose(observed[:lag], 0.0, atol=0)
    assert_allclose(observed[lag:], true[:-lag], rtol=0, atol=1e-13)
    assert np.max(np.abs(observed - true)) > 0.01  # a delayed tremor really differs


def test_default_delay_is_one_step_and_a_non_integer_delay_is_interpolated():
    """7.5 ms is not a whole number of 5 ms steps: the sensor reads the continuous tremor
    at t - 7.5 ms, not rejected and not rounded: the true tremor the same source gives
    the plant on a 2.5 ms grid, three of its steps earlier."""
    assert TremorSourceSettings().tremor_delay == H and TremorSourceSettings().emg_delay == H
    _, samples = run(TremorSourceSettings(seed=1, tremor_delay=0.0075), 100)
    fine = TremorSourceCore(TremorSourceSettings(seed=1, sample_time=H / 2, tremor_delay=H / 2))
    true_fine = np.array([fine.make_step(k * H / 2).torque for k in range(200)])
    observed = np.array([s.torque_obs for s in samples])
    assert_allclose(observed[:2], 0.0, atol=0)  # t = 0, 5 ms: nothing measured yet
    assert_allclose(observed[2:], true_fine[2 * np.arange(2, 100) - 3], rtol=0, atol=1e-13)


def test_a_later_start_time_delays_the_first_measurement():
    _, samples = run(TremorSourceSettings(seed=2, tremor_delay=0.01), 6, start_time=3.0)
    observed = np.array([s.torque_obs for s in samples])
    assert_allclose(observed[:2], 0.0, atol=0)
    assert_allclose(observed[2:], [s.torque for s in samples[:4]], atol=1e-13)   # the true tremor from t = 3 s


def test_noise_is_seeded_white_and_leaves_the_true_tremor_unchanged():
    noisy = TremorSourceSettings(seed=5, tremor_noise=0.02)
    _, a = run(noisy, 4000)
    _, b = run(noisy, 4000)
    _, clean = run(TremorSourceSettings(seed=5), 4000)
    _, other = run(TremorSourceSettings(seed=6, tremor_noise=0.02), 4000)
    assert np.array_equal([s.torque_obs for s in a], [s.torque_obs for s in b])
    assert np.array_equal([s.torque for s in a], [s.torque for s in clean])
    noise = np.array([s.torque_obs for s in a[1:]]) - np.array([s.torque_obs for s in clean[1:]])
    assert_allclose(noise.std(axis=0), 0.02, rtol=0.05)
    assert abs(np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]) < 0.05  # white
    assert not np.array_equal([s.torque_obs for s in a], [s.torque_obs for s in other])


def test_zero_delay_only_on_purpose_and_then_a_warning():
    assert TremorSourceCore(TremorSourceSettings()).warnings == []
    core, samples = run(TremorSourceSettings(seed=4, tremor_delay=0.0), 50)
    assert_allclose([s.torque_obs for s in samples], [s.torque for s in samples], atol=0)
    [warning] = core.warnings
    assert warning.startswith("tremor_delay = 0: tau_tremor_obs_* is the very sample the plant integrates")


def test_preview_is_the_true_tremor_over_the_horizon_only_when_asked():
    _, samples = run(TremorSourceSettings(seed=8, oracle_preview=True), 30)
    true = np.array([s.torque for s in samples])
    for k, sample in enumerate(samples[:10]):   # row j - 1: the true tremor the plant gets at t + j h
        assert_allclose(sample.future, true[k + 1:k + 21], rtol=0, atol=1e-15)
    _, plain = run(TremorSourceSettings(seed=8), 3)
    assert plain[2].future.shape == (20, 2)
    assert_allclose(plain[2].future, 0.0, atol=0)


def test_replayed_emg_envelopes_are_observed_with_their_own_delay(tmp_path):
    from tremor_data import SubjectSettings, write_subject

    path, _ = write_subject(SubjectSettings(subject="S3", duration_s=3.0), tmp_path)
    settings = TremorSourceSettings(mode="replay", record_file=str(path), replay_start=0.5, emg_delay=0.05,
                                    tremor_delay=0.01)
    _, samples = run(settings, 200)
    emg_obs, torque_obs = np.array([s.emg_obs for s in samples]), np.array([s.torque_obs for s in samples])
    # the true envelopes and torque the source gives out, 10 and 2 steps earlier
    emg, torque = np.array([s.emg for s in samples]), np.array([s.torque for s in samples])
    assert_allclose(emg_obs[:10], 0.0, atol=0)
    assert_allclose(emg_obs[10:], emg[:-10], rtol=1e-12)
    assert_allclose(torque_obs[2:], torque[:-2], rtol=1e-12, atol=1e-15)
    assert np.all(emg_obs[10:] > 0)


def test_replayed_preview_needs_the_record_to_reach_past_the_horizon(tmp_path):
    from tremor_data import SubjectSettings, write_subject

    from tremor_sources.recorded_tremor import ReplayRangeError

    path, _ = write_subject(SubjectSettings(subject="S4", duration_s=2.0), tmp_path)
    core = TremorSourceCore(TremorSourceSettings(mode="replay", record_file=str(path), oracle_preview=True))
    future = core.make_step(0.5).future
    true = TremorSourceCore(TremorSourceSettings(mode="replay", record_file=str(path)))
    assert_allclose(future, [true.make_step(0.5 + j * H).torque for j in range(1, 21)], rtol=0, atol=1e-15)
    with pytest.raises(ReplayRangeError, match="asked for t = "):
        core.make_step(core.signal.duration - 0.05)  # its preview runs 50 ms past the record's end


@pytest.mark.parametrize("settings,message", [
    (TremorSourceSettings(tremor_delay=0.002),
     "tremor_delay must be 0 (on purpose) or in [0.005, 1] s (at least one communication step, sample_time), "
     "got 0.002"),
    (TremorSourceSettings(tremor_delay=1.5),
     "tremor_delay must be 0 (on purpose) or in [0.005, 1] s (at least one communication step, sample_time), "
     "got 1.5"),
    (TremorSourceSettings(sample_time=0.001, tremor_delay=0.0005),
     "tremor_delay must be 0 (on purpose) or in [0.001, 1] s (at least one communication step, sample_time), "
     "got 0.0005"),
    (TremorSourceSettings(tremor_delay=float("nan")), "tremor_delay must be a finite number s, got nan"),
    (TremorSourceSettings(tremor_noise=-0.1), "tremor_noise must be in [0, 10] N*m, got -0.1"),
    (TremorSourceSettings(emg_delay=2.0), "emg_delay must be in [0, 1] s, got 2.0"),
    (TremorSourceSettings(sample_time=0.0), "sample_time must be in (0, 1] s, got 0.0"),
    (TremorSourceSettings(oracle_preview=1), "oracle_preview must be True or False, got 1"),
])
def test_bad_observation_settings_name_the_field(settings, message):
    assert message in settings.validate()
    with pytest.raises(SettingsError):
        TremorSourceCore(settings)


def test_observation_fields_apply_to_every_mode_and_preset():
    options = dict(tremor_delay=0.02, tremor_noise=0.01, emg_delay=0.0, oracle_preview=True)
    assert TremorSourceSettings(preset="essential", **options).validate() == []
    assert TremorSourceSettings(mode="replay", record_file="r.csv", **options).validate() == []


def test_a_noisy_sensor_needs_its_stream():
    with pytest.raises(ValueError, match="needs its random stream"):
        DelayedSensor(np.sin, 1, 0.0, 0.0, noise_std=0.1)
