"""Unit tests of the replayed tremor: a synthetic subject (tremor_data.synthetic), turned into a
torque by inverse dynamics of the nominal hand (no FMI)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremor_sources.recorded_tremor import ReplayRangeError, linearised_hand_terms
from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

START = 1.0  # s into the record: away from the band-pass filter's edge


@pytest.fixture(scope="module")
def subject_record(tmp_path_factory):
    from tremor_data import SubjectSettings, write_subject

    path, _ = write_subject(SubjectSettings(subject="S1", duration_s=4.0, fe_amplitude_deg=4.0),
                            tmp_path_factory.mktemp("subject"))
    return path


def replay(path, **options):
    return TremorSourceCore(TremorSourceSettings(mode="replay", record_file=str(path), **options)).signal


def test_replayed_torque_drives_the_plant_along_the_recorded_tremor(subject_record):
    """Consistent with the Exudyn plant: the cad hand (default damping), held against
    gravity at q = 0 and driven by the replayed torque (sampled mid-step, 1 ms steps),
    follows the recorded FE tremor angle within 5 % of its amplitude over 0.5 s (open
    loop the free hand drifts slowly, so longer spans test the integration, not the
    torque)."""
    from plant_exudyn import PlantSettings, WristPlantSimulator
    from wrist_model.hand import hand_preset

    tremor = replay(subject_record, replay_start=START)
    h = 0.001
    t = h * np.arange(501)
    angle = np.interp(t, tremor.time, tremor.angles[:, 1])
    rate0 = np.interp(0.0, tremor.time, np.gradient(tremor.angles[:, 1], tremor.time))
    plant = WristPlantSimulator(PlantSettings(hand_preset="cad", q0_fe=float(angle[0]), dq0_fe=float(rate0),
                                              exo_internal_step=h))
    hold = -hand_preset("cad", "serial").gravity_torque(np.zeros(2))
    q = np.array([plant.make_step(tk + h, hold, tremor.torque(tk + h / 2))[:2] for tk in t[:-1]])
    amplitude = np.max(np.abs(angle))
    assert amplitude > np.radians(2.0)
    assert np.max(np.abs(q[:, 1] - angle[1:])) < 0.05 * amplitude
    assert np.max(np.abs(q[:, 0])) < 0.05 * amplitude  # FE only: RUD stays put


def test_linearised_inverse_dynamics_are_within_2_percent_of_the_nonlinear_ones(subject_record):
    """Against Lagrange's equations of the same hand, d/dt(M dq) - 1/2 dq^T dM/dq dq + D dq
    - (g(q) - g(0)), evaluated along the recorded 4 deg tremor by finite differences."""
    from wrist_model.hand import hand_preset

    hand = hand_preset("cad", "serial")
    tremor = replay(subject_record, replay_start=START, replay_axes="both")
    h = 1e-3
    q, torque = tremor.angles, tremor.torques
    dq = np.gradient(q, h, axis=0)
    eps = 1e-6
    worst = 0.0
    for i in range(1500, 3500, 40):
        momentum = [hand.mass_matrix(q[j]) @ dq[j] for j in (i - 1, i + 1)]
        dM = [(hand.mass_matrix(q[i] + eps * e) - hand.mass_matrix(q[i] - eps * e)) / (2 * eps) for e in np.eye(2)]
        exact = ((momentum[1] - momentum[0]) / (2 * h) - 0.5 * np.array([dq[i] @ m @ dq[i] for m in dM])
                 + 0.1 * dq[i] - (hand.gravity_torque(q[i]) - hand.gravity_torque(np.zeros(2))))
        worst = max(worst, float(np.max(np.abs(exact - torque[i]))))
    assert worst < 0.02 * np.max(np.abs(torque[1500:3500]))


def test_fe_only_by_default_and_both_axes_on_request(subject_record):
    t = np.linspace(0.0, 2.0, 50)
    fe_only = replay(subject_record).torque(t)
    both = replay(subject_record, replay_axes="both").torque(t)
    assert np.max(np.abs(fe_only[:, 1])) > 0.02
    mass, stiffness = linearised_hand_terms("cad")
    # RUD torque of the FE-only replay is the FE motion's coupling through M(0) and G only
    assert np.max(np.abs(fe_only[:, 0])) <= np.max(np.abs(fe_only[:, 1])) * 2 * np.max(np.abs(mass[0, 1] / mass[1, 1]))
    assert np.max(np.abs(both[:, 0] - fe_only[:, 0])) > 1e-3


def test_emg_envelopes_are_replayed_on_the_loop_clock(subject_record):
    from tremor_data import PreprocessSettings, load_record, preprocess

    signals = preprocess(load_record(subject_record), PreprocessSettings(rate_hz=1000.0))
    core = TremorSourceCore(TremorSourceSettings(mode="replay", record_file=str(subject_record), replay_start=0.5))
    sample = core.make_step(1.0)
    index = int(np.searchsorted(signals.t - signals.t[0], 1.5))
    assert_allclose(sample.emg, [signals.channels["emg_flexor"][index], signals.channels["emg_extensor"][index]],
                    rtol=1e-9)
    assert np.all(sample.emg > 0)


def test_time_past_the_record_end_names_the_file(subject_record):
    tremor = replay(subject_record, replay_start=START)
    with pytest.raises(ReplayRangeError, match=str(subject_record)):
        tremor.torque(tremor.duration + 0.01)


def test_records_gain_the_replayed_tremor_torque_as_channels(tmp_path):
    from tremor_data import PreprocessSettings, SubjectSettings, write_subject
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_sources.recorded_tremor import with_tremor_torque
    from wrist_model.hand import hand_preset

    path, _ = write_subject(SubjectSettings(subject="S1", duration_s=12.0), tmp_path)
    signals = with_tremor_torque(path, PreprocessSettings(rate_hz=200.0))
    # independently: the FE torque of the hand linearised at q = 0, M_fe theta'' + D theta' - G_fe theta,
    # from the 200 Hz FE angle channel (the replay works on its own 1 kHz grid), away from the ends
    hand, h, eps = hand_preset("cad"), 1.0 / 200.0, 1e-6
    theta = signals.channels["angle_fe"]
    rate = np.gradient(theta, h)
    stiffness = (hand.gravity_torque(np.array([0.0, eps])) - hand.gravity_torque(np.array([0.0, -eps])))[1] / (2 * eps)
    expected = hand.mass_matrix(np.zeros(2))[1, 1] * np.gradient(rate, h) + 0.1 * rate - stiffness * theta
    middle = slice(200, len(theta) - 200)
    replayed = signals.channels["tau_tremor_fe"][middle]
    assert np.sqrt(np.mean((replayed - expected[middle]) ** 2)) <= 0.05 * np.sqrt(np.mean(expected[middle] ** 2))
    assert np.max(np.abs(replayed)) > 0.01
    windows = TremorDataset(signals, WindowSettings(output_s=0.105, inputs=("tau_tremor_fe",),
                                                    targets=("tau_tremor_fe",))).split("train")
    assert windows.targets.shape[1:] == (21, 1)


def test_replayed_values_are_the_linear_interpolation_of_the_record(subject_record):
    """Every channel, at random loop times and at both ends of the record, equals numpy's
    linear interpolation of that channel alone."""
    signal = replay(subject_record, replay_axes="both")
    times = np.concatenate([[signal.time[0], signal.duration, signal.time[7]],
                            np.random.default_rng(4).uniform(signal.time[0], signal.duration, 200)])
    for values, table in ((signal.torque(times), signal.torques), (signal.envelopes(times), signal.emg)):
        expected = np.column_stack([np.interp(times, signal.time, column) for column in table.T])
        assert_allclose(values, expected, rtol=1e-12, atol=1e-15)
