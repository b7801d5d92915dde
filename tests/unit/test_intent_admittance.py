"""Tests of the intent admittance (``state_estimator.intent_admittance``) against independent
references:

* its step and frequency response against the analytic second-order system
  ``1 / (M s^2 + D s + K)`` (scipy.signal), its torque filter against scipy's Butterworth;
* its preview against stepping it with the torque held;
* the model-error map against a known offset and gravity share;
* the closed loop on a linear wrist (a user's PD, the estimator's bias, the admittance and a
  stiff inner tracking loop): its eigenvalues from an assembly written here, checked against
  a simulation of the code's own objects, inside the unit circle for the shipped settings and
  outside for an inertia too light for the estimate's lag.
"""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal
from scipy.linalg import solve_discrete_are

from cosim_common.settings import SettingsError
from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from state_estimator.intent_admittance import (AdmittanceSettings, IntentAdmittance, admittance_settings,
                                               identify_model_error)
from tests.unit.test_state_estimator import LinearWrist
from tremorsim.measured_loop import INTENT_ESTIMATOR

H = 0.005


def _constant_bias_response(settings, steps, torque):
    """The admittance's angle and rate under a bias that steps to ``torque`` after the first sample."""
    adm = IntentAdmittance(settings, H)
    adm.make_step([0.0, 0.0], [0.0, 0.0])
    rows = [adm.make_step([0.0, 0.0], [torque, -torque]) for _ in range(steps)]
    return np.array([r.q for r in rows]), np.array([r.dq for r in rows])


@pytest.mark.parametrize("inertia, damping, stiffness", [(0.02, 0.01, 0.0), (0.01, 0.05, 0.4)])
def test_step_response_is_the_second_order_systems_through_the_filter(inertia, damping, stiffness):
    settings = AdmittanceSettings(inertia=inertia, damping=damping, stiffness=stiffness, torque_cutoff=2.0)
    steps, torque = 4000, 0.01
    q, dq = _constant_bias_response(settings, steps, torque)
    # reference: the Butterworth low-pass (scipy) in series with 1 / (M s^2 + D s + K), the
    # filter's output held over each sample (zero-order hold), from scipy.signal
    b, a = signal.butter(2, 2.0, fs=1.0 / H)
    filtered = signal.lfilter(b, a, np.full(steps, torque))
    # the angle and rate of M x'' + D x' + K x = u (state space), exactly discretised
    ss = signal.cont2discrete((np.array([[0.0, 1.0], [-stiffness / inertia, -damping / inertia]]),
                               np.array([[0.0], [1.0 / inertia]]), np.eye(2), np.zeros((2, 1))), H, method="zoh")
    # the admittance moves under the torque filtered at the previous sample (dlsim's x_k
    # holds the inputs up to k - 1)
    _, _, states = signal.dlsim((*ss[:4], H), filtered)
    assert_allclose(q[:, 0], states[:, 0], rtol=1e-9, atol=1e-15)
    assert_allclose(q[:, 1], -states[:, 0], rtol=1e-9, atol=1e-15)
    assert_allclose(dq[:, 0], states[:, 1], rtol=1e-9, atol=1e-15)
    # and the continuous system sampled (lsim, input held over each sample) agrees
    _, angle, _ = signal.lsim(signal.lti([1.0], [inertia, damping, stiffness]), filtered, np.arange(steps) * H,
                              interp=False)
    assert_allclose(q[:, 0], angle, rtol=1e-6, atol=1e-9 * np.abs(angle).max())
    if stiffness:   # settles at torque / K, as the analytic static gain says
        assert q[-1, 0] == pytest.approx(torque / stiffness, rel=1e-3)
    else:           # a mass-damper: the rate settles at torque / D
        assert dq[-1, 0] == pytest.approx(torque / damping, rel=1e-3)


def test_frequency_response_is_analytic_and_stiff_in_the_tremor_band():
    settings = AdmittanceSettings(inertia=0.02, damping=0.01, torque_cutoff=1.5)
    gains = {}
    for f in (0.3, 1.0, 5.0):
        w = 2 * math.pi * f
        steps = int(round(40.0 / H))
        t = np.arange(steps) * H
        adm = IntentAdmittance(settings, H)
        torque = 0.01 * np.sin(w * t)
        q = np.array([adm.make_step([0.0, 0.0], [u, 0.0]).q[0] for u in torque])
        # steady amplitude and phase by projection over the last 20 s (whole periods)
        keep = t >= 20.0
        keep &= t < 20.0 + math.floor(20.0 * f) / f
        basis = np.exp(-1j * w * t[keep])
        measured = 2 * np.mean((q[keep] - q[keep].mean()) * basis) / (2 * np.mean(torque[keep] * basis))
        # analytic: the discrete filter (scipy) times the admittance (exact ZOH, scipy) and one
        # sample of delay, evaluated at e^{j w h}
        z = np.exp(1j * w * H)
        b, a = signal.butter(2, 1.5, fs=1.0 / H)
        # the continuous admittance with a zero-order hold: (1 - z^-1) Z{G(s) / s}, with
        # G(s) / s = 1 / (s^2 (M s + D)) in partial fractions at s = 0 (double) and -D/M
        m, d = 0.02, 0.01
        p = math.exp(-d / m * H)
        step_sampled = (H / d * z / (z - 1) ** 2 - m / d ** 2 * z / (z - 1) + m / d ** 2 * z / (z - p))
        analytic = np.polyval(b, z) / np.polyval(a, z) * (1 - 1 / z) * step_sampled
        assert abs(measured) == pytest.approx(abs(analytic), rel=2e-3)
        assert np.angle(measured / analytic) == pytest.approx(0.0, abs=2e-3)
        gains[f] = abs(measured)
    # stiff inside the band: at 5 Hz a torque moves the reference over 1000 times less than
    # at 0.3 Hz (the user's motion)
    assert gains[5.0] < 1e-3 * gains[0.3]


def test_preview_is_the_admittance_stepped_with_the_torque_held():
    settings = AdmittanceSettings(inertia=0.01, damping=0.02, stiffness=0.3, torque_cutoff=3.0)
    adm = IntentAdmittance(settings, H)
    assert_allclose(adm.preview(5), np.zeros((5, 4)))
    rng = np.random.default_rng(4)
    for _ in range(50):
        adm.make_step([0.1, -0.2], rng.normal(0.0, 0.02, 2))
    preview = adm.preview(20)
    # step a copy with its filtered torque held: the filter input equal to its output, at rest
    state, held = adm.state.copy(), adm.tau_user.copy()
    for k in range(20):
        state = adm.Ad @ state + np.outer(adm.Bd, held)
        assert_allclose(preview[k], np.concatenate([adm.origin + state[0], state[1]]), rtol=1e-12, atol=1e-15)


def test_the_model_error_map_is_identified_and_removed():
    rng = np.random.default_rng(1)
    gravity = np.column_stack([0.3 * np.sin(np.linspace(-1, 1, 60)), 0.5 * np.cos(np.linspace(-1, 1, 60))])
    offset, share = np.array([0.02, -0.01]), np.array([-0.4, 0.25])
    bias = offset + share * gravity + rng.normal(0.0, 1e-4, gravity.shape)
    found_offset, found_share = identify_model_error(gravity, bias)
    assert_allclose(found_offset, offset, atol=1e-3)
    assert_allclose(found_share, share, atol=5e-3)
    adm = IntentAdmittance(AdmittanceSettings(offset_rud=offset[0], offset_fe=offset[1], gravity_share_rud=share[0],
                                              gravity_share_fe=share[1]), H)
    user = np.array([0.003, -0.002])
    assert_allclose(adm.user_torque(offset + share * gravity[7] + user, gravity[7]), user, atol=1e-15)
    with pytest.raises(ValueError, match="axis 1: the calibration's postures must vary the gravity torque"):
        identify_model_error(np.column_stack([gravity[:, 0], np.full(60, 0.5)]), bias)
    with pytest.raises(ValueError, match=r"must both be \(n, 2\)"):
        identify_model_error(gravity, bias[:, :1])


def test_settings_name_every_problem():
    problems = AdmittanceSettings(inertia=0.0, damping=-1.0, torque_cutoff=150.0, gravity_share_fe=20.0).validate(H)
    assert any(p.startswith("inertia must be in (0, 10]") for p in problems)
    assert any(p.startswith("damping must be in [0, 100]") for p in problems)
    assert any(p.startswith("torque_cutoff must be in (0, 100)") for p in problems)
    assert any(p.startswith("gravity_share_fe must be in [-1, 10]") for p in problems)
    with pytest.raises(SettingsError, match="admittance settings"):
        IntentAdmittance(AdmittanceSettings(inertia=-1.0), H)
    # the estimator's fields carry the same checks under their own names
    problems = EstimatorSettings(intent_reference="follow", intent_inertia=0.0).validate()
    assert any("intent_reference must be one of 'voluntary', 'admittance'" in p for p in problems)
    assert any(p.startswith("intent_inertia must be in (0, 10]") for p in problems)
    assert admittance_settings(EstimatorSettings(intent_damping=0.3)) == AdmittanceSettings(damping=0.3)


# --- the closed loop on a linear wrist ------------------------------------------------------
# the estimator tests' linear wrist (two decoupled inertias on springs, with damping)
INERTIA, STIFFNESS, DAMPING = 2e-3, 0.5, 0.1
KP, KD = 0.1, 0.1                      # the user's weak PD (thesis eq. 3.28)
INNER = (2 * math.pi * 15.0) ** 2, 2 * 0.9 * 2 * math.pi * 15.0   # a stiff 15 Hz tracking loop (1/s^2, 1/s)


# the measured user-intent scenarios' estimator, readings exact and on time
ESTIMATOR = dict(INTENT_ESTIMATOR, gyro_latency=0.0)


def _command(x_est, bias, ref):
    """The inner loop: computed torque on the linear wrist with the bias compensated."""
    q, dq = x_est[:2], x_est[2:]
    return INERTIA * (INNER[0] * (ref[:2] - q) + INNER[1] * (ref[2:] - dq)) + STIFFNESS * q + DAMPING * dq - bias


def _simulate(inertia, steps, x0):
    """The code's objects in the closed loop from the plant state ``x0`` (readings exact):
    per step the whole loop's state, laid out as ``_closed_loop_matrix``'s."""
    est = WristStateEstimator(EstimatorSettings(**ESTIMATOR, intent_inertia=inertia), model=LinearWrist())
    est.filter.P = _steady_prior(est)      # the gain constant from the start, as the assembly's
    plant = signal.cont2discrete((LinearWrist().A, LinearWrist().B, np.eye(4), np.zeros((4, 2))), H)
    Phi_p, Gamma_p = plant[0], plant[1]
    x, u, user = np.asarray(x0, dtype=float), np.zeros(2), np.zeros(2)
    out = []
    for k in range(steps):
        if k:
            x = Phi_p @ x + Gamma_p @ (u + user)
        e = est.make_step(k * H, x[:2], x[2:], u)
        ref = np.concatenate([e.intent.q, e.intent.dq])
        u = _command(e.x, e.tau_bias, ref)
        user = -KP * x[:2] - KD * x[2:]            # towards the intent 0
        adm = est.intent
        # without stiffness the admittance's origin only shifts its angle: keep it absolute
        position = np.vstack([adm.origin + adm.state[0], adm.state[1]])
        out.append(np.concatenate([x, est.filter.z, position.T.ravel(), adm._lowpass_state.T.ravel(),
                                   adm.tau_user, u, user]))
    return np.array(out)


def _steady_prior(est):
    """The a-priori covariance the filter converges to (scipy's Riccati solution)."""
    Phi, _ = est.transition(np.zeros(2))
    return solve_discrete_are(Phi.T, est.H.T, est.Q, est.R)


def _closed_loop_matrix(inertia):
    """The same loop assembled here: plant (exact ZOH), the estimator's steady-state Kalman
    gain (scipy's Riccati solution on the estimator's own transition), the admittance
    (scipy's ZOH of 1 / (M s^2 + D s)) behind scipy's Butterworth, the inner loop and the user."""
    settings = EstimatorSettings(**ESTIMATOR, intent_inertia=inertia)
    est = WristStateEstimator(settings, model=LinearWrist())
    Phi, offset0 = est.transition(np.zeros(2))
    n = est.n
    Gu = np.column_stack([est.transition(np.eye(2)[j])[1] - offset0 for j in range(2)])   # offset per unit command
    P = _steady_prior(est)
    K = P @ est.H.T @ np.linalg.inv(est.H @ P @ est.H.T + est.R)
    A_p, B_p = LinearWrist().A, LinearWrist().B
    Phi_p, Gamma_p = signal.cont2discrete((A_p, B_p, np.eye(4), np.zeros((4, 2))), H)[:2]
    adm = signal.cont2discrete((np.array([[0.0, 1.0], [0.0, -settings.intent_damping / inertia]]),
                                np.array([[0.0], [1.0 / inertia]]), np.eye(2), np.zeros((2, 1))), H)
    Ad, Bd = adm[0], adm[1].ravel()
    fb, fa = signal.butter(2, settings.intent_torque_cutoff, fs=1.0 / H)
    # state X = [x (4) | z (n) | admittance [pos, vel] per axis (4) | filter DF-II states (4) | filtered torque (2) | u (2) | user (2)]
    sizes = dict(x=4, z=n, adm=4, w=4, tf=2, u=2, user=2)
    idx, start = {}, 0
    for name, size in sizes.items():
        idx[name] = slice(start, start + size)
        start += size
    N = start
    M = np.zeros((N, N))
    # plant
    X = np.zeros((4, N))
    X[:, idx["x"]] = Phi_p
    X[:, idx["u"]] = Gamma_p
    X[:, idx["user"]] = Gamma_p
    M[idx["x"]] = X
    # estimator: predict with u, then correct with y = [q, dq] of the new x
    Z_pred = np.zeros((n, N))
    Z_pred[:, idx["z"]] = Phi
    Z_pred[:, idx["u"]] = Gu
    IKH = np.eye(n) - K @ est.H
    Z = IKH @ Z_pred + K @ X                     # y = x exactly (H picks q, dq; the gyroscope bias column is 0)
    M[idx["z"]] = Z
    bias = Z[4:6]                                # tau_bias = z[4:6]
    # admittance: moves under the filtered torque of the previous step, per axis [pos, vel]
    for axis in range(2):
        rows = [idx["adm"].start + 2 * axis, idx["adm"].start + 2 * axis + 1]
        M[rows, idx["adm"].start + 2 * axis:idx["adm"].start + 2 * axis + 2] = Ad
        M[rows, idx["tf"].start + axis] += Bd
    # the filter (transposed direct form II): out = b0 in + w0; w0' = b1 in - a1 out + w1; w1' = b2 in - a2 out
    for axis in range(2):
        w0, w1 = idx["w"].start + 2 * axis, idx["w"].start + 2 * axis + 1
        out_row = fb[0] * bias[axis]
        out_row = out_row.copy()
        out_row[w0] += 1.0
        M[idx["tf"].start + axis] = out_row
        M[w0] = fb[1] * bias[axis] - fa[1] * out_row
        M[w0, w1] += 1.0
        M[w1] = fb[2] * bias[axis] - fa[2] * out_row
    # inner loop from the new estimate and the new admittance state
    ref = np.zeros((4, N))
    for axis in range(2):
        ref[axis] = M[idx["adm"].start + 2 * axis]
        ref[2 + axis] = M[idx["adm"].start + 2 * axis + 1]
    q, dq = Z[:2], Z[2:4]
    M[idx["u"]] = INERTIA * (INNER[0] * (ref[:2] - q) + INNER[1] * (ref[2:] - dq)) + STIFFNESS * q + DAMPING * dq - bias
    M[idx["user"]] = -KP * X[:2] - KD * X[2:]
    return M, idx


@pytest.mark.parametrize("inertia, stable", [(AdmittanceSettings().inertia, True), (0.002, False)])
def test_closed_loop_on_a_linear_wrist(inertia, stable):
    M, idx = _closed_loop_matrix(inertia)
    radius = np.abs(np.linalg.eigvals(M)).max()
    x0 = np.array([0.05, -0.03, 0.0, 0.0])
    run = _simulate(inertia, 1401, x0)
    # the assembly predicts the code's own loop: from the code's state at step 1000 the
    # matrix gives the next 400 steps
    predicted, state = [], run[1000]
    for _ in range(400):
        state = M @ state
        predicted.append(state)
    for block in idx.values():   # relative to each part's size
        assert_allclose(np.array(predicted)[:, block], run[1001:, block], rtol=0,
                        atol=1e-7 * np.abs(run[1001:, block]).max())
    angles = np.abs(run[:, idx["x"]][:, :2])
    if stable:
        assert radius < 1.0 - 1e-4, radius           # decays
        assert angles[-100:].max() < 2e-2 * np.abs(x0).max()
    else:
        assert radius > 1.0, radius                  # grows: the estimate's lag against kd / inertia
        assert angles[-100:].max() > 10 * np.abs(x0).max()


def test_the_estimators_gravity_torque_is_the_nominal_models():
    # a second formulation: the model's own gravity torque (the tabulated terms' solve),
    # against the estimator's from the linearised acceleration at rest
    est = WristStateEstimator(EstimatorSettings(intent_reference="admittance", intent_gravity_share_fe=0.3))
    for q in ([0.0, 0.0], [0.2, -0.4], [-0.3, 0.6]):
        assert_allclose(est.gravity_torque(q), est.model.gravity_torque(q), rtol=1e-9, atol=1e-12)
    assert np.abs(est.gravity_torque([0.0, 0.6])).max() > 0.05     # the hand's weight, N*m


def test_the_calibration_study_fits_the_map_the_bias_carries(tmp_path):
    # a passive calibration run's records with a known model error on the nominal (cad)
    # model's gravity torque: the study's fit returns it as the estimator's overrides
    from orchestrator.recorder import RunData
    from tremorsim.measured_studies import intent_model_error

    est = WristStateEstimator(EstimatorSettings(nominal_preset="cad"))
    t = np.arange(0.0, 6.0, H)
    q = np.column_stack([0.1 * np.sin(2 * math.pi * 0.3 * t), 0.4 * np.sin(2 * math.pi * 0.2 * t + 0.5)])
    offset, share = np.array([0.004, -0.006]), np.array([-0.35, 0.6])
    bias = offset + share * np.array([est.gravity_torque(p) for p in q])
    run = RunData(tmp_path, {"time": t, "estimator.q_est_rud": q[:, 0], "estimator.q_est_fe": q[:, 1],
                             "estimator.tau_bias_est_rud": bias[:, 0], "estimator.tau_bias_est_fe": bias[:, 1]},
                  {}, True)
    fitted = intent_model_error(run, {"nominal_preset": "cad"})
    assert fitted["estimator.intent_offset_rud"] == pytest.approx(offset[0], abs=2e-6)
    assert fitted["estimator.intent_offset_fe"] == pytest.approx(offset[1], abs=2e-6)
    assert fitted["estimator.intent_gravity_share_rud"] == pytest.approx(share[0], abs=2e-4)
    assert fitted["estimator.intent_gravity_share_fe"] == pytest.approx(share[1], abs=2e-4)
