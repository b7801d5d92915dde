"""Tests of the Kalman filter and the wrist estimator against known answers.

* On a linear plant the Kalman filter is exact: its covariance converges to the solution
  of the discrete algebraic Riccati equation (scipy's, an independent solver), and over a
  long run with the model's own noises the normalised estimation error squared (NEES) and
  the normalised innovation squared (NIS) stay inside their chi-square bounds.
* On the nonlinear nominal wrist with a constant and a tremor-band disturbance, the
  estimator recovers both: the slow one as ``tau_bias``, the oscillation as ``tau_tremor``.
"""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from controller_fmu.model import NominalModel
from cosim_common.settings import SettingsError
from exo_hardware.sensors import SensorsCore, SensorSettings
from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from state_estimator.kalman import KalmanFilter

H = 0.005


class LinearWrist(NominalModel):
    """x' = A x + B (u + tau): two decoupled inertias (2e-3 kg m^2 unless told) on springs
    (0.5 N m/rad) with damping (0.1 N m s/rad): a linear plant."""

    def __init__(self, inertia: float = 2e-3):
        k, c = 0.5, 0.1
        self.A = np.zeros((4, 4))
        self.A[:2, 2:] = np.eye(2)
        self.A[2:, :2], self.A[2:, 2:] = -k / inertia * np.eye(2), -c / inertia * np.eye(2)
        self.B = np.zeros((4, 2))
        self.B[2:] = np.eye(2) / inertia

    def _evaluate(self, x, u, tau, jacobians):
        if not jacobians:
            return self.A @ np.asarray(x) + self.B @ (np.asarray(u) + np.asarray(tau))
        return np.concatenate([self.A.ravel(), self.B.ravel(), self.B.ravel(), np.zeros(4)])


# every state moves enough within the run that time averages of NEES mix (a gyroscope bias
# as stable as the default one would stay near its single draw)
SETTINGS = dict(resonators=3, tremor_std=0.1, bias_walk=0.2, acceleration_noise=2.0,
                gyro_bias_walk=0.02, gyro_bias_initial=0.01, bias_initial=0.2, gyro_latency=0.0)


def linear_estimator(**overrides):
    return WristStateEstimator(EstimatorSettings(**{**SETTINGS, **overrides}), model=LinearWrist())


def test_covariance_converges_to_the_riccati_solution():
    est = linear_estimator()
    Phi, _ = est.transition(np.zeros(2))       # constant: the plant is linear
    kf = est.filter
    for _ in range(3000):                      # the covariance recursion does not depend on the data
        kf.update(np.zeros(4), est.H, est.R)
        kf.predict(Phi, np.zeros(est.n), est.Q)
    predicted = kf.P                           # the a-priori covariance
    riccati = solve_discrete_are(Phi.T, est.H.T, est.Q, est.R)
    assert_allclose(predicted, riccati, rtol=1e-6, atol=1e-12 * np.abs(riccati).max())


def run_linear_truth(est, steps, rng):
    """The truth drawn from the filter's prior and moved by the model's own noises; yields
    (true state, estimator step) per sample."""
    Phi, _ = est.transition(np.zeros(2))
    n = est.n
    z = rng.multivariate_normal(est.filter.z, est.filter.P)
    L_Q, L_R = np.linalg.cholesky(est.Q + 1e-30 * np.eye(n)), np.linalg.cholesky(est.R)
    for k in range(steps):
        if k:
            z = Phi @ z + L_Q @ rng.standard_normal(n)
        y = est.H @ z + L_R @ rng.standard_normal(4)
        yield z, est.make_step(k * est.settings.sample_time, y[:2], y[2:], np.zeros(2))


def test_nis_over_a_long_run_is_inside_its_chi_square_bounds():
    # an optimal filter's innovations are white: the time average of NIS over a long run
    # is a sum of independent chi-square(4) variables
    steps = 2000
    nis = [step.innovation.nis for _, step in run_linear_truth(linear_estimator(), steps, np.random.default_rng(42))]
    low, high = chi2.ppf([0.005, 0.995], steps * 4) / steps
    assert low < np.mean(nis) < high


def test_nees_over_independent_runs_is_inside_its_chi_square_bounds():
    # estimation errors are correlated in time, so NEES is averaged over independent runs
    # (each 80 steps from its own prior draw), at their last and middle samples
    runs, rng = 30, np.random.default_rng(1)
    nees = {40: [], 79: []}
    for _ in range(runs):
        est = linear_estimator()
        for k, (z, _) in enumerate(run_linear_truth(est, 80, rng)):
            if k in nees:
                e = z - est.filter.z
                nees[k].append(e @ np.linalg.solve(est.filter.P, e))
    n = linear_estimator().n
    low, high = chi2.ppf([0.005, 0.995], runs * n) / runs
    for k, values in nees.items():
        assert low < np.mean(values) < high, (k, np.mean(values), low, high)


def test_kalman_update_is_the_bayesian_posterior_of_a_scalar():
    kf = KalmanFilter([1.0], [[4.0]])
    innovation = kf.update([3.0], np.array([[1.0]]), np.array([[1.0]]))
    # prior N(1, 4), measurement 3 with variance 1: posterior mean 1 + 4/5 * 2, variance 4/5
    assert_allclose([kf.z[0], kf.P[0, 0], innovation.nis], [2.6, 0.8, 4.0 / 5.0], rtol=1e-12)


def simulate_wrist(disturbance, seconds, settings=None, seed=0, lag=0.0, target=lambda t: (0.0, 0.2)):
    """The nominal wrist (its own model, integrated by RK4 on 1.25 ms) held at ``target(t)``
    by a PD plus gravity command, pushed by ``disturbance(t)``, read by the Sensors; the
    command reaches the wrist through a first-order lag of time constant ``lag`` (s). Rows:
    (t, true state, disturbance, estimate, the gyroscope bias in the reading)."""
    est = WristStateEstimator(settings or EstimatorSettings())
    model = est.model
    sensors = SensorsCore(SensorSettings(seed=seed))
    x = np.array([0.0, 0.2, 0.0, 0.0])
    u, applied = np.zeros(2), np.zeros(2)
    rows = []
    for k in range(int(round(seconds / H))):
        t = k * H
        reading = sensors.make_step(t, x[:2], x[2:])
        estimate = est.make_step(t, reading.q, reading.dq, u)
        rows.append((t, x.copy(), disturbance(t), estimate, reading.gyro_bias))
        u = 2.0 * (np.array(target(t)) - estimate.x[:2]) - 0.05 * estimate.x[2:] - model.gravity_torque(estimate.x[:2])
        for i in range(4):
            dt = H / 4
            if lag > 0:
                applied = u + (applied - u) * math.exp(-dt / lag)
            else:
                applied = u
            tau = lambda s: disturbance(s)
            f = lambda s, xx: model.dynamics(xx, applied, tau(s))
            k1 = f(t + i * dt, x)
            k2 = f(t + (i + 0.5) * dt, x + 0.5 * dt * k1)
            k3 = f(t + (i + 0.5) * dt, x + 0.5 * dt * k2)
            k4 = f(t + (i + 1) * dt, x + dt * k3)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return rows


def test_constant_model_error_becomes_the_bias_estimate():
    offset = np.array([0.3, -0.2])
    rows = simulate_wrist(lambda t: offset, 2.0)
    bias = np.array([r[3].tau_bias for r in rows[-200:]])
    assert_allclose(bias.mean(axis=0), offset, atol=0.01)
    tremor = np.array([r[3].tau_tremor for r in rows[-200:]])
    assert np.abs(tremor).mean() < 0.01                 # little of it in the tremor band


def test_a_held_posture_under_a_constant_error_is_estimated_at_rest():
    # The wrist is held still against gravity and a constant error: the estimator must find
    # it at rest (rate 0), the disturbance equal to the error and the gyroscope's bias equal
    # to the Sensors' draw, not a rate offset with a gyroscope bias to match.
    offset = np.array([0.3, -0.2])
    rows = simulate_wrist(lambda t: offset, 6.0, seed=3)[-400:]
    estimates = [r[3] for r in rows]
    true_rate = np.array([r[1][2:] for r in rows]).mean(axis=0)
    rate = np.array([e.x[2:] for e in estimates]).mean(axis=0)
    assert_allclose(rate, true_rate, atol=1e-3)          # the gyroscope's noise over 400 samples: 4e-4
    gyro_bias = np.array([r[4] for r in rows]).mean(axis=0)
    assert_allclose(np.array([e.gyro_bias for e in estimates]).mean(axis=0), gyro_bias, atol=1e-3)
    assert_allclose(np.array([e.tau_bias for e in estimates]).mean(axis=0), offset, atol=4e-3)


def test_tremor_band_torque_is_tracked():
    def disturbance(t):
        return np.array([0.05 * math.sin(2 * math.pi * 4.0 * t), 0.1 * math.sin(2 * math.pi * 5.3 * t + 1.0)])
    rows = simulate_wrist(disturbance, 4.0)[300:]
    truth = np.array([r[2] for r in rows])
    tremor = np.array([r[3].tau_tremor for r in rows])
    r2 = 1 - ((tremor - truth) ** 2).sum(axis=0) / (truth ** 2).sum(axis=0)
    assert np.all(r2 > 0.8), r2
    bias = np.array([r[3].tau_bias for r in rows])
    assert np.abs(bias).mean() < 0.01                     # nothing of it in the slow part
    state_error = np.array([r[3].x - r[1] for r in rows])
    # below the encoders' own error (2.3e-4 rad) in angle; in rate about the gyroscope's (7.6e-3 rad/s)
    assert np.sqrt((state_error[:, :2] ** 2).mean()) < 1.5e-4
    assert np.sqrt((state_error[:, 2:] ** 2).mean()) < 1.2e-2


def test_a_known_actuator_lag_is_not_mistaken_for_a_disturbance():
    # the target steps every 0.25 s: the command jumps, the lagged torque follows 10 ms later
    def target(t):
        return (0.0, 0.2 + 0.1 * (int(t / 0.25) % 2))
    nothing = lambda t: np.zeros(2)
    def disturbance_peak(time_constant):
        """FE: the largest disturbance torque the estimator invents where there is none."""
        rows = simulate_wrist(nothing, 1.5, EstimatorSettings(actuator_time_constant=time_constant),
                              lag=0.01, target=target)[40:]
        return np.abs([r[3].tau_bias[1] + r[3].tau_tremor[1] for r in rows]).max()
    modelled, ignored = disturbance_peak(0.01), disturbance_peak(0.0)
    assert modelled < 0.6 * ignored, (modelled, ignored)   # measured: 0.05 against 0.11 N*m


def test_bad_settings_are_listed():
    problems = EstimatorSettings(resonators=-1, tremor_f_high=60.0, encoder_std=0.0).validate()
    assert {p.split()[0].rstrip(",") for p in problems} == {"encoder_std", "resonators", "tremor_f_low"}
    with pytest.raises(SettingsError):
        WristStateEstimator(EstimatorSettings(nominal_preset="giant"))


def test_the_wrist_of_the_nominal_model_is_the_estimators_own_setting():
    from controller_fmu.nominal_model import NominalWristModel, nominal_model_from_settings
    from controller_fmu.settings import ControllerSettings

    serial = EstimatorSettings(nominal_wrist_kinematics="serial", nominal_preset="mannequin")
    model = serial.nominal_model()
    assert isinstance(model, NominalWristModel)
    # the same dynamics as the controller's serial model of the same fields (the split one
    # differs: its hand turns about two joints per rotation)
    x, u = np.array([0.1, -0.3, 0.5, -0.2]), np.array([0.05, 0.2])
    controller = ControllerSettings(nominal_wrist_kinematics="serial", nominal_preset="mannequin")
    assert_allclose(model.dynamics(x, u), nominal_model_from_settings(controller).dynamics(x, u), rtol=1e-12)
    split = EstimatorSettings(nominal_preset="mannequin").nominal_model()
    assert np.abs(split.dynamics(x, u) - model.dynamics(x, u)).max() > 1e-3
    assert any(p.startswith("nominal_wrist_kinematics")
               for p in EstimatorSettings(nominal_wrist_kinematics="hinge").validate())


def test_tremor_lowpass_is_scipys_butterworth_and_its_delay_is_the_group_delay():
    """The tremor output's low-pass against scipy.signal (an independent design and filter):
    coefficients, the filtered sequence and the group delay averaged over the band (2-8 Hz)."""
    from scipy.signal import butter, group_delay, lfilter

    settings = EstimatorSettings(tremor_lowpass=12.0)
    b, a = butter(2, 12.0, fs=200.0)
    ours_b, ours_a = settings.tremor_lowpass_coefficients()
    assert_allclose(ours_b, b, rtol=1e-12) and assert_allclose(ours_a, a, rtol=1e-12)
    estimator = WristStateEstimator(settings)
    x = np.random.default_rng(3).normal(size=(300, 2))
    filtered = np.array([estimator._tremor_output(row) for row in x])
    assert_allclose(filtered, lfilter(b, a, x, axis=0), rtol=0, atol=1e-12)
    band = np.linspace(settings.tremor_f_low, settings.tremor_f_high, 61)
    assert settings.tremor_output_delay == pytest.approx(group_delay((b, a), w=band, fs=200.0)[1].mean() * 0.005,
                                                         rel=1e-9)
    narrow = EstimatorSettings(tremor_lowpass=12.0, tremor_f_low=4.0, tremor_f_high=5.0)
    assert narrow.tremor_output_delay == pytest.approx(
        group_delay((b, a), w=np.linspace(4.0, 5.0, 61), fs=200.0)[1].mean() * 0.005, rel=1e-9)
    assert EstimatorSettings().tremor_output_delay == 0.0
    assert any(p.startswith("tremor_lowpass") for p in EstimatorSettings(tremor_lowpass=6.0).validate())


# --- the input gain (input_gain_adaptation) ---------------------------------------------

def run_scaled_linear_wrist(scale, seconds, command, seed=0, **overrides):
    """The linear plant with its inertias ``scale`` times the model's (the command's effect
    1 / scale times the model's), driven open loop by ``command(t)`` and read with the
    estimator's own noises (default settings, no gyroscope latency); returns the input-gain
    estimates and the last estimate."""
    settings = EstimatorSettings(**{"gyro_latency": 0.0, "input_gain_adaptation": True, **overrides})
    est, truth, rng = WristStateEstimator(settings, model=LinearWrist()), LinearWrist(), np.random.default_rng(seed)
    noise = np.sqrt(np.diag(est.R))
    x, u, gains = np.zeros(4), np.zeros(2), []
    for k in range(int(round(seconds / H))):
        y = x + noise * rng.standard_normal(4)
        estimate = est.make_step(k * H, y[:2], y[2:], u)
        gains.append(estimate.input_gain)
        u = command(k * H)
        for _ in range(10):   # Euler on H / 10: the plant's own integration, not the filter's
            x = x + H / 10 * (truth.A @ x + truth.B @ (u / scale))
    return np.array(gains), estimate


def exciting_command(t):
    return np.array([0.05 * math.sin(2 * math.pi * 0.7 * t),
                     0.08 * math.sin(2 * math.pi * 0.45 * t + 1.0) + 0.03 * math.sin(2 * math.pi * 1.3 * t)])


@pytest.mark.parametrize("scale", [0.5, 2.0])
def test_the_input_gain_converges_to_the_inverse_of_the_hands_scale(scale):
    # a hand `scale` times the model's inertia accelerates 1 / scale times as much per N*m;
    # measured after 20 s: within 5 % (0.5) and 10 % (2.0) of 1 / scale, 0.25-0.6 standard
    # deviations of the estimate away
    gains, last = run_scaled_linear_wrist(scale, 20.0, exciting_command)
    assert_allclose(gains[-1] * scale, 1.0, atol=0.15)
    assert np.all(np.abs(gains[-1] - 1.0 / scale) < 2.0 * last.input_gain_std)


def test_the_input_gain_does_not_drift_on_a_silent_or_stationary_command():
    # a silent or constant command cannot tell the gain from the slow disturbance: the
    # excitation check reads it as unexcited and the gain stays at its prior; an exciting
    # command is read as exciting after its first samples
    for command in (lambda t: np.zeros(2), lambda t: np.array([0.05, 0.08])):
        gains, last = run_scaled_linear_wrist(2.0, 10.0, command)
        assert np.all(gains == 1.0) and not last.excited.any()
    settings = EstimatorSettings(gyro_latency=0.0, input_gain_adaptation=True)
    est = WristStateEstimator(settings, model=LinearWrist())
    excited = [est.make_step(k * H, np.zeros(2), np.zeros(2), exciting_command(k * H)).excited
               for k in range(1000)]
    assert np.mean(excited[100:], axis=0).min() > 0.9


def test_nees_and_nis_with_the_input_gain_are_inside_their_chi_square_bounds():
    # the truth: the linear plant as the filter models it, its gain drawn from the prior and
    # constant (input_gain_walk 0, so that freezing changes no noise), an exciting command
    runs, steps, rng = 30, 200, np.random.default_rng(5)
    nees, nis = [], []
    for _ in range(runs):
        est = linear_estimator(input_gain_adaptation=True, input_gain_walk=0.0)
        n = est.n
        z = rng.multivariate_normal(est.filter.z, est.filter.P)
        L_Q, L_R = np.linalg.cholesky(est.Q + 1e-30 * np.eye(n)), np.linalg.cholesky(est.R)
        u = np.zeros(2)
        for k in range(steps):
            if k:
                Phi, offset = est.transition(u)   # linear in z for the linear plant
                z = Phi @ z + offset + L_Q @ rng.standard_normal(n)
            y = est.H @ z + L_R @ rng.standard_normal(4)
            nis.append(est.make_step(k * H, y[:2], y[2:], u).innovation.nis)
            u = exciting_command(k * H)
        e = z - est.filter.z
        nees.append(e @ np.linalg.solve(est.filter.P, e))
    low, high = chi2.ppf([0.005, 0.995], runs * n) / runs
    assert low < np.mean(nees) < high
    low, high = chi2.ppf([0.005, 0.995], len(nis) * 4) / len(nis)
    assert low < np.mean(nis) < high


def test_the_reported_disturbances_are_those_a_nominal_controller_needs():
    # the tremor as the model sees it (the bank's sum), the slow disturbance with the gain's
    # error on the command's slow part; the gain's column in the transition is the command's
    # effect over the step
    est = linear_estimator(input_gain_adaptation=True)
    u = np.array([0.1, -0.2])
    est.make_step(0.0, np.zeros(2), np.zeros(2), u)
    est.filter.z[est.gain_index] = [2.0, 0.5]
    est.filter.z[4:6] = [0.01, -0.02]
    step = est.make_step(H, np.zeros(2), np.zeros(2), u)
    z = est.filter.z
    assert_allclose(step.tau_tremor, est.tremor_rows @ z, rtol=1e-12)
    assert_allclose(step.tau_bias, z[4:6] + (z[est.gain_index] - 1.0) * est._command_slow[1], rtol=1e-12)
    # one step of the linear plant under the command: the exact zero-order hold (scipy's expm)
    from scipy.linalg import expm

    model, block = LinearWrist(), np.zeros((6, 6))
    block[:4, :4], block[:4, 4:] = model.A * H, model.B * H
    command_effect = expm(block)[:4, 4:] * u           # column j: the effect of gain j on x
    Phi, _ = est.transition(u)
    assert_allclose(Phi[:4, est.gain_index], command_effect, rtol=1e-2, atol=1e-9)   # third order in the step: 0.5 %


def test_input_gain_settings_are_checked():
    problems = EstimatorSettings(input_gain_adaptation=True, with_exoskeleton=True, input_slow_cutoff=3.0,
                                 input_gain_initial=0.0).validate()
    assert {p.split()[0] for p in problems} == {"input_gain_adaptation", "input_gain_initial", "input_slow_cutoff"}
