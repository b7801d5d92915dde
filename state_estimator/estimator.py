"""The wrist state and disturbance estimator: an extended Kalman filter on the controller's
nominal model (``controller_fmu.nominal_model``), its state augmented with what the model
cannot explain.

State ``z = [q_rud, q_fe, dq_rud, dq_fe | b_rud, b_fe | g_rud, g_fe | r_rud,1..n | r_fe,1..n]``:

* ``x = [q, dq]``: the wrist state, ``M(q) q'' = ... + u + b + tau_tremor`` as the MPC models it;
* ``b``: the slow disturbance torque at the wrist joints (N*m), a random walk of intensity
  ``bias_walk``: model error (mass, centre of mass, attachment), friction, offsets;
* ``g``: the gyroscope's bias (rad/s), a random walk of intensity ``gyro_bias_walk``;
* ``a`` (with ``actuator_time_constant`` T > 0, after ``r``): the torque the actuator applies,
  ``a' = (u - a) / T`` for the command ``u``; the wrist model then sees ``a``, not ``u``;
* ``gamma`` (with ``input_gain_adaptation``, last): per axis the input gain, the model sees
  ``gamma * u`` (or ``gamma * a``): for a hand ``s`` times the model's mass and inertia,
  ``gamma = 1 / s`` (see "The input gain" below);
* ``r``: per axis a bank of ``resonators`` lightly damped oscillators at frequencies spread
  evenly over [``tremor_f_low``, ``tremor_f_high``], each two states ``(c, s)`` with
  ``c' = -zeta w c - w s + noise``, ``s' = w c - zeta w s + noise`` (damping ratio
  ``resonator_damping``); the tremor torque is the sum of the ``c``. Each oscillator's
  stationary standard deviation is ``tremor_std / sqrt(resonators)``, so the bank models
  a band-limited torque of RMS ``tremor_std``.

Measurements: the encoder angles (``y = q + noise``, ``encoder_std``) and the gyroscope rates
``gyro_latency`` late (``y = dq(t - L) + g + noise ~ dq - L q'' + g + noise``, ``gyro_std``;
the latency enters to first order through the model's acceleration). Per sample, ``make_step`` first predicts from the
previous sample with the torque ``u`` applied over the last step (the model linearised at
the estimate, discretised over one step: the disturbance block exactly, the wrist block to
third order, every torque through the same integral of the wrist's transition, the
disturbances at their mean over the step), then corrects with the readings.

Outputs: the estimates and their standard deviations, ``tau_tremor_est`` (the bank's sum,
through a low-pass of ``tremor_lowpass`` Hz when set; see below),
``tau_bias_est`` (``b``), the innovation statistics (``kalman.Innovation``), the
estimated motion's voluntary part with the tremor separated out (``voluntary``), and with
``intent_reference = "admittance"`` an admittance driven by the user's torque in ``b``
(``intent_admittance``); the one ``intent_reference`` names, with its preview, is the
reference of a controller that follows the user's intent.

Why the low-pass: the bank's sum is a posterior, so it moves at every sample by the gain
times the innovation, at any frequency, not only in the tremor band. When the hand's inertia
differs from the model's (ratio k = model / hand), the innovation carries k - 1 times the
effect of the controller's own command; a controller that cancels the forecast tremor then
closes a loop whose gain is about k times the filter's per-sample gain (0.8 by default)
out of the band: a hand 0.42 times the mannequin's inertia (k = 2.4) ran away at 76 Hz, and
with the direct drive's lag a 1.25 times heavier one at 24.5 Hz. A second-order Butterworth
low-pass of the output (``tremor_lowpass``, 16 Hz in the measured loop) removes that loop's
gain and keeps the band, ``tremor_output_delay`` late on average over the band (the
predictor is told that age).

The input gain (``input_gain_adaptation``): the low-pass cuts that loop's gain out of the
band; the gain removes its cause. With ``gamma`` in the model the command's own effect is
explained by ``gamma * u`` and no longer reaches the bank (``tau_tremor_est`` is the bank's
sum, the tremor as the model sees it); ``tau_bias_est`` is the slow disturbance as the
nominal controller (which knows no gain) sees it, ``b + (gamma - 1) u_slow`` with
``u_slow`` the command's part below ``input_slow_cutoff``, so the offset-free MPC still
removes a constant model error. ``gamma`` is a random walk of intensity ``input_gain_walk``
(0 by default: a constant, as the hand's inertia is over a session) with prior 1 and
standard deviation ``input_gain_initial``, held within ``INPUT_GAIN_RANGE``. Excitation
check: a silent or constant command cannot tell ``gamma u`` from ``b``; while the RMS of
``u_slow`` about its running mean (``excitation_window``) stays below
``excitation_threshold``, ``gamma`` is frozen (no random walk, a zero gain row in the
update, the Joseph form keeps the covariance right). Measured (README, measured loop): a
heavy hand that ran away with tremor on both axes tracks over 10 s; on a matched hand the
gain drifts (0.37 / 0.29 after 10 s holding a posture with tremor: where the counter-torque
cancels the forecast, gain times command and the bank's tremor explain the same motion),
and the 20 s studies are worse on every hand, so the measured scenarios leave it off."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller_fmu.settings import NOMINAL_MODEL_FIELDS, ControllerSettings
from cosim_common.settings import ProblemList, setting
from exo_hardware.sensors import SensorSettings
from state_estimator.intent_admittance import (PREFIX, IntentAdmittance, IntentReference, admittance_settings,
                                               prefixed_setting)
from state_estimator.kalman import Innovation, KalmanFilter
from state_estimator.voluntary import VoluntaryMotion, VoluntaryMotionEstimator
from wrist_model.hand import DEFAULT_GRAVITY, HAND_PRESETS
from wrist_model.wrist_kinematics import WRIST_KINEMATICS

_SENSORS = SensorSettings()
# the input gain is held within these (1): a hand a tenth to ten times the model's inertia
INPUT_GAIN_RANGE = (0.1, 10.0)
TREMOR_DELAY_POINTS = 61  # frequencies over the tremor band that ``tremor_output_delay`` averages
INTENT_REFERENCES = ("voluntary", "admittance")


@dataclass
class EstimatorSettings:
    """Options of the wrist estimator (SI units). The nominal-model fields mean what the
    controller's do (``ControllerSettings``); give both the same values."""

    nominal_preset: str = setting("cad", "", "hand preset of the nominal model: " + ", ".join(HAND_PRESETS))
    nominal_mass_scale: float = setting(1.0, "1", "factor on the nominal preset's mass and inertia, (0, 10]")
    nominal_wrist_kinematics: str = setting("split", "", "wrist of the nominal model: split (the authors': "
                                            "Euler angles of the hand's rotation, body torques) or serial")
    nominal_damping_rud: float = setting(0.1, "N.m.s/rad", "nominal wrist viscous damping about RUD, [0, 10]")
    nominal_damping_fe: float = setting(0.1, "N.m.s/rad", "nominal wrist viscous damping about FE, [0, 10]")
    with_exoskeleton: bool = setting(False, "", "nominal model with the TAWE closed chain; the torque "
                                     "input is then the actuator torques at w1, w2")
    nominal_exo_damping: float = setting(0.05, "N.m.s/rad", "with_exoskeleton: nominal viscous damping of "
                                         "each TAWE joint, [0, 10]")
    gravity_x: float = setting(DEFAULT_GRAVITY[0], "m/s2", "nominal gravity along forearm x, [-100, 100]")
    gravity_y: float = setting(DEFAULT_GRAVITY[1], "m/s2", "nominal gravity along forearm y, [-100, 100]")
    gravity_z: float = setting(DEFAULT_GRAVITY[2], "m/s2", "nominal gravity along forearm z, [-100, 100]")
    sample_time: float = setting(0.005, "s", "estimator sample time = communication step, (0, 0.1]")
    encoder_std: float = setting(round(_SENSORS.encoder_std, 7), "rad", "encoder error standard deviation "
                                 "(noise and quantisation; default: the Sensors FMU's), (0, 1]")
    gyro_std: float = setting(round(_SENSORS.gyro_std, 6), "rad/s", "gyroscope reading's noise standard "
                              "deviation (default: the Sensors FMU's at its rate), (0, 10]")
    gyro_latency: float = setting(_SENSORS.gyro_latency, "s", "age of a gyroscope reading (its latency; "
                                  "plus up to a sample period where the sample and read grids do "
                                  "not align; default: the Sensors FMU's), [0, 0.05]")
    gyro_bias_walk: float = setting(_SENSORS.gyro_bias_random_walk, "rad/s2", "gyroscope bias random walk "
                                    "(rad/s^2/sqrt(Hz)), [0, 1]")
    gyro_bias_initial: float = setting(_SENSORS.gyro_bias_initial, "rad/s", "prior standard deviation of "
                                       "the gyroscope bias, [0, 1]")
    acceleration_noise: float = setting(0.1, "rad/s2", "white acceleration noise of the wrist model "
                                        "(rad/s^2/sqrt(Hz)): its fast errors, [0, 1e3]")
    bias_walk: float = setting(0.1, "N.m", "random walk of the slow disturbance torque (N*m/sqrt(s)), [0, 100]")
    bias_initial: float = setting(0.5, "N.m", "prior standard deviation of the slow disturbance, [0, 100]")
    tremor_std: float = setting(0.1, "N.m", "RMS of the tremor-band torque the bank models, [0, 100]")
    tremor_f_low: float = setting(2.0, "Hz", "lowest resonator frequency, (0, tremor_f_high]")
    tremor_f_high: float = setting(8.0, "Hz", "highest resonator frequency, below 1 / (4 sample_time)")
    resonators: int = setting(5, "", "resonators per axis (0: no tremor-band state), [0, 32]")
    resonator_damping: float = setting(0.15, "1", "damping ratio of each resonator, (0, 1]")
    voluntary_jerk: float = setting(1.0, "rad/s3", "voluntary motion (the intent reference): white-jerk "
                                    "intensity of its constant-acceleration model (rad/s^3/sqrt(Hz)); "
                                    "higher follows faster and lets more tremor through, (0, 1e4]")
    voluntary_tremor_std: float = setting(0.01, "rad", "voluntary motion: RMS of the tremor-band motion "
                                          "separated from it (over the resonator band), (0, 1]")
    intent_reference: str = setting("voluntary", "", "what the ref_* outputs (the reference of a controller "
                                    "that follows the user) are: voluntary (the estimated motion's "
                                    "voluntary part, held over the horizon) or admittance (a virtual "
                                    "mass-spring-damper driven by the user's torque estimated from "
                                    "tau_bias_est, state_estimator.intent_admittance)")
    intent_inertia: float = prefixed_setting("inertia")
    intent_damping: float = prefixed_setting("damping")
    intent_stiffness: float = prefixed_setting("stiffness")
    intent_torque_cutoff: float = prefixed_setting("torque_cutoff")
    intent_offset_rud: float = prefixed_setting("offset_rud")
    intent_offset_fe: float = prefixed_setting("offset_fe")
    intent_gravity_share_rud: float = prefixed_setting("gravity_share_rud")
    intent_gravity_share_fe: float = prefixed_setting("gravity_share_fe")
    tremor_lowpass: float = setting(0.0, "Hz", "cut-off of a second-order Butterworth low-pass on the "
                                    "tremor output (0: none): the band passes, the filter's fast "
                                    "moves do not (module docstring), 0 or (tremor_f_high, 1 / (2 sample_time))")
    actuator_time_constant: float = setting(0.0, "s", "the torque input is a command that reaches the "
                                            "wrist through a first-order lag of this time constant "
                                            "(an actuator: 1 / (2 pi bandwidth) plus its dead time); 0: "
                                            "the input is the applied torque, [0, 1]")
    input_gain_adaptation: bool = setting(False, "", "estimate per axis the input gain: the model sees "
                                          "gain * command, 1 / s for a hand s times the model's mass "
                                          "and inertia (module docstring); forearm model only")
    input_gain_walk: float = setting(0.0, "1", "input_gain_adaptation: random walk of the gain while the "
                                     "command excites it (1/sqrt(s); 0: a constant, learnt as by least "
                                     "squares), [0, 10]")
    input_gain_initial: float = setting(0.5, "1", "input_gain_adaptation: prior standard deviation of the "
                                        "gain (its prior mean is 1), (0, 10]")
    input_slow_cutoff: float = setting(1.0, "Hz", "input_gain_adaptation: cut-off of the two first-order "
                                       "low-pass stages giving the command's slow part, (0, tremor_f_low)")
    excitation_window: float = setting(2.0, "s", "input_gain_adaptation: time constant of the excitation "
                                       "measure's running mean and RMS, (0, 100]")
    excitation_threshold: float = setting(0.01, "N.m", "input_gain_adaptation: the gain is frozen (no "
                                          "update, no random walk) while the RMS of the command's slow "
                                          "part about its running mean is below this (0: never "
                                          "frozen), [0, 100]")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_choice("nominal_preset", self.nominal_preset, HAND_PRESETS)
        p.check_range("nominal_mass_scale", self.nominal_mass_scale, 0.0, 10.0, "(-)", low_open=True)
        p.check_choice("nominal_wrist_kinematics", self.nominal_wrist_kinematics, WRIST_KINEMATICS)
        p.check_ranges(self, ("nominal_damping_rud", "nominal_damping_fe", "nominal_exo_damping"), 0.0, 10.0,
                       "N*m*s/rad")
        p.check_bool("with_exoskeleton", self.with_exoskeleton)
        p.check_ranges(self, ("gravity_x", "gravity_y", "gravity_z"), -100.0, 100.0, "m/s^2")
        p.check_range("sample_time", self.sample_time, 0.0, 0.1, "s", low_open=True)
        p.check_range("encoder_std", self.encoder_std, 0.0, 1.0, "rad", low_open=True)
        p.check_range("gyro_std", self.gyro_std, 0.0, 10.0, "rad/s", low_open=True)
        p.check_range("gyro_latency", self.gyro_latency, 0.0, 0.05, "s")
        p.check_range("gyro_bias_walk", self.gyro_bias_walk, 0.0, 1.0, "rad/s^2/sqrt(Hz)")
        p.check_range("gyro_bias_initial", self.gyro_bias_initial, 0.0, 1.0, "rad/s")
        p.check_range("acceleration_noise", self.acceleration_noise, 0.0, 1e3, "rad/s^2/sqrt(Hz)")
        p.check_range("bias_walk", self.bias_walk, 0.0, 100.0, "N*m/sqrt(s)")
        p.check_range("bias_initial", self.bias_initial, 0.0, 100.0, "N*m")
        p.check_range("tremor_std", self.tremor_std, 0.0, 100.0, "N*m")
        p.check_integer("resonators", self.resonators, 0, 32)
        p.check_range("resonator_damping", self.resonator_damping, 0.0, 1.0, "(-)", low_open=True)
        p.check_range("actuator_time_constant", self.actuator_time_constant, 0.0, 1.0, "s")
        p.check_bool("input_gain_adaptation", self.input_gain_adaptation)
        if self.input_gain_adaptation is True and self.with_exoskeleton is True:
            p.append("input_gain_adaptation needs the forearm model (with_exoskeleton false): with the TAWE "
                     "the commands reach the wrist through the chain, not as a gain on the wrist torque")
        p.check_range("input_gain_walk", self.input_gain_walk, 0.0, 10.0, "1/sqrt(s)")
        p.check_range("input_gain_initial", self.input_gain_initial, 0.0, 10.0, "(-)", low_open=True)
        p.check_range("excitation_window", self.excitation_window, 0.0, 100.0, "s", low_open=True)
        p.check_range("excitation_threshold", self.excitation_threshold, 0.0, 100.0, "N*m")
        if p.check_finite("input_slow_cutoff", self.input_slow_cutoff, "Hz") and \
                isinstance(self.tremor_f_low, (int, float)) and not 0 < self.input_slow_cutoff < self.tremor_f_low:
            p.append(f"input_slow_cutoff must be within (0, tremor_f_low = {self.tremor_f_low!r}) Hz (below "
                     f"the tremor band), got {self.input_slow_cutoff!r}")
        if p.check_finite("tremor_lowpass", self.tremor_lowpass, "Hz") and self.tremor_lowpass != 0 and \
                isinstance(self.sample_time, (int, float)) and self.sample_time > 0 and \
                isinstance(self.tremor_f_high, (int, float)) and \
                not self.tremor_f_high < self.tremor_lowpass < 0.5 / self.sample_time:
            p.append(f"tremor_lowpass must be 0 (none) or within (tremor_f_high, {0.5 / self.sample_time:g}) Hz "
                     f"(above the band, below the Nyquist frequency), got {self.tremor_lowpass!r}")
        p.check_range("voluntary_jerk", self.voluntary_jerk, 0.0, 1e4, "rad/s^3/sqrt(Hz)", low_open=True)
        p.check_range("voluntary_tremor_std", self.voluntary_tremor_std, 0.0, 1.0, "rad", low_open=True)
        p.check_choice("intent_reference", self.intent_reference, INTENT_REFERENCES)
        p.extend(PREFIX + problem for problem in admittance_settings(self).validate(self.sample_time))
        if p.check_finite("tremor_f_high", self.tremor_f_high, "Hz") and \
                p.check_finite("tremor_f_low", self.tremor_f_low, "Hz") and \
                isinstance(self.sample_time, (int, float)) and self.sample_time > 0:
            quarter = 0.25 / self.sample_time
            if not 0.0 < self.tremor_f_low <= self.tremor_f_high < quarter:
                p.append(f"tremor_f_low, tremor_f_high must satisfy 0 < tremor_f_low <= tremor_f_high < "
                         f"{quarter:g} Hz (a quarter of the sample rate, where the discretisation holds), "
                         f"got {self.tremor_f_low!r}, {self.tremor_f_high!r}")
        return p

    def nominal_model(self):
        """The controller's nominal model for these fields."""
        from controller_fmu.nominal_model import nominal_model_from_settings

        return nominal_model_from_settings(ControllerSettings(
            **{name: getattr(self, name) for name in NOMINAL_MODEL_FIELDS}))

    def tremor_lowpass_coefficients(self) -> tuple[np.ndarray, np.ndarray] | None:
        """``(b, a)`` of the discrete low-pass on the tremor output (bilinear transform of a
        second-order Butterworth, cut-off pre-warped), None without one."""
        if not self.tremor_lowpass:
            return None
        c = 1.0 / math.tan(math.pi * self.tremor_lowpass * self.sample_time)
        norm = 1.0 + math.sqrt(2.0) * c + c * c
        b = np.array([1.0, 2.0, 1.0]) / norm
        a = np.array([1.0, 2.0 * (1.0 - c * c) / norm, (1.0 - math.sqrt(2.0) * c + c * c) / norm])
        return b, a

    @property
    def tremor_output_delay(self) -> float:
        """How late the tremor output is in the tremor band (s): the low-pass's group delay
        averaged over [``tremor_f_low``, ``tremor_f_high``] (``TREMOR_DELAY_POINTS`` evenly
        spaced frequencies), 0 without one. For ``H = B / A`` in ``z^-1`` the group delay
        is ``Re(sum k b_k z^-k / B) - Re(sum k a_k z^-k / A)`` samples."""
        coefficients = self.tremor_lowpass_coefficients()
        if coefficients is None:
            return 0.0
        b, a = coefficients
        omega = 2.0 * math.pi * self.sample_time * np.linspace(self.tremor_f_low, self.tremor_f_high,
                                                               TREMOR_DELAY_POINTS)
        powers = np.exp(-1j * np.outer(omega, np.arange(3)))   # z^-k on the unit circle
        k = np.arange(3)
        samples = (powers @ (k * b) / (powers @ b)).real - (powers @ (k * a) / (powers @ a)).real
        return float(samples.mean() * self.sample_time)

    @property
    def resonator_frequencies(self) -> np.ndarray:
        """Resonator frequencies (Hz), evenly spread over the band."""
        if self.resonators == 1:
            return np.array([0.5 * (self.tremor_f_low + self.tremor_f_high)])
        return np.linspace(self.tremor_f_low, self.tremor_f_high, self.resonators)


@dataclass(frozen=True)
class Estimate:
    """One estimator step at time t.

    Attributes:
        x: ``[q_rud, q_fe, dq_rud, dq_fe]`` (rad, rad/s); ``x_std`` their standard deviations.
        tau_tremor: tremor-band torque [RUD, FE] (N*m); ``tau_tremor_std`` its standard deviation.
        tau_bias: slow disturbance torque [RUD, FE] (N*m); ``tau_bias_std`` its standard deviation.
        gyro_bias: estimated gyroscope bias [RUD, FE] (rad/s).
        innovation: the measurement update's statistics, measurement order
            ``[q_rud, q_fe, dq_rud, dq_fe]``.
        voluntary: the estimated motion's voluntary part (``state_estimator.voluntary``).
        intent: with ``intent_reference = "admittance"`` the admittance's reference
            (``state_estimator.intent_admittance``), else None.
        input_gain: the input gain [RUD, FE] (1; 1 without ``input_gain_adaptation``),
            ``input_gain_std`` its standard deviation; ``excited``: per axis, whether the
            command excited it in this step (else it was frozen).
    """

    x: np.ndarray
    x_std: np.ndarray
    tau_tremor: np.ndarray
    tau_tremor_std: np.ndarray
    tau_bias: np.ndarray
    tau_bias_std: np.ndarray
    gyro_bias: np.ndarray
    innovation: Innovation
    voluntary: VoluntaryMotion
    input_gain: np.ndarray
    input_gain_std: np.ndarray
    excited: np.ndarray
    intent: IntentReference | None = None


class WristStateEstimator:
    """Set up from ``EstimatorSettings``; ``make_step(t, q_meas, dq_meas, tau_applied)`` per sample.

    ``tau_applied``: the exoskeleton torque [RUD, FE] (N*m; with the TAWE, at w1, w2) applied
    over the last step, from the previous sample to this one (ignored at the first sample).
    """

    def __init__(self, settings: EstimatorSettings, model=None):
        ProblemList(settings.validate()).raise_if_any("estimator settings")
        self.settings = s = settings
        self.model = settings.nominal_model() if model is None else model
        n_res = s.resonators
        lag = s.actuator_time_constant
        adapt = s.input_gain_adaptation
        self.n_disturbance = 4 + 4 * n_res + (2 if lag > 0 else 0) + (2 if adapt else 0)
        n = 4 + self.n_disturbance
        self.n = n
        h = s.sample_time
        # disturbance block: b and g random walks (identity), the resonators exactly
        Fdd = np.zeros((self.n_disturbance, self.n_disturbance))
        Phidd = np.eye(self.n_disturbance)
        qc = np.zeros(n)
        qc[2:4] = s.acceleration_noise ** 2
        qc[4:6] = s.bias_walk ** 2
        qc[6:8] = s.gyro_bias_walk ** 2
        self.tremor_rows = np.zeros((2, n))      # tau_tremor = tremor_rows @ z
        res_var = s.tremor_std ** 2 / max(n_res, 1)
        P0 = np.zeros(n)
        P0[:2], P0[2:4] = 1.0, 1.0               # vague prior on the state: the first readings decide
        P0[4:6], P0[6:8] = s.bias_initial ** 2, s.gyro_bias_initial ** 2
        for axis in range(2):
            for i, f in enumerate(s.resonator_frequencies):
                w = 2.0 * math.pi * f
                sigma = s.resonator_damping * w
                j = 4 + 2 * (n_res * axis + i)   # index within the disturbance block
                block = np.array([[-sigma, -w], [w, -sigma]])
                Fdd[j:j + 2, j:j + 2] = block
                Phidd[j:j + 2, j:j + 2] = math.exp(-sigma * h) * np.array(
                    [[math.cos(w * h), -math.sin(w * h)], [math.sin(w * h), math.cos(w * h)]])
                qc[4 + j:4 + j + 2] = 2.0 * sigma * res_var   # stationary variance res_var
                P0[4 + j:4 + j + 2] = res_var
                self.tremor_rows[axis, 4 + j] = 1.0
        # the applied torque a: d -> commands (through B); a first-order lag of the command
        self.command_of_disturbance = np.zeros((2, self.n_disturbance))
        self.lag_gain = 0.0                       # share of the command reached within a step
        if lag > 0:
            ja = 4 + 4 * n_res
            Fdd[ja:ja + 2, ja:ja + 2] = -np.eye(2) / lag
            Phidd[ja:ja + 2, ja:ja + 2] = math.exp(-h / lag) * np.eye(2)
            self.lag_gain = 1.0 - math.exp(-h / lag)
            self.command_of_disturbance[:, ja:ja + 2] = np.eye(2)
            P0[4 + ja:4 + ja + 2] = 1e-4            # nothing commanded before the start
            qc[4 + ja:4 + ja + 2] = 1e-4            # (N*m)^2/s: what the first-order model misses
        # the input gain g (last two states): a random walk while the command excites it
        self.gain_index = None
        z0 = np.zeros(n)
        if adapt:
            self.gain_index = np.arange(n - 2, n)
            qc[self.gain_index], P0[self.gain_index] = s.input_gain_walk ** 2, s.input_gain_initial ** 2
            z0[self.gain_index] = 1.0
            self._gain_select = np.zeros((2, self.n_disturbance))
            self._gain_select[:, -2:] = np.eye(2)
        self._command_slow = np.zeros((2, 2))    # the two first-order stages of the command's slow part
        self._commanded = False
        self._excitation = np.zeros((2, 2))      # running mean and mean square of the slow part about it
        self.Fdd, self.Phidd = Fdd, Phidd
        # the disturbance block's mean over a step (trapezoid): how it drives the wrist meanwhile
        self.disturbance_step_mean = 0.5 * (np.eye(self.n_disturbance) + Phidd)
        # discrete process noise: the continuous intensities over one step (first order in h)
        self.Q = np.diag(qc) * h
        # the torque columns of z: b and the resonators' c enter the wrist like a joint torque
        self.torque_of_disturbance = np.zeros((2, self.n_disturbance))
        self.torque_of_disturbance[:, 0:2] = np.eye(2)
        self.torque_of_disturbance += self.tremor_rows[:, 4:]
        self.H = np.zeros((4, n))
        self.H[:, :4] = np.eye(4)
        self.H[2:4, 6:8] = np.eye(2)
        self.R = np.diag([s.encoder_std ** 2] * 2 + [s.gyro_std ** 2] * 2)
        self.filter = KalmanFilter(z0, np.diag(P0))
        self.voluntary = VoluntaryMotionEstimator(h, s.voluntary_jerk, s.voluntary_tremor_std,
                                                  s.resonator_frequencies if n_res else [], s.resonator_damping,
                                                  s.encoder_std, s.gyro_std)
        self.intent = IntentAdmittance(admittance_settings(s), h) if s.intent_reference == "admittance" else None
        self._started = False
        self._next_time: float | None = None
        self._lowpass = s.tremor_lowpass_coefficients()
        self._lowpass_state = np.zeros((2, 2))   # transposed direct form II, per axis

    # --- the model over one step ------------------------------------------------------
    def input_gain(self) -> np.ndarray:
        """The input gain [RUD, FE] the model applies to the command (1 without adaptation)."""
        return np.ones(2) if self.gain_index is None else self.filter.z[self.gain_index]

    def _wrist_drive(self, u):
        """The wrist model at the current estimate with the torque ``u`` over the step:
        ``(lin, Exd, drive)``, its linearisation, ``Exd`` (4, n_d): how the disturbance block
        (and the applied torque, with a lag) drives x', and ``drive`` (4,): the part of x'
        that is neither ``A x`` nor ``Exd d`` (the model's offset, the command without a lag)."""
        z = self.filter.z
        d = z[4:]
        u = np.asarray(u, dtype=float)
        commands = self.command_of_disturbance @ d if self.lag_gain else u
        if self.gain_index is None:
            lin = self.model.linearize(z[:4], commands, self.torque_of_disturbance @ d)
            Exd = lin.E @ self.torque_of_disturbance + lin.B @ self.command_of_disturbance
            return lin, Exd, (lin.K if self.lag_gain else lin.B @ u + lin.K)
        gain = z[self.gain_index]
        lin = self.model.linearize(z[:4], gain * commands, self.torque_of_disturbance @ d)
        # gain * command: linear in the gain for a known command; with a lag, to first order
        # about the estimate at the step's mean applied torque (the one the transition applies)
        if self.lag_gain:
            command_mean = self.command_of_disturbance @ (self.disturbance_step_mean @ d) + 0.5 * self.lag_gain * u
            drive = lin.K - lin.B @ (gain * command_mean)
        else:
            command_mean, drive = u, lin.K
        Exd = lin.E @ self.torque_of_disturbance + lin.B @ (gain[:, None] * self.command_of_disturbance
                                                            + command_mean[:, None] * self._gain_select)
        return lin, Exd, drive

    def transition(self, u, drive=None) -> tuple[np.ndarray, np.ndarray]:
        """``Phi`` and the offset over one step of the model linearised at the current
        estimate (``drive``: that of ``_wrist_drive``, when the caller has it)."""
        h = self.settings.sample_time
        lin, Exd, accel = self._wrist_drive(u) if drive is None else drive
        A = lin.A
        Ah = A * h
        # gamma ~ the integral of exp(A s) over the step (third order) and Phixx = I + gamma A:
        # every torque (command, model offset, disturbance) reaches the state through the same
        # gamma, so a constant disturbance and the torque that balances it cancel over a step
        # as they do in the continuous model. With mixed rules they did not, and the filter
        # settled on a rate offset (a wrong rate with a gyroscope bias to match) instead.
        gamma = h * (np.eye(4) + 0.5 * Ah + Ah @ Ah / 6.0)
        Phixx = np.eye(4) + gamma @ A
        Phixd = gamma @ Exd @ self.disturbance_step_mean
        Phi = np.zeros((self.n, self.n))
        Phi[:4, :4], Phi[:4, 4:], Phi[4:, 4:] = Phixx, Phixd, self.Phidd
        offset = np.zeros(self.n)
        u = np.asarray(u, dtype=float)
        if self.lag_gain:
            # the lag moves towards the command within the step; the wrist sees half of that (trapezoid)
            offset[:4] = gamma @ (accel + 0.5 * self.lag_gain * (lin.B @ (self.input_gain() * u)))
            offset[4:] = self.lag_gain * (self.command_of_disturbance.T @ u)
        else:
            offset[:4] = gamma @ accel
        return Phi, offset

    def _tremor_output(self, tremor: np.ndarray) -> np.ndarray:
        """The bank's sum through the low-pass (``tremor_lowpass``), when there is one."""
        if self._lowpass is None:
            return tremor
        b, a = self._lowpass
        w = self._lowpass_state
        out = b[0] * tremor + w[:, 0]
        w[:, 0] = b[1] * tremor - a[1] * out + w[:, 1]
        w[:, 1] = b[2] * tremor - a[2] * out
        return out

    def make_step(self, t: float, q_meas, dq_meas, tau_applied) -> Estimate:
        """The estimate at ``t`` (s) from the readings at ``t`` and the torque applied since the
        previous sample, one ``sample_time`` earlier (a jump in ``t`` raises ValueError)."""
        if self._next_time is not None and abs(t - self._next_time) > 1e-9 * max(1.0, abs(t)):
            raise ValueError(f"t must be {self._next_time:.9g} s (one sample after the last, no jumps), "
                             f"got {t:.9g} s")
        self._next_time = t + self.settings.sample_time
        u = np.asarray(tau_applied, dtype=float)
        excited = np.zeros(2, dtype=bool)
        if self._started and self.gain_index is not None:
            excited = self._excited(u)
        drive = self._wrist_drive(u)   # at the last estimate: for the prediction and the gyroscope's age
        lin, Exd, accel = drive
        if self._started:
            Phi, offset = self.transition(u, drive)
            Q = self.Q
            if self.gain_index is not None:
                Q = Q.copy()
                Q[self.gain_index[~excited], self.gain_index[~excited]] = 0.0
            self.filter.predict(Phi, offset, Q)
        self._started = True
        y = np.concatenate([np.asarray(q_meas, dtype=float), np.asarray(dq_meas, dtype=float)])
        H, latency = self.H, self.settings.gyro_latency
        if latency > 0:
            # dq(t - L) ~ dq - L q'': the model's acceleration, affine in the state
            acc_rows = np.hstack([lin.A[2:4], Exd[2:4]])
            H = self.H.copy()
            H[2:4] -= latency * acc_rows
            # the rows above predict y linearly; the affine remainder of the acceleration
            y = y.copy()
            y[2:4] += latency * accel[2:4]
        if self.gain_index is None:
            innovation = self.filter.update(y, H, self.R)
        else:
            innovation = self.filter.update(y, H, self.R, frozen=self.gain_index[~excited])
            self.filter.z[self.gain_index] = np.clip(self.filter.z[self.gain_index], *INPUT_GAIN_RANGE)
        z, P = self.filter.z, self.filter.P
        T = self.tremor_rows
        tremor, tremor_std = T @ z, np.sqrt(np.einsum("ij,jk,ik->i", T, P, T))
        tau_bias, tau_bias_std = z[4:6].copy(), np.sqrt(np.diag(P)[4:6])
        gain, gain_std = self.input_gain().copy(), np.zeros(2)
        if self.gain_index is not None:
            # the slow disturbance as the nominal controller sees it: b and the gain's error on
            # the command's slow part
            slow, g = self._command_slow[1], self.gain_index
            tau_bias += (gain - 1.0) * slow
            tau_bias_std = np.sqrt(np.maximum(np.diag(P)[4:6] + slow ** 2 * P[g, g] + 2.0 * slow * P[[4, 5], g], 0.0))
            gain_std = np.sqrt(P[g, g])
        intent = None
        if self.intent is not None:
            gravity = self.gravity_torque(z[:2]) if self.intent.settings.gravity_share.any() else np.zeros(2)
            intent = self.intent.make_step(z[:2], tau_bias, gravity)
        return Estimate(
            x=z[:4].copy(), x_std=np.sqrt(np.diag(P)[:4]),
            tau_tremor=self._tremor_output(tremor), tau_tremor_std=tremor_std,
            tau_bias=tau_bias, tau_bias_std=tau_bias_std, gyro_bias=z[6:8].copy(), innovation=innovation,
            voluntary=self.voluntary.make_step(z[:2], z[2:4]), input_gain=gain, input_gain_std=gain_std,
            excited=excited, intent=intent)

    def gravity_torque(self, q) -> np.ndarray:
        """The nominal model's static torque at the joints at rest at ``q`` [RUD, FE] (rad),
        with no command (N*m, the bias's units): gravity, what a wrong hand mass scales."""
        x = np.concatenate([np.asarray(q, dtype=float), np.zeros(2)])
        lin = self.model.linearize(x, np.zeros(2), np.zeros(2))
        return np.linalg.solve(lin.E[2:4], (lin.A @ x + lin.K)[2:4])

    def reference_preview(self, estimate: Estimate, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The ``ref_*`` outputs after the step that gave ``estimate`` (``intent_reference``):
        ``[q_rud, q_fe, dq_rud, dq_fe]`` now and (steps, 4) rows at t + k h, k = 1..steps."""
        now, source = (estimate.intent, self.intent) if self.intent is not None else (estimate.voluntary, self.voluntary)
        return np.concatenate([now.q, now.dq]), source.preview(steps)

    def _excited(self, u) -> np.ndarray:
        """Per axis, whether the command excites the input gain: the RMS of its slow part
        (two first-order stages at ``input_slow_cutoff``) about its running mean (time
        constant ``excitation_window``) is above ``excitation_threshold`` (0: always). The
        first command sets every stage, so a constant command never excites."""
        s, h = self.settings, self.settings.sample_time
        slow, (mean, square) = self._command_slow, self._excitation
        if not self._commanded:
            slow[:] = u
            mean[:] = u
            self._commanded = True
        a = 1.0 - math.exp(-2.0 * math.pi * s.input_slow_cutoff * h)
        slow[0] += a * (u - slow[0])
        slow[1] += a * (slow[0] - slow[1])
        w = 1.0 - math.exp(-h / s.excitation_window)
        mean += w * (slow[1] - mean)
        square += w * ((slow[1] - mean) ** 2 - square)
        if not s.excitation_threshold:
            return np.ones(2, dtype=bool)
        return np.sqrt(square) > s.excitation_threshold
