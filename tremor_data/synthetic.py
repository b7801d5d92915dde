"""Physiological synthetic tremor subjects, written in the dataset's own layout.

The chain, per subject (all SI units; the recording is preceded by a 2 s warm-up that is
simulated but not written, so filters and the hand have settled at t = 0):

1. **Tremor oscillator**: phase ``phi = 2 pi int f(t) dt`` with ``f = f0 + drift(t)``, the
   drift a zero-mean random process below 0.05 Hz (std ``frequency_drift_hz``); a slow
   amplitude modulation ``A(t)`` (relative std ``amplitude_variation``: small for
   Parkinsonian tremor, large for essential tremor).
2. **Activations** (0..1): alternating bursts, extensor ``tonic + burst A max(0, cos phi)^p``,
   flexor the same half a cycle later; the tonic part is the co-contraction of posture.
3. **Muscle torque**: each activation through twitch dynamics (critically damped, contraction
   time ``twitch_time_s``: ``1 / (1 + s T)^2``) and the electromechanical delay (a dead time,
   ``electromechanical_delay_s``); ``tau_fe = G (F_ext - F_flex)`` and, since ECRL deviates
   radially and FCU ulnarly, ``tau_rud = rud_torque_ratio tau_fe``. ``G`` is set from the
   linearised wrist so the FE tremor reaches ``fe_amplitude_deg``.
4. **Hand**: the serial wrist's equations of motion (``wrist_model.serial_dynamics``: hand
   preset, the wrist's damping, gravity), integrated by classical Runge-Kutta at 1 ms with
   the torques held over each step (as the plant integrates them; its end stops are far
   outside these motions), under the muscle torque plus postural holding: gravity
   feed-forward along a slowly swaying posture and a stiffness/damping about it.
5. **Sensors**: raw sEMG at 1925.93 Hz = EMG gain x activation x band-limited (20-450 Hz)
   noise, plus 60 Hz interference, a DC offset and amplifier noise; an IMU on the back of
   the hand (over its centre of mass) at 148.148 Hz, rows of the sEMG grid, gyroscope and
   accelerometer in sensor axes (x distal, y the FE axis so +y = extension, z into the back
   of the hand so -z = radial deviation), with white noise and a constant bias.

The lag between an activation and the torque it produces, at the tremor frequency, is the
dead time plus the twitch's phase delay, ``d + 2 atan(2 pi f0 T) / (2 pi f0)``; the ground
truth stores both (``electromechanical_delay_s``, ``activation_to_torque_lag_s``).

Each subject is written as ``S1.csv`` + ``S1.json`` (or ``S1.mat`` + ``S1.json``) and its
ground truth as ``S1.truth.npz`` (``load_truth``).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from cosim_common.settings import ProblemList, SettingsError, setting, settings_from_mapping
from tremor_data.record import PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ, TremorRecord
from wrist_model.hand import DEFAULT_GRAVITY, HAND_PRESETS, WRIST_DAMPING, hand_preset

SIM_STEP = 1e-3      # s: the plant's communication step for data generation
WARMUP_S = 2.0       # s simulated before t = 0
SYNTHETIC_IMU_AXES = {"fe": "+y", "rud": "-z"}
TRUTH_SUFFIX = ".truth.npz"
FREQUENCY_RANGES = {"parkinson": (3.0, 6.0), "essential": (4.0, 12.0)}


@dataclass
class SubjectSettings:
    """One synthetic subject (SI units; angles of the user-facing amplitudes in degrees)."""

    subject: str = setting("S1", "", "label, also the file name stem")
    condition: str = setting("parkinson", "", "parkinson (3-6 Hz) or essential (4-12 Hz)")
    seed: int = setting(1, "", "random seed: same seed, same subject")
    duration_s: float = setting(60.0, "s", "length of the recording, [2, 3600]")
    tremor_frequency_hz: float = setting(4.5, "Hz", "mean tremor frequency, in the condition's range")
    frequency_drift_hz: float = setting(0.15, "Hz", "std of the slow frequency wander, [0, 1]")
    amplitude_variation: float = setting(0.1, "1", "relative std of the slow amplitude modulation, [0, 0.8]")
    fe_amplitude_deg: float = setting(2.5, "deg", "FE tremor amplitude (sqrt(2) x RMS), [0.2, 10]")
    electromechanical_delay_s: float = setting(0.05, "s", "dead time activation -> torque, [0.01, 0.15]")
    twitch_time_s: float = setting(0.03, "s", "twitch contraction time, [0.005, 0.1]")
    rud_torque_ratio: float = setting(0.35, "1", "RUD torque per FE torque of the two muscles, [0, 1]")
    tonic_activation: float = setting(0.08, "1", "postural co-contraction, [0, 0.5]")
    burst_activation: float = setting(0.35, "1", "peak burst activation above tonic, [0.05, 0.9]")
    burst_exponent: float = setting(2.0, "1", "sharpness p of the max(0, cos)^p bursts, [1, 8]")
    emg_gain_flexor: float = setting(4e-4, "V", "flexor sEMG RMS at full activation, [1e-6, 0.01]")
    emg_gain_extensor: float = setting(3e-4, "V", "extensor sEMG RMS at full activation, [1e-6, 0.01]")
    powerline_amplitude: float = setting(2e-5, "V", "power-line interference amplitude, [0, 1e-3]")
    powerline_hz: float = setting(60.0, "Hz", "power-line frequency, 50 or 60")
    emg_offset: float = setting(5e-4, "V", "sEMG DC offset, [-0.01, 0.01]")
    emg_noise: float = setting(5e-6, "V", "amplifier white noise RMS, [0, 1e-3]")
    hand_preset: str = setting("cad", "", "hand preset of wrist_model")
    hold_stiffness: float = setting(2.0, "N.m/rad", "postural stiffness about the posture, [0.1, 20]")
    hold_damping: float = setting(0.05, "N.m.s/rad", "postural damping (besides the wrist's), [0, 2]")
    posture_fe: float = setting(0.1, "rad", "mean FE posture (+ extension), [-0.5, 0.5]")
    posture_rud: float = setting(0.0, "rad", "mean RUD posture (+ radial), [-0.3, 0.3]")
    sway_deg: float = setting(1.0, "deg", "std of the slow (< 0.3 Hz) postural sway, [0, 10]")
    gyro_noise: float = setting(5e-3, "rad/s", "gyroscope white noise std per sample, [0, 0.5]")
    gyro_bias: float = setting(1e-2, "rad/s", "gyroscope bias per axis, [0, 0.5]")
    acc_noise: float = setting(2e-2, "m/s2", "accelerometer white noise std per sample, [0, 5]")
    acc_bias: float = setting(5e-2, "m/s2", "accelerometer bias per axis, [0, 5]")
    emg_rate_hz: float = setting(PINHEIRO_EMG_RATE_HZ, "Hz", "sEMG rate, [500, 20000]")
    imu_rate_hz: float = setting(PINHEIRO_IMU_RATE_HZ, "Hz", "IMU rate, [50, emg_rate_hz / 2]")

    @classmethod
    def from_mapping(cls, options: dict, base: "SubjectSettings | None" = None) -> "SubjectSettings":
        """Settings from a dict (e.g. one entry of a JSON file), starting from ``base``
        (default: the defaults); unknown keys and invalid values are reported together."""
        base = base or cls()
        return settings_from_mapping(cls, options, f"synthetic subject {options.get('subject', base.subject)!r}",
                                     base)

    def validate(self) -> list[str]:
        p = ProblemList()
        if not (isinstance(self.subject, str) and self.subject and
                all(c.isalnum() or c in "-_" for c in self.subject)):
            p.append(f"subject must be a non-empty name of letters, digits, - and _, got {self.subject!r}")
        p.check_choice("condition", self.condition, FREQUENCY_RANGES)
        p.check_integer("seed", self.seed, 0)
        p.check_range("duration_s", self.duration_s, 2.0, 3600.0, "s")
        low, high = FREQUENCY_RANGES.get(self.condition, (3.0, 12.0))
        p.check_range("tremor_frequency_hz", self.tremor_frequency_hz, low, high, f"Hz ({self.condition})")
        for name, lo, hi, unit in [
            ("frequency_drift_hz", 0, 1, "Hz"), ("amplitude_variation", 0, 0.8, "(-)"),
            ("fe_amplitude_deg", 0.2, 10, "deg"), ("electromechanical_delay_s", 0.01, 0.15, "s"),
            ("twitch_time_s", 0.005, 0.1, "s"), ("rud_torque_ratio", 0, 1, "(-)"),
            ("tonic_activation", 0, 0.5, "(-)"), ("burst_activation", 0.05, 0.9, "(-)"),
            ("burst_exponent", 1, 8, "(-)"), ("emg_gain_flexor", 1e-6, 0.01, "V"),
            ("emg_gain_extensor", 1e-6, 0.01, "V"), ("powerline_amplitude", 0, 1e-3, "V"),
            ("emg_offset", -0.01, 0.01, "V"), ("emg_noise", 0, 1e-3, "V"),
            ("hold_stiffness", 0.1, 20, "N*m/rad"), ("hold_damping", 0, 2, "N*m*s/rad"),
            ("posture_fe", -0.5, 0.5, "rad"), ("posture_rud", -0.3, 0.3, "rad"),
            ("sway_deg", 0, 10, "deg"), ("gyro_noise", 0, 0.5, "rad/s"), ("gyro_bias", 0, 0.5, "rad/s"),
            ("acc_noise", 0, 5, "m/s^2"), ("acc_bias", 0, 5, "m/s^2"), ("emg_rate_hz", 500, 20000, "Hz")]:
            p.check_range(name, getattr(self, name), lo, hi, unit)
        p.check_choice("powerline_hz", self.powerline_hz, (50.0, 60.0))
        p.check_choice("hand_preset", self.hand_preset, HAND_PRESETS)
        if p.check_finite("emg_rate_hz", self.emg_rate_hz, "Hz"):
            p.check_range("imu_rate_hz", self.imu_rate_hz, 50.0, self.emg_rate_hz / 2, "Hz")
        if p.check_finite("tonic_activation", self.tonic_activation) and \
                p.check_finite("burst_activation", self.burst_activation):
            if self.tonic_activation + self.burst_activation * 2.0 > 1.0:
                p.append("tonic_activation + 2 x burst_activation must be <= 1 (activation is at most 1 "
                         "at twice the mean amplitude), got "
                         f"{self.tonic_activation + 2 * self.burst_activation:g}")
        return p

    @property
    def activation_to_torque_lag_s(self) -> float:
        """Lag (s) of the muscle torque behind the activations at the tremor frequency."""
        omega = 2 * math.pi * self.tremor_frequency_hz
        return self.electromechanical_delay_s + 2 * math.atan(omega * self.twitch_time_s) / omega


#: The five default subjects, after the dataset's (4 Parkinsonian, 1 essential; reference
#: document section 5: FE spectral peaks about 4.5, 5.1 (ET), 5.7, 4.8, 5.2 Hz).
DEFAULT_SUBJECTS = (
    SubjectSettings("S1", "parkinson", 1, tremor_frequency_hz=4.5, fe_amplitude_deg=2.5,
                    electromechanical_delay_s=0.040, twitch_time_s=0.030),
    SubjectSettings("S2", "essential", 2, tremor_frequency_hz=5.1, fe_amplitude_deg=3.5,
                    electromechanical_delay_s=0.060, twitch_time_s=0.025, frequency_drift_hz=0.3,
                    amplitude_variation=0.4, burst_activation=0.3, sway_deg=1.5),
    SubjectSettings("S3", "parkinson", 3, tremor_frequency_hz=5.7, fe_amplitude_deg=1.2,
                    electromechanical_delay_s=0.025, twitch_time_s=0.020, hand_preset="p5_female",
                    hold_stiffness=1.5),
    SubjectSettings("S4", "parkinson", 4, tremor_frequency_hz=4.8, fe_amplitude_deg=4.5,
                    electromechanical_delay_s=0.080, twitch_time_s=0.035, hand_preset="p95_male",
                    hold_stiffness=3.0, emg_gain_flexor=6e-4),
    SubjectSettings("S5", "parkinson", 5, tremor_frequency_hz=5.2, fe_amplitude_deg=2.0,
                    electromechanical_delay_s=0.050, twitch_time_s=0.030, powerline_amplitude=5e-5),
)


def default_subject(name: str) -> SubjectSettings:
    for s in DEFAULT_SUBJECTS:
        if s.subject == name:
            return replace(s)  # a copy: the defaults stay as they are
    raise ValueError(f"subject must be one of {', '.join(s.subject for s in DEFAULT_SUBJECTS)}, got {name!r}")


@dataclass
class SyntheticTruth:
    """What the generator knows and a recording does not (arrays on the 1 kHz grid ``t``).

    Arrays: ``t`` (s), ``activation_flexor``, ``activation_extensor`` (0..1),
    ``tau_muscle_fe``, ``tau_muscle_rud`` (tremor torque of the two muscles, N*m),
    ``tau_hold_fe``, ``tau_hold_rud`` (postural holding torque, N*m), ``q_fe``, ``q_rud``
    (rad), ``dq_fe``, ``dq_rud`` (rad/s), ``frequency_hz`` (instantaneous tremor frequency).
    Scalars: the subject's settings, ``activation_to_torque_lag_s`` (s), the realised
    ``fe_amplitude_rad`` and ``rud_amplitude_rad`` (sqrt(2) x RMS of the 1-20 Hz
    band-passed angle), ``torque_gain`` (N*m per unit activation difference).
    """

    settings: SubjectSettings
    arrays: dict[str, np.ndarray]
    activation_to_torque_lag_s: float
    fe_amplitude_rad: float
    rud_amplitude_rad: float
    torque_gain: float

    def save(self, path: Path) -> Path:
        scalars = {"settings": asdict(self.settings),
                   "activation_to_torque_lag_s": self.activation_to_torque_lag_s,
                   "fe_amplitude_rad": self.fe_amplitude_rad,
                   "rud_amplitude_rad": self.rud_amplitude_rad, "torque_gain": self.torque_gain}
        np.savez_compressed(path, scalars=np.array(json.dumps(scalars)), **self.arrays)
        return Path(path)


def truth_path(record_path: Path) -> Path:
    """``S1.csv`` -> ``S1.truth.npz`` (same folder)."""
    record_path = Path(record_path)
    return record_path.with_name(record_path.stem + TRUTH_SUFFIX)


def load_truth(path: Path) -> SyntheticTruth:
    """Ground truth of a synthetic subject: give ``S1.truth.npz`` or the record ``S1.csv``."""
    path = Path(path)
    if not path.name.endswith(TRUTH_SUFFIX):
        path = truth_path(path)
    if not path.exists():
        raise FileNotFoundError(f"no ground truth {path} (only synthetic subjects have one)")
    with np.load(path) as data:
        scalars = json.loads(str(data["scalars"]))
        arrays = {k: data[k] for k in data.files if k != "scalars"}
    try:
        settings = SubjectSettings.from_mapping(scalars.pop("settings"))
    except SettingsError as exc:
        raise SettingsError(exc.problems, f"settings stored in {path}") from None
    return SyntheticTruth(settings=settings, arrays=arrays, **scalars)


# --- the generator -------------------------------------------------------------------------

def _slow_noise(rng, n: int, fs: float, cutoff_hz: float) -> np.ndarray:
    """Zero-mean, unit-std Gaussian noise below ``cutoff_hz`` (zero-phase 2nd-order low-pass)."""
    from scipy.signal import butter, sosfiltfilt

    x = sosfiltfilt(butter(2, cutoff_hz, fs=fs, output="sos"), rng.standard_normal(n))
    return (x - x.mean()) / x.std()


def _twitch(activation: np.ndarray, fs: float, twitch_time: float) -> np.ndarray:
    """Force (same units as ``activation``) through ``1 / (1 + s T)^2``, two exact first-order
    lags started in steady state."""
    from scipy.signal import lfilter, lfilter_zi

    alpha = math.exp(-1.0 / (fs * twitch_time))
    b, a = [1.0 - alpha], [1.0, -alpha]
    y = activation
    for _ in range(2):
        y, _ = lfilter(b, a, y, zi=lfilter_zi(b, a) * y[0])
    return y


def _delayed(x: np.ndarray, samples: int) -> np.ndarray:
    return np.concatenate([np.full(samples, x[0]), x[:-samples]]) if samples else x.copy()


def _fe_response_gain(s: SubjectSettings, hand, unit_torque: np.ndarray) -> float:
    """Torque gain (N*m per unit) that gives the FE amplitude wanted, from the wrist
    linearised at the posture: ``M q'' + c q' + k q = tau``."""
    from scipy.signal import bilinear, lfilter
    from tremor_data.preprocessing import bandpass

    q0 = np.array([s.posture_rud, s.posture_fe])
    eps = 1e-6
    dG = (hand.gravity_torque(q0 + [0, eps]) - hand.gravity_torque(q0 - [0, eps]))[1] / (2 * eps)
    inertia = hand.mass_matrix(q0)[1, 1]
    damping = WRIST_DAMPING + s.hold_damping
    stiffness = s.hold_stiffness - dG
    b, a = bilinear([1.0], [inertia, damping, stiffness], fs=1.0 / SIM_STEP)
    response = bandpass(lfilter(b, a, unit_torque), 1.0 / SIM_STEP, 1.0, 20.0, 5)
    return math.radians(s.fe_amplitude_deg) / (math.sqrt(2.0) * response.std())


def _integrate_hand(s: SubjectSettings, t: np.ndarray, tau_muscle: np.ndarray,
                    q_ref: np.ndarray, progress: bool) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the hand at ``SIM_STEP`` (RK4, torques held over each step) under muscle
    torque plus postural holding, from rest at the first posture; returns the states
    ``(n, 4)`` at ``t`` and the holding torques ``(n, 2)``."""
    from tqdm import tqdm

    from wrist_model.serial_dynamics import SerialWristDynamics

    # the serial wrist, as for the response gain: the subjects' records stay what they were
    hand = hand_preset(s.hand_preset, "serial")
    dynamics = SerialWristDynamics(hand, (WRIST_DAMPING, WRIST_DAMPING), DEFAULT_GRAVITY)
    # gravity feed-forward along the posture, which sways slowly: 20 Hz is plenty
    coarse = slice(None, None, 50)
    feedforward = -np.array([hand.gravity_torque(q, DEFAULT_GRAVITY) for q in q_ref[coarse]])
    feedforward = np.column_stack([np.interp(t, t[coarse], feedforward[:, i]) for i in range(2)])
    n = t.size
    states, holding = np.empty((n, 4)), np.empty((n, 2))
    k_hold, b_hold = s.hold_stiffness, s.hold_damping
    x = np.array([q_ref[0, 0], q_ref[0, 1], 0.0, 0.0])
    bar = tqdm(total=n, desc=f"{s.subject} hand", unit="step", unit_scale=True, leave=False,
               disable=not progress, mininterval=0.5)
    for k in range(n):
        states[k] = x
        hold = feedforward[k] - k_hold * (x[:2] - q_ref[k]) - b_hold * x[2:]
        holding[k] = hold
        x = dynamics.rk4_step(x, tau_muscle[k] + hold, SIM_STEP)
        if k % 2000 == 1999:
            bar.update(2000)
    bar.close()
    return states, holding


def _sensor_kinematics(hand, q: np.ndarray, dq: np.ndarray, fs: float, r_E: np.ndarray,
                       gravity=DEFAULT_GRAVITY) -> tuple[np.ndarray, np.ndarray]:
    """Gyroscope (rad/s) and accelerometer (m/s^2) readings in sensor axes of a sensor fixed
    at ``r_E`` (in the distal frame E), for joint trajectories ``q``, ``dq`` (n x 2,
    [rud, fe]) sampled at ``fs``.

    With ``R_FE = R_FW Rz(q_rud) Rx(q_fe)`` (``wrist_model.hand``) the angular velocity in E
    is ``(dq_fe, dq_rud sin q_fe, dq_rud cos q_fe)``. Sensor axes: x = y_E (distal),
    y = x_E (FE axis), z = -z_E (into the back of the hand).
    """
    q_rud, q_fe = q[:, 0], q[:, 1]
    cr, sr, cf, sf = np.cos(q_rud), np.sin(q_rud), np.cos(q_fe), np.sin(q_fe)
    omega_E = np.column_stack([dq[:, 1], dq[:, 0] * sf, dq[:, 0] * cf])
    # sensor position in the wrist base frame W: Rz(q_rud) Rx(q_fe) r_E
    v = np.column_stack([np.full_like(cf, r_E[0]), cf * r_E[1] - sf * r_E[2], sf * r_E[1] + cf * r_E[2]])
    p_W = np.column_stack([cr * v[:, 0] - sr * v[:, 1], sr * v[:, 0] + cr * v[:, 1], v[:, 2]])
    accel_W = np.gradient(np.gradient(p_W, 1.0 / fs, axis=0), 1.0 / fs, axis=0)
    specific_W = accel_W - hand.R_FW.T @ np.asarray(gravity)
    # back to E: Rx(q_fe)^T Rz(q_rud)^T
    u = np.column_stack([cr * specific_W[:, 0] + sr * specific_W[:, 1],
                         -sr * specific_W[:, 0] + cr * specific_W[:, 1], specific_W[:, 2]])
    specific_E = np.column_stack([u[:, 0], cf * u[:, 1] + sf * u[:, 2], -sf * u[:, 1] + cf * u[:, 2]])

    def to_sensor(w):
        return np.column_stack([w[:, 1], w[:, 0], -w[:, 2]])

    return to_sensor(omega_E), to_sensor(specific_E)


def muscle_drive(s: SubjectSettings, rng, fs: float, n: int, recorded=None):
    """Steps 1-3 of the chain for ``n`` samples at ``fs`` Hz, drawing from ``rng``: the
    instantaneous tremor frequency (Hz), the flexor and extensor activations (0..1) and
    the unit muscle torque ``twitch(a_ext) - twitch(a_flex)`` after the electromechanical
    delay (torque per unit activation difference; the caller scales it to N*m). The
    frequency drift averages to zero over the samples where ``recorded`` is True (all by
    default), so ``tremor_frequency_hz`` is their mean frequency."""
    recorded = slice(None) if recorded is None else recorded
    # 1. oscillator
    drift = _slow_noise(rng, n, fs, 0.05)
    frequency = s.tremor_frequency_hz + s.frequency_drift_hz * (drift - drift[recorded].mean())
    phase = 2 * math.pi * np.cumsum(frequency) / fs + rng.uniform(0, 2 * math.pi)
    modulation_cut = 0.3 if s.condition == "essential" else 0.1
    amplitude = np.maximum(1.0 + s.amplitude_variation * _slow_noise(rng, n, fs, modulation_cut), 0.1)
    # 2. activations
    burst = s.burst_activation * amplitude
    act_ext = np.clip(s.tonic_activation + burst * np.maximum(np.cos(phase), 0) ** s.burst_exponent, 0, 1)
    act_flex = np.clip(s.tonic_activation + burst * np.maximum(-np.cos(phase), 0) ** s.burst_exponent, 0, 1)
    # 3. muscle torque
    dead = int(round(s.electromechanical_delay_s * fs))
    unit_torque = _delayed(_twitch(act_ext, fs, s.twitch_time_s) - _twitch(act_flex, fs, s.twitch_time_s), dead)
    return frequency, act_flex, act_ext, unit_torque


def synthesize(settings: SubjectSettings, progress: bool = False) -> tuple[TremorRecord, SyntheticTruth]:
    """Generate one subject: the raw record (as a recording would hold it) and its truth."""
    from scipy.interpolate import CubicSpline
    from scipy.signal import butter, sosfilt
    from tremor_data.preprocessing import bandpass

    s = settings
    ProblemList(s.validate()).raise_if_any(f"synthetic subject {s.subject!r}")
    rng = np.random.default_rng(s.seed)
    fs = 1.0 / SIM_STEP
    t = -WARMUP_S + np.arange(int(round((s.duration_s + WARMUP_S) * fs)) + 1) / fs
    n = t.size

    rec = t >= -1e-9  # the recorded span
    frequency, act_flex, act_ext, unit_torque = muscle_drive(s, rng, fs, n, rec)
    hand = hand_preset(s.hand_preset, "serial")  # the generator's own hand model (see _integrate_hand)
    gain = _fe_response_gain(s, hand, unit_torque)
    tau_muscle = gain * np.column_stack([s.rud_torque_ratio * unit_torque, unit_torque])
    # 4. hand under muscle torque and postural holding
    sway = math.radians(s.sway_deg)
    q_ref = np.column_stack([s.posture_rud + 0.5 * sway * _slow_noise(rng, n, fs, 0.3),
                             s.posture_fe + sway * _slow_noise(rng, n, fs, 0.3)])
    states, holding = _integrate_hand(s, t, tau_muscle, q_ref, progress)

    # 5. sensors, on the recorded span
    emg_t = np.arange(int(math.floor(s.duration_s * s.emg_rate_hz)) + 1) / s.emg_rate_hz
    imu_rows = np.unique(np.round(np.arange(int(s.duration_s * s.imu_rate_hz) + 1)
                                  * s.emg_rate_hz / s.imu_rate_hz).astype(int))
    imu_rows = imu_rows[imu_rows < emg_t.size]
    imu_t = emg_t[imu_rows]
    gyro, acc = _sensor_kinematics(hand, states[:, :2], states[:, 2:], fs, hand.com_E)
    gyro = CubicSpline(t, gyro)(imu_t) + s.gyro_bias * rng.choice([-1.0, 1.0], 3) \
        + s.gyro_noise * rng.standard_normal((imu_t.size, 3))
    acc = CubicSpline(t, acc)(imu_t) + s.acc_bias * rng.choice([-1.0, 1.0], 3) \
        + s.acc_noise * rng.standard_normal((imu_t.size, 3))
    muap_band = butter(4, [20.0, 450.0], "bandpass", fs=s.emg_rate_hz, output="sos")
    line_phase = rng.uniform(0, 2 * math.pi)

    def semg(activation, gain_v):
        carrier = sosfilt(muap_band, rng.standard_normal(emg_t.size + 2000))[2000:]  # drop the start-up
        return (gain_v * np.interp(emg_t, t, activation) * carrier / carrier.std()
                + s.powerline_amplitude * np.sin(2 * math.pi * s.powerline_hz * emg_t + line_phase)
                + s.emg_offset + s.emg_noise * rng.standard_normal(emg_t.size))

    record = TremorRecord(
        source=Path(f"{s.subject}.csv"), subject=s.subject, condition=s.condition,
        emg_rate_hz=s.emg_rate_hz, imu_rate_hz=s.imu_rate_hz, t_emg=emg_t,
        emg_flexor=semg(act_flex, s.emg_gain_flexor), emg_extensor=semg(act_ext, s.emg_gain_extensor),
        t_imu=imu_t, gyro=gyro, acc=acc, imu_axes=dict(SYNTHETIC_IMU_AXES),
        notes=f"synthetic subject (tremor_data.synthetic, seed {s.seed}); ground truth in "
              f"{s.subject}{TRUTH_SUFFIX}")
    arrays = {"t": t[rec], "activation_flexor": act_flex[rec], "activation_extensor": act_ext[rec],
              "tau_muscle_rud": tau_muscle[rec, 0], "tau_muscle_fe": tau_muscle[rec, 1],
              "tau_hold_rud": holding[rec, 0], "tau_hold_fe": holding[rec, 1],
              "q_rud": states[rec, 0], "q_fe": states[rec, 1],
              "dq_rud": states[rec, 2], "dq_fe": states[rec, 3], "frequency_hz": frequency[rec]}
    amp = {j: math.sqrt(2) * bandpass(arrays[f"q_{j}"], fs, 1.0, 20.0, 5).std() for j in ("fe", "rud")}
    truth = SyntheticTruth(settings=replace(s), arrays=arrays,
                           activation_to_torque_lag_s=s.activation_to_torque_lag_s,
                           fe_amplitude_rad=amp["fe"], rud_amplitude_rad=amp["rud"], torque_gain=gain)
    return record, truth


def write_subject(settings: SubjectSettings, out_dir: Path, fmt: str = "csv",
                  progress: bool = False) -> tuple[Path, SyntheticTruth]:
    """Generate one subject and write ``out_dir/S1.csv`` (or ``.mat``), its sidecar
    ``S1.json`` and its truth ``S1.truth.npz``; returns the record's path and the truth."""
    from tremor_data.formats import write_record_csv, write_record_mat

    writers = {"csv": write_record_csv, "mat": write_record_mat}
    if fmt not in writers:
        raise ValueError(f"format must be one of {', '.join(writers)}, got {fmt!r}")
    record, truth = synthesize(settings, progress=progress)
    out_dir = Path(out_dir)
    path = writers[fmt](record, out_dir / f"{settings.subject}.{fmt}")
    truth.save(truth_path(path))
    return path, truth


def subjects_from_file(path: Path) -> list[SubjectSettings]:
    """Subjects from a JSON list of objects with ``SubjectSettings`` fields; an entry whose
    ``subject`` is a default subject's name starts from that subject."""
    path = Path(path)
    try:
        entries = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON: {exc}") from None
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries) or not entries:
        raise ValueError(f"{path}: must hold a non-empty JSON list of objects (one per subject)")
    defaults = {s.subject: s for s in DEFAULT_SUBJECTS}
    subjects = []
    for number, entry in enumerate(entries, start=1):
        try:
            subjects.append(SubjectSettings.from_mapping(entry, defaults.get(entry.get("subject"))))
        except SettingsError as exc:
            raise SettingsError(exc.problems, f"subject {number} of {path}") from None
    return subjects
