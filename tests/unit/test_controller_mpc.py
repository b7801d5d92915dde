"""The MPC core: LQR equivalence, the two QP paths on recorded instances, soft state
bounds, fallbacks, clipping, NaN states, the tremor preview and the PD baseline."""
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, MpcCore, PdCore, QpStatus
from controller_fmu.qp import QpSolution

H, N = 0.005, 20
DATA = Path(__file__).resolve().parents[1] / "data" / "controller" / "qp_instances.npz"
LQR_TOLERANCE = 1e-6             # N*m, QP vs Riccati on the whole plan
PATHS_U0_TOLERANCE = 1e-5        # N*m, PIQP-direct vs cvxpy+PIQP
REGRESSION_U0_TOLERANCE = 1e-6   # N*m, PIQP-direct vs the recorded PIQP-direct u0
BOUND_TOLERANCE = 1e-7           # rad, rad/s: interior-point feasibility
WIDE = dict(tau_rud_min=-1e6, tau_rud_max=1e6, tau_fe_min=-1e6, tau_fe_max=1e6,
            q_rud_min=-1e6, q_rud_max=1e6, q_fe_min=-1e6, q_fe_max=1e6,
            dq_rud_min=-1e6, dq_rud_max=1e6, dq_fe_min=-1e6, dq_fe_max=1e6, time_budget=10.0)


def hold_reference(q_rud=0.0, q_fe=0.0):
    return np.tile([q_rud, q_fe, 0.0, 0.0], (N, 1))


@pytest.mark.parametrize("solver", ["piqp", "cvxpy", "daqp"])
def test_unconstrained_mpc_equals_finite_horizon_lqr(solver):
    settings = ControllerSettings(solver=solver, **WIDE)
    controller = MpcCore(settings)
    x0 = np.array([0.1, -0.3, 0.8, -1.2])
    u_last = np.array([0.3, -0.4])
    lin = controller.model.discretize(x0, u_last, H, "euler")
    tremor = 0.2 * np.sin(np.arange(N)[:, None] * [0.7, 1.3])
    affine = lin.K + tremor @ lin.B.T
    reference = np.column_stack([0.2 * np.sin(0.1 * np.arange(1, N + 1)), np.linspace(-0.2, 0.4, N),
                                 np.full(N, 0.5), np.full(N, -0.5)])
    solution = controller.qp.solve(lin.A, lin.B, x0, affine, reference)
    assert solution.status is QpStatus.SOLVED
    Q, P, R = (np.diag(w) for w in (settings.state_weights, settings.terminal_weights,
                                    settings.input_weights))
    expected = lqr_plan(lin.A, lin.B, affine, x0, reference, Q, P, R)
    assert_allclose(solution.u, expected, rtol=0, atol=LQR_TOLERANCE)
    assert solution.slack.max() < 1e-9


def lqr_plan(A, B, affine, x0, reference, Q, P, R):
    """Finite-horizon LQ tracking with affine dynamics x+ = A x + B u + e_k, by backward
    recursion of V_k(x) = x'S_k x - 2 s_k'x + const (independent of any QP solver)."""
    S, s = P.copy(), P @ reference[-1]
    gains = [None] * N
    for k in range(N - 1, -1, -1):
        G = R + B.T @ S @ B
        L = np.linalg.solve(G, B.T @ S @ A)
        l = np.linalg.solve(G, B.T @ (S @ affine[k] - s))
        gains[k] = (L, l)
        A_cl, c = A - B @ L, affine[k] - B @ l
        Q_k, r_k = (Q, reference[k - 1]) if k >= 1 else (np.zeros_like(Q), np.zeros(4))
        S, s = (Q_k + L.T @ R @ L + A_cl.T @ S @ A_cl,
                Q_k @ r_k + A_cl.T @ (s - S @ c) - L.T @ R @ l)
    x, plan = x0, []
    for k in range(N):
        L, l = gains[k]
        u = -L @ x - l
        plan.append(u)
        x = A @ x + B @ u + affine[k]
    return np.array(plan)


# --- the two QP paths on the recorded instances ------------------------------------------
def recorded_instances():
    data = np.load(DATA)
    return data, [json.loads(str(text)) for text in data["scenario_settings"]]


def replay(data, overrides, solver):
    """u0 and plan of every recorded instance, one controller per scenario."""
    controllers = {}
    u0, plans = [], []
    for i, scenario in enumerate(data["scenario"]):
        if scenario not in controllers:
            controllers[scenario] = MpcCore(ControllerSettings(
                solver=solver, time_budget=10.0, **overrides[scenario]))
        controller = controllers[scenario]
        controller.command.last = data["u_last"][i].copy()  # the linearisation input
        step = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
        assert step.status is QpStatus.SOLVED
        u0.append(step.u)
        plans.append(step.plan)
    return np.array(u0), plans


@pytest.fixture(scope="module")
def piqp_replay():
    data, overrides = recorded_instances()
    return data, overrides, replay(data, overrides, "piqp")


def test_recorded_instances_cover_active_state_and_torque_bounds(piqp_replay):
    data, overrides, (_, plans) = piqp_replay
    assert len(data["x0"]) >= 200
    state_active = torque_active = 0
    for scenario, plan in zip(data["scenario"], plans):
        settings = ControllerSettings(**overrides[scenario])
        lower, upper = settings.state_bounds
        t_lower, t_upper = settings.torque_bounds
        state_active += bool(np.any(np.abs(plan.x - lower) < 1e-6) or np.any(np.abs(plan.x - upper) < 1e-6)
                             or plan.slack.max() > 1e-6)
        torque_active += bool(np.any(np.abs(plan.u - t_lower) < 1e-6) or np.any(np.abs(plan.u - t_upper) < 1e-6))
    assert state_active >= 40 and torque_active >= 20, (state_active, torque_active)


@pytest.mark.regression
def test_piqp_direct_reproduces_the_recorded_solutions(piqp_replay):
    data, _, (u0, _) = piqp_replay
    assert_allclose(u0, data["u0"], rtol=0, atol=REGRESSION_U0_TOLERANCE)


def test_piqp_direct_and_cvxpy_paths_agree_on_every_recorded_instance(piqp_replay):
    data, overrides, (u0_piqp, _) = piqp_replay
    u0_cvxpy, _ = replay(data, overrides, "cvxpy")
    assert_allclose(u0_cvxpy, u0_piqp, rtol=0, atol=PATHS_U0_TOLERANCE)


@pytest.mark.parametrize("cvxpy_solver,tolerance", [("CLARABEL", 1e-5), ("OSQP", 1e-2)])
def test_other_cvxpy_solvers_agree_on_sampled_instances(piqp_replay, cvxpy_solver, tolerance):
    data, overrides, (u0_piqp, _) = piqp_replay
    picks = np.arange(0, len(data["x0"]), 11)
    controllers = {}
    for i in picks:
        scenario = data["scenario"][i]
        if scenario not in controllers:
            controllers[scenario] = MpcCore(ControllerSettings(
                solver="cvxpy", cvxpy_solver=cvxpy_solver, time_budget=10.0, **overrides[scenario]))
        controller = controllers[scenario]
        controller.command.last = data["u_last"][i].copy()
        step = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
        assert step.status is QpStatus.SOLVED
        assert_allclose(step.u, u0_piqp[i], rtol=0, atol=tolerance)


# --- soft state bounds ---------------------------------------------------------------------
@pytest.mark.parametrize("solver", ["piqp", "cvxpy", "daqp"])
def test_reference_beyond_the_range_of_motion_keeps_the_plan_inside_up_to_the_slack(solver):
    settings = ControllerSettings(solver=solver, time_budget=10.0)
    lower, upper = settings.state_bounds
    controller = MpcCore(settings)
    # start near full extension, moving out, and ask for 2 rad of extension and ulnar 1.2 rad
    step = controller.make_step(0.0, [-0.6, 1.1, -2.0, 4.0], hold_reference(-1.2, 2.0))
    plan = step.plan
    assert step.status is QpStatus.SOLVED and not step.fallback_active
    assert np.all(plan.x <= upper + plan.slack + BOUND_TOLERANCE)
    assert np.all(plan.x >= lower - plan.slack - BOUND_TOLERANCE)
    assert_allclose(step.slack_max, plan.slack.max())
    # the hard-bounded problem is feasible here, so the exact penalty leaves no slack
    assert step.slack_max < 1e-6
    assert plan.x[:, 1].max() == pytest.approx(upper[1], abs=1e-6)   # it stops at the bound
    assert plan.x[:, 0].min() == pytest.approx(lower[0], abs=1e-6)


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_state_outside_the_bounds_still_gives_a_solution_with_reported_slack(solver):
    settings = ControllerSettings(solver=solver, time_budget=10.0)
    lower, upper = settings.state_bounds
    controller = MpcCore(settings)
    step = controller.make_step(0.0, [0.0, 1.4, 0.0, 6.0], hold_reference(0.0, 1.4))  # past 1.31 rad, 3pi/2 rad/s
    plan = step.plan
    assert step.status is QpStatus.SOLVED
    assert step.slack_max > 0.05
    assert np.all(plan.x <= upper + plan.slack + BOUND_TOLERANCE)
    assert np.all(plan.x >= lower - plan.slack - BOUND_TOLERANCE)
    assert np.all(plan.u >= settings.torque_bounds[0] - 1e-9)
    assert np.all(plan.u <= settings.torque_bounds[1] + 1e-9)


# --- fallbacks, clipping and bad input ---------------------------------------------------
class ScriptedQp:
    """Replays the real QP but can fail, be late or return a wild plan on chosen calls."""

    def __init__(self, qp, script):
        self.qp, self.script, self.calls = qp, list(script), 0

    def solve(self, *args):
        return self._replay(self.qp.solve(*args))

    def solve_from_state(self, *args):   # the fused step's entry (MpcCore's fuse_step)
        return self._replay(self.qp.solve_from_state(*args))

    def _replay(self, solution):
        action = self.script[self.calls] if self.calls < len(self.script) else "ok"
        self.calls += 1
        if action == "fail":
            return QpSolution(None, None, None, QpStatus.NUMERICAL, 7, solution.solve_time)
        if action == "late":
            return replace(solution, solve_time=1.0)
        if action == "wild":
            return replace(solution, u=np.tile([100.0, -100.0], (N, 1)))
        if action == "nan":
            return replace(solution, u=np.full((N, 2), np.nan))
        return solution


def test_failed_and_late_solves_apply_the_shifted_previous_plan():
    controller = MpcCore(ControllerSettings(time_budget=0.5))
    controller.qp = ScriptedQp(controller.qp, ["ok", "fail", "late", "ok"])
    x, reference = np.array([0.0, 0.2, 0.0, 0.0]), hold_reference(0.1, -0.3)
    first = controller.make_step(0.0, x, reference)
    assert first.status is QpStatus.SOLVED and not first.fallback_active
    plan = first.plan.u
    failed = controller.make_step(0.0, x, reference)
    assert failed.status is QpStatus.NUMERICAL and failed.fallback_active and failed.iterations == 7
    assert_allclose(failed.u, plan[1])
    assert "applying the previous plan shifted by 1 sample(s)" in failed.warning
    late = controller.make_step(0.0, x, reference)
    assert late.status is QpStatus.TIME_BUDGET and late.fallback_active
    assert_allclose(late.u, plan[2])
    recovered = controller.make_step(0.0, x, reference)
    assert recovered.status is QpStatus.SOLVED and not recovered.fallback_active
    assert recovered.warning == ""


def test_failure_before_any_plan_holds_the_last_command():
    controller = MpcCore(ControllerSettings())
    controller.qp = ScriptedQp(controller.qp, ["fail"])
    step = controller.make_step(0.0, np.zeros(4), hold_reference())
    assert step.fallback_active and "the last command (no plan yet)" in step.warning
    assert_allclose(step.u, [0.0, 0.0])


def test_command_is_clipped_to_the_torque_limits():
    settings = ControllerSettings(time_budget=10.0)
    controller = MpcCore(settings)
    controller.qp = ScriptedQp(controller.qp, ["wild"])
    step = controller.make_step(0.0, np.zeros(4), hold_reference())
    assert step.u.tolist() == [settings.tau_rud_max, settings.tau_fe_min]


@pytest.mark.parametrize("controller_class,mode", [(MpcCore, "mpc"), (PdCore, "pd")])
def test_nan_state_holds_the_last_safe_command(controller_class, mode):
    controller = controller_class(ControllerSettings(mode=mode, time_budget=10.0))
    good = controller.make_step(0.0, [0.05, -0.1, 0.0, 0.0], hold_reference(0.1, 0.2))
    bad = controller.make_step(0.0, [np.nan, -0.1, 0.0, 0.0], hold_reference(0.1, 0.2))
    assert bad.status is QpStatus.INVALID_STATE and bad.fallback_active
    assert_allclose(bad.u, good.u)
    assert "t=0 s: state" in bad.warning and "is non-finite" in bad.warning
    assert "holding the last command" in bad.warning
    again = controller.make_step(0.0, [0.05, -0.1, 0.0, 0.0], hold_reference(0.1, 0.2))
    assert not again.fallback_active


def test_a_non_finite_plan_is_a_numerical_failure_and_the_qp_is_set_up_afresh():
    controller = MpcCore(ControllerSettings(time_budget=10.0))
    scripted = ScriptedQp(controller.qp, ["ok", "nan"])
    controller.qp = scripted
    x, reference = np.array([0.0, 0.2, 0.0, 0.0]), hold_reference(0.1, -0.3)
    plan = controller.make_step(0.0, x, reference).plan.u
    bad = controller.make_step(0.0, x, reference)
    assert bad.status is QpStatus.NUMERICAL and bad.fallback_active
    assert_allclose(bad.u, plan[1])
    assert controller.qp is not scripted  # a fresh QP: no warm start from the bad data
    again = controller.make_step(0.0, x, reference)
    assert again.status is QpStatus.SOLVED and np.isfinite(again.u).all()


# the thesis's range of motion (RUD -0.79..0.44, FE -1.31..1.31 rad) and rate bound (3 pi / 2
# rad/s) widened by 0.5 rad and scaled by 4: just outside, the sample is a fault
@pytest.mark.parametrize("state", [[4.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1e20, 0.0], [0.0, 0.0, 0.0, -101.0],
                                   [0.0, 1.82, 0.0, 0.0], [-1.30, 0.0, 0.0, 0.0], [0.0, 0.0, 6 * np.pi + 0.01, 0.0]])
def test_a_state_no_wrist_can_be_in_is_held_like_a_non_finite_one(state):
    controller = MpcCore(ControllerSettings(time_budget=10.0))
    good = controller.make_step(0.0, [0.05, -0.1, 0.0, 0.0], hold_reference(0.1, 0.2))
    bad = controller.make_step(0.005, state, hold_reference(0.1, 0.2))
    assert bad.status is QpStatus.INVALID_STATE and bad.fallback_active and bad.iterations == 0
    assert_allclose(bad.u, good.u)


@pytest.mark.parametrize("solver", ["daqp", "piqp"])
def test_every_plausible_state_gets_a_solved_qp(solver):
    """The soft state bounds make the QP feasible; inside the plausible box (the range of
    motion + 0.5 rad, 4 x the rate bound) each solver also finishes within its iteration
    limit, from a warm start left by an unrelated state, against strong random tremor."""
    settings = ControllerSettings(solver=solver, time_budget=10.0)
    controller = MpcCore(settings)
    lower, upper = settings.plausible_state_box
    assert_allclose(lower, [-1.29, -1.81, -6 * np.pi, -6 * np.pi])
    assert_allclose(upper, [0.94, 1.81, 6 * np.pi, 6 * np.pi])
    rng = np.random.default_rng(7)
    for _ in range(40):
        x0 = rng.uniform(lower, upper)
        target = rng.uniform([settings.q_rud_min, settings.q_fe_min], [settings.q_rud_max, settings.q_fe_max])
        step = controller.make_step(0.0, x0, hold_reference(*target), rng.normal(0.0, 1.0, (settings.horizon, 2)))
        assert step.status is QpStatus.SOLVED, (x0, step.warning)
        assert step.iterations < settings.max_iterations


def test_non_finite_previews_are_rejected():
    controller = MpcCore(ControllerSettings())
    reference = hold_reference()
    reference[3, 1] = np.inf
    with pytest.raises(ValueError, match="reference and tremor previews must be finite"):
        controller.make_step(0.0, np.zeros(4), reference)
    with pytest.raises(ValueError, match=r"reference preview must have shape \(20, 4\)"):
        controller.make_step(0.0, np.zeros(4), reference[:5])


# --- tremor preview and PD baseline ------------------------------------------------------
def closed_loop_error(settings, tremor_known: bool, seconds=1.0):
    """Angle RMS (rad) after 0.2 s holding zero against a 4-5 Hz, 0.4 N*m tremor torque."""
    from plant_exudyn import WristPlantSimulator

    controller = MpcCore(settings)
    plant = WristPlantSimulator()

    def tremor(t):
        return 0.4 * np.column_stack([np.sin(2 * np.pi * 5.0 * t), np.cos(2 * np.pi * 4.0 * t)])

    x, errors = plant.state, []
    for k in range(int(seconds / H)):
        t = k * H
        preview = tremor(t + H * np.arange(1, N + 1)) if tremor_known else None
        step = controller.make_step(plant.time, x, hold_reference(), preview)
        x = plant.make_step(plant.time + H, step.u, tremor(np.array([t]))[0])
        errors.append(x[:2])
    return np.sqrt(np.mean(np.square(errors[int(0.2 / H):]), axis=0))


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_predicted_tremor_enters_as_a_known_disturbance(solver):
    settings = ControllerSettings(solver=solver, time_budget=10.0)
    unknown = closed_loop_error(settings, tremor_known=False)
    known = closed_loop_error(settings, tremor_known=True)
    # not better: the preview starts at t + h, so the first stage's tremor is 5 ms late
    # (about 10 deg of phase at 5 Hz); measured ratios 0.25 (RUD) and 0.12 (FE)
    assert np.all(known < 0.35 * unknown), (known, unknown)


def test_pd_law_with_gravity_feed_forward():
    settings = ControllerSettings(mode="pd", pd_kp_rud=2.0, pd_kp_fe=3.0, pd_kd_rud=0.5, pd_kd_fe=0.25)
    controller = PdCore(settings)
    x = np.array([0.1, -0.2, 0.3, -0.4])
    reference = hold_reference(0.2, 0.1)
    reference[0, 2:] = [1.0, -1.0]
    step = controller.make_step(0.0, x, reference)
    expected = (np.array([2.0 * 0.1 + 0.5 * 0.7, 3.0 * 0.3 + 0.25 * -0.6])
                - controller.model.gravity_torque(x[:2]))
    assert_allclose(step.u, expected, rtol=1e-12)
    assert step.status is QpStatus.NO_QP and step.iterations == 0


def test_pd_gravity_feed_forward_alone_holds_the_hand_still():
    from plant_exudyn import PlantSettings, WristPlantSimulator

    controller = PdCore(ControllerSettings(mode="pd", pd_kp_rud=0.0, pd_kp_fe=0.0,
                                                 pd_kd_rud=0.0, pd_kd_fe=0.0))
    plant = WristPlantSimulator(PlantSettings(q0_rud=0.2, q0_fe=-0.3))
    x = plant.state
    for _ in range(100):
        x = plant.make_step(plant.time + H, controller.make_step(plant.time, x, hold_reference()).u)
    assert_allclose(x, [0.2, -0.3, 0.0, 0.0], atol=1e-9)


# --- the naive BMFLC-in-MPC variant (thesis 3.2.4) ----------------------------------------
def test_bmflc_naive_paths_agree_and_use_the_amplitudes(piqp_replay):
    data, _, _ = piqp_replay
    controllers = {solver: MpcCore(ControllerSettings(solver=solver, tremor_model="bmflc_naive",
                                                            bmflc_components=6, time_budget=10.0))
                   for solver in ("piqp", "cvxpy", "daqp")}
    for i in np.flatnonzero(data["scenario"] != 2)[::20]:  # default-settings scenarios
        steps = {}
        for solver, controller in controllers.items():
            controller.command.last = data["u_last"][i].copy()
            steps[solver] = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
            assert steps[solver].status is QpStatus.SOLVED
        assert_allclose(steps["cvxpy"].u, steps["piqp"].u, rtol=0, atol=PATHS_U0_TOLERANCE)
        assert_allclose(steps["daqp"].u, steps["piqp"].u, rtol=0, atol=PATHS_U0_TOLERANCE)
        assert_allclose(steps["daqp"].plan.phi, steps["piqp"].plan.phi, rtol=0, atol=1e-4)
        assert steps["piqp"].plan.phi.shape == steps["daqp"].plan.phi.shape == (4 * 6,)
    assert np.abs(steps["piqp"].plan.phi).max() > 1e-4


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_bmflc_naive_with_a_huge_penalty_is_the_plain_mpc(solver):
    x0, reference = np.array([0.1, -0.2, 0.5, 1.0]), hold_reference(0.0, 0.3)
    plain = MpcCore(ControllerSettings(solver=solver, time_budget=10.0)).make_step(0.0, x0, reference)
    stiff = MpcCore(ControllerSettings(solver=solver, tremor_model="bmflc_naive", bmflc_reg=1e9,
                                             time_budget=10.0)).make_step(0.0, x0, reference)
    assert np.abs(stiff.plan.phi).max() < 1e-6
    assert_allclose(stiff.u, plain.u, rtol=0, atol=1e-5)


def test_bmflc_regressors_are_eq_3_18():
    settings = ControllerSettings(tremor_model="bmflc_naive", bmflc_components=3, bmflc_f_low=2.0,
                                  bmflc_f_high=4.0)
    J = settings.bmflc_regressors()
    assert J.shape == (N, 2, 12)
    k, t = 5, 5 * H
    omega = 2 * np.pi * np.array([2.0, 3.0, 4.0])
    assert_allclose(J[k, 0], np.concatenate([np.sin(omega * t), np.cos(omega * t), np.zeros(6)]))
    assert_allclose(J[k, 1], np.concatenate([np.zeros(6), np.sin(omega * t), np.cos(omega * t)]))
    assert ControllerSettings().bmflc_regressors() is None


@pytest.mark.parametrize("hold,offset", [("zero_order", 0.0), ("first_order", 0.5)])
def test_stage_tremor_is_the_torque_the_plant_applies_over_each_stage(hold, offset):
    """A ramp forecast tau(t + k h), k = 1..N: stage j carries tau(t + j h) with the tremor
    held (the value at t extrapolated), and tau(t + (j + 1/2) h), the ramp's mean over
    the stage, with it ramped (first-order hold)."""
    from controller_fmu.controller import stage_tremor

    slope, start = np.array([3.0, -2.0]), np.array([0.1, 0.4])       # N*m/s, N*m at t
    forecast = start + slope * H * np.arange(1, N + 1)[:, None]
    expected = start + slope * H * (np.arange(N)[:, None] + offset)
    assert_allclose(stage_tremor(forecast, hold), expected, rtol=0, atol=1e-14)


def test_tremor_hold_is_checked():
    problems = ControllerSettings(tremor_hold="linear").validate()
    assert any("tremor_hold" in p and "first_order" in p for p in problems)


RATE_WEIGHTS = dict(rate_weight_rud=5.0, rate_weight_fe=20.0)
# N*m: with R_d the cost is flatter along some plans; on one tremor_fast instance PIQP-direct
# stops 1.46e-4 N*m from DAQP and cvxpy (which agree to 2e-7) at a cost only 2.6e-8 relative
# higher, inside its relative tolerance (measured); everywhere else the paths agree to 2.1e-5
RATE_PATHS_U0_TOLERANCE = 3e-4


def test_the_input_rate_term_is_the_same_problem_on_every_path():
    """With R_d > 0 the sparse PIQP path, the condensed DAQP path and the cvxpy model
    (written apart, with the change u_k - u_{k-1} spelled out) agree on every recorded
    instance (u_{-1} = the recorded last command)."""
    data, overrides = recorded_instances()
    with_rate = [{**o, **RATE_WEIGHTS} for o in overrides]
    reference, _ = replay(data, with_rate, "cvxpy")
    for solver in ("piqp", "daqp"):
        u0, _ = replay(data, with_rate, solver)
        assert_allclose(u0, reference, rtol=0, atol=RATE_PATHS_U0_TOLERANCE, err_msg=solver)
    without, _ = replay(data, overrides, "piqp")
    assert np.abs(without - reference).max() > 10 * RATE_PATHS_U0_TOLERANCE   # the term does act


@pytest.mark.parametrize("solver", ["piqp", "daqp", "cvxpy"])
def test_a_heavy_input_rate_weight_keeps_the_last_command(solver):
    settings = ControllerSettings(solver=solver, rate_weight_rud=1e7, rate_weight_fe=1e7, **WIDE)
    controller = MpcCore(settings)
    controller.command.last = np.array([0.3, -0.4])
    step = controller.make_step(0.0, np.array([0.1, -0.3, 0.8, -1.2]), hold_reference(0.2, 0.1))
    changes = np.diff(np.vstack([[0.3, -0.4], step.plan.u]), axis=0)
    assert np.abs(changes).max() < 5e-4   # N*m per step (measured 3.0e-4; 15.5 without R_d)


def test_input_rate_weights_are_checked():
    problems = ControllerSettings(rate_weight_rud=-1.0, rate_weight_fe=float("nan")).validate()
    assert sum("rate_weight_" in p for p in problems) == 2
