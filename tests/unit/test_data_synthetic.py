"""Synthetic subjects against their ground truth, through the files they are written to."""
import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremor_data.analysis import dominant_frequency, lag_of_max_correlation
from tremor_data.formats import load_record
from tremor_data.preprocessing import PreprocessSettings, preprocess
from tremor_data.synthetic import (DEFAULT_SUBJECTS, SubjectSettings, _sensor_kinematics, default_subject,
                                   load_truth, synthesize, write_subject)
from wrist_model.hand import DEFAULT_GRAVITY, hand_preset

FREQUENCY_TOL_HZ = 0.1
DELAY_TOL_S = 0.010
AMPLITUDE_RTOL = 0.2      # the torque gain comes from the linearised wrist
DURATION_S = 30.0         # long enough for 0.1 Hz; the CLI writes 60 s


@pytest.fixture(scope="module", params=["S1", "S2"])   # a Parkinsonian and the essential subject
def subject(request, tmp_path_factory):
    settings = replace(default_subject(request.param), duration_s=DURATION_S)
    path, _ = write_subject(settings, tmp_path_factory.mktemp(request.param))
    record = load_record(path)
    return settings, record, preprocess(record), load_truth(path)


def test_dominant_frequency_of_the_processed_fe_angle(subject):
    settings, _, processed, _ = subject
    found = dominant_frequency(processed.channels["angle_fe"], processed.rate_hz)
    assert abs(found - settings.tremor_frequency_hz) < FREQUENCY_TOL_HZ, f"{found:.3f} Hz"


def test_emg_envelopes_lead_the_torque_by_the_generators_delay(subject):
    settings, _, processed, truth = subject
    env = processed.channels
    # the two envelopes on one scale (electrode gains differ), extensor minus flexor
    drive = env["emg_extensor"] / env["emg_extensor"].std() - env["emg_flexor"] / env["emg_flexor"].std()
    torque = np.interp(processed.t, truth.arrays["t"], truth.arrays["tau_muscle_fe"])
    period = 1.0 / settings.tremor_frequency_hz
    lag = lag_of_max_correlation(drive, torque, processed.rate_hz, max_lag_s=0.9 * period)
    assert abs(lag - truth.activation_to_torque_lag_s) < DELAY_TOL_S, f"{lag * 1e3:.1f} ms"
    # the lag is the dead time plus the twitch's phase delay at the tremor frequency
    omega = 2 * math.pi * settings.tremor_frequency_hz
    assert_allclose(truth.activation_to_torque_lag_s, settings.electromechanical_delay_s
                    + 2 * math.atan(omega * settings.twitch_time_s) / omega)
    activation = truth.arrays["activation_extensor"] - truth.arrays["activation_flexor"]
    noise_free = lag_of_max_correlation(activation, truth.arrays["tau_muscle_fe"], 1000.0, 0.9 * period)
    assert abs(noise_free - truth.activation_to_torque_lag_s) < 0.003


def test_processed_angles_match_the_true_motion(subject):
    settings, _, processed, truth = subject
    assert_allclose(truth.fe_amplitude_rad, math.radians(settings.fe_amplitude_deg), rtol=AMPLITUDE_RTOL)
    assert truth.rud_amplitude_rad < 0.5 * truth.fe_amplitude_rad          # RUD is the smaller motion
    from tremor_data.preprocessing import bandpass

    inner = slice(3000, -3000)
    for joint in ("fe", "rud"):
        true_angle = bandpass(truth.arrays[f"q_{joint}"], 1000.0, 1.0, 20.0, 5)
        true_on_grid = np.interp(processed.t, truth.arrays["t"], true_angle)
        error = processed.channels[f"angle_{joint}"][inner] - true_on_grid[inner]
        assert np.sqrt(np.mean(error ** 2)) < 0.05 * truth.fe_amplitude_rad, joint


def test_written_layout_is_the_datasets(subject):
    settings, record, _, _ = subject
    assert (record.emg_rate_hz, record.imu_rate_hz) == (1925.93, 148.148)
    assert_allclose((record.t_imu.size - 1) / (record.t_imu[-1] - record.t_imu[0]), 148.148, rtol=1e-3)
    assert record.condition == settings.condition and record.duration == pytest.approx(DURATION_S, abs=1e-3)
    # raw sEMG carries its DC offset and the 60 Hz interference until preprocessing
    assert_allclose(np.mean(record.emg_flexor), settings.emg_offset, atol=5e-6)
    f = np.fft.rfftfreq(record.t_emg.size, 1 / record.emg_rate_hz)
    spectrum = np.abs(np.fft.rfft(record.emg_flexor - record.emg_flexor.mean()))
    near = (f > 55) & (f < 65)
    assert abs(f[near][np.argmax(spectrum[near])] - 60.0) < 0.1
    # a palm-down hand: the accelerometer sees about 1 g
    assert_allclose(np.linalg.norm(record.acc.mean(axis=0)), 9.80665, rtol=0.02)


def test_sensor_kinematics_agree_with_the_hand_model():
    hand = hand_preset("cad", "serial")
    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-0.6, 0.6, (5, 2)), rng.uniform(-2, 2, (5, 2))
    gyro, _ = _sensor_kinematics(hand, q, dq, 1000.0, hand.com_E)
    for k in range(5):
        omega_E = hand.R_FE(q[k]).T @ hand.axes(q[k]) @ dq[k]
        assert_allclose(gyro[k], [omega_E[1], omega_E[0], -omega_E[2]], atol=1e-14)
    # at rest the accelerometer reads minus gravity in sensor axes
    still = np.tile(q[0], (50, 1))
    _, acc = _sensor_kinematics(hand, still, np.zeros_like(still), 1000.0, hand.com_E)
    expected_E = hand.R_FE(q[0]).T @ -np.asarray(DEFAULT_GRAVITY)
    assert_allclose(acc[25], [expected_E[1], expected_E[0], -expected_E[2]], atol=1e-12)


def test_same_seed_same_subject_other_seed_other_noise():
    base = SubjectSettings(duration_s=2.0)
    first, truth = synthesize(base)
    again, _ = synthesize(base)
    other, _ = synthesize(replace(base, seed=99))
    assert_allclose(again.emg_flexor, first.emg_flexor, rtol=0, atol=0)
    assert not np.allclose(other.emg_flexor, first.emg_flexor)
    assert truth.arrays["t"][0] == 0.0 and truth.arrays["t"].size == 2001


def test_the_hand_integration_is_the_plants():
    """Against another solver: the Exudyn plant (serial wrist, RK4 at 1 ms, inputs held over
    each step) under the same muscle and holding torques gives the generator's states to
    rounding, over 3 s of a subject with sway and a posture away from zero."""
    from plant_exudyn import PlantSettings, WristPlantSimulator
    from tremor_data.synthetic import SIM_STEP, _integrate_hand

    s = replace(default_subject("S3"), hand_preset="p95_male", posture_rud=0.1, posture_fe=-0.3)
    t = SIM_STEP * np.arange(3000)
    tau_muscle = np.column_stack([0.05 * np.sin(2 * np.pi * 5.1 * t), 0.15 * np.sin(2 * np.pi * 5.1 * t + 0.4)])
    q_ref = np.column_stack([s.posture_rud + 0.02 * np.sin(0.7 * t), s.posture_fe + 0.05 * np.sin(0.4 * t)])
    states, holding = _integrate_hand(s, t, tau_muscle, q_ref, progress=False)
    plant = WristPlantSimulator(PlantSettings(hand_preset=s.hand_preset, wrist_kinematics="serial",
                                              q0_rud=q_ref[0, 0], q0_fe=q_ref[0, 1], internal_step=SIM_STEP))
    expected = [plant.state]
    for k in range(len(t) - 1):
        expected.append(plant.make_step(plant.time + SIM_STEP, (0.0, 0.0), tau_muscle[k], holding[k]))
    assert np.ptp(states[:, 1]) > 0.01
    assert_allclose(states, expected, rtol=0, atol=1e-12)


def test_default_subjects_follow_the_dataset():
    assert [s.condition for s in DEFAULT_SUBJECTS].count("parkinson") == 4
    assert len({s.seed for s in DEFAULT_SUBJECTS}) == 5
    for s in DEFAULT_SUBJECTS:
        assert not s.validate(), s.subject
        assert 1.0 <= s.fe_amplitude_deg <= 5.0 and 0.02 <= s.electromechanical_delay_s <= 0.1
        assert s.duration_s == 60.0


def test_subject_settings_report_every_problem():
    problems = SubjectSettings(tremor_frequency_hz=8.0, electromechanical_delay_s=0.3, subject="a b",
                               hand_preset="robot").validate()
    assert "tremor_frequency_hz must be in [3, 6] Hz (parkinson), got 8.0" in problems
    assert "electromechanical_delay_s must be in [0.01, 0.15] s, got 0.3" in problems
    assert any(p.startswith("subject must be") for p in problems)
    assert any(p.startswith("hand_preset must be one of 'cad'") for p in problems)
    with pytest.raises(ValueError, match="subject must be one of S1, S2, S3, S4, S5, got 'S9'"):
        default_subject("S9")


def test_in_loop_rate_gives_the_same_tremor(subject):
    settings, record, processed, _ = subject
    slow = preprocess(record, PreprocessSettings(rate_hz=200.0))
    assert_allclose(slow.t[1] - slow.t[0], 0.005)
    fast_on_slow = np.interp(slow.t, processed.t, processed.channels["angle_fe"])
    assert_allclose(slow.channels["angle_fe"], fast_on_slow, atol=0.01 * math.radians(settings.fe_amplitude_deg))


@pytest.mark.slow
@pytest.mark.parametrize("name", [s.subject for s in DEFAULT_SUBJECTS])
def test_every_default_subject_at_full_length(name, tmp_path):
    """The five subjects exactly as ``tremorsim data synth`` writes them (60 s each)."""
    settings = default_subject(name)
    path, truth = write_subject(settings, tmp_path)
    processed = preprocess(load_record(path))
    found = dominant_frequency(processed.channels["angle_fe"], processed.rate_hz)
    assert abs(found - settings.tremor_frequency_hz) < FREQUENCY_TOL_HZ, f"{found:.3f} Hz"
    env = processed.channels
    drive = env["emg_extensor"] / env["emg_extensor"].std() - env["emg_flexor"] / env["emg_flexor"].std()
    torque = np.interp(processed.t, truth.arrays["t"], truth.arrays["tau_muscle_fe"])
    lag = lag_of_max_correlation(drive, torque, processed.rate_hz, 0.9 / settings.tremor_frequency_hz)
    assert abs(lag - truth.activation_to_torque_lag_s) < DELAY_TOL_S, f"{lag * 1e3:.1f} ms"
    assert_allclose(truth.fe_amplitude_rad, math.radians(settings.fe_amplitude_deg), rtol=AMPLITUDE_RTOL)
