"""The DAQP backend (the QP condensed onto the inputs) against the sparse PIQP-direct path:
u0 on every recorded instance, the prediction, the soft-bound semantics, warm starts and
the failure statuses. The shared behaviour (LQR, soft bounds, fallbacks, BMFLC) is
parametrised over the backends in test_controller_mpc.py and test_controller_closed_loop.py."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, MpcCore, QpStatus
from controller_fmu.controller import stage_tremor
from tests.unit.test_controller_mpc import PATHS_U0_TOLERANCE, hold_reference, recorded_instances, replay

SLACK_TOLERANCE = 1e-6      # rad, rad/s: planned violations of the two paths
ACTIVE_SLACK = 1e-6         # a planned violation above this counts as one


@pytest.fixture(scope="module")
def both_replays():
    data, overrides = recorded_instances()
    return data, replay(data, overrides, "piqp"), replay(data, overrides, "daqp")


def test_daqp_and_piqp_direct_agree_on_every_recorded_instance(both_replays):
    data, (u0_piqp, _), (u0_daqp, plans) = both_replays
    assert len(u0_daqp) == len(data["x0"]) >= 200
    # measured: 4.3e-6 N*m at most (the tremor_fast scenario), PIQP's own accuracy
    assert_allclose(u0_daqp, u0_piqp, rtol=0, atol=PATHS_U0_TOLERANCE)


@pytest.mark.regression
def test_daqp_reproduces_the_recorded_piqp_solutions(both_replays):
    data, _, (u0_daqp, _) = both_replays
    assert_allclose(u0_daqp, data["u0"], rtol=0, atol=PATHS_U0_TOLERANCE)


def test_planned_violations_only_where_the_sparse_path_has_them(both_replays):
    """The recorded instances include plans with state bounds active and violated (the
    range-of-motion and fast scenarios); DAQP's soft rows reproduce the sparse slacks."""
    _, (_, sparse), (_, condensed) = both_replays
    sparse_slack = np.array([plan.slack for plan in sparse])
    condensed_slack = np.array([plan.slack for plan in condensed])
    assert np.sum(sparse_slack.max(axis=(1, 2)) > ACTIVE_SLACK) >= 10
    assert np.array_equal(condensed_slack > ACTIVE_SLACK, sparse_slack > ACTIVE_SLACK)
    assert_allclose(condensed_slack, sparse_slack, rtol=0, atol=SLACK_TOLERANCE)


def test_plan_states_are_the_prediction_of_the_linear_model(both_replays):
    """The condensed X = G z + c against a plain rollout of x+ = A x + B u + e."""
    data, _, _ = both_replays
    controller = MpcCore(ControllerSettings(solver="daqp", time_budget=10.0))
    for i in (3, 100, 219):
        controller.command.last = data["u_last"][i].copy()
        step = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
        s = controller.settings
        lin = controller.model.discretize(data["x0"][i], data["u_last"][i], s.sample_time, s.discretisation)
        tremor = data["tremor"][i]
        affine = lin.K + stage_tremor(tremor, s.tremor_hold) @ lin.B.T
        x, rollout = data["x0"][i], []
        for k in range(s.horizon):
            x = lin.A @ x + lin.B @ step.plan.u[k] + affine[k]
            rollout.append(x)
        assert_allclose(step.plan.x, rollout, rtol=0, atol=1e-10)


@pytest.mark.parametrize("linear,quadratic", [(5.0, 50.0), (1.0, 1.0)])
def test_inexact_slack_penalties_give_the_sparse_paths_violations(linear, quadratic):
    """With a small l1 term the penalty is no longer exact and the plan leaves the bounds by
    an amount set by both weights: DAQP's soft-row weights must be the sparse path's
    ``rho s + sigma s^2`` exactly (measured: slacks equal to 7e-8 rad and 1e-8 rad)."""
    steps = {}
    for solver in ("piqp", "daqp"):
        controller = MpcCore(ControllerSettings(solver=solver, time_budget=10.0,
                                                      slack_penalty_linear=linear,
                                                      slack_penalty_quadratic=quadratic))
        steps[solver] = controller.make_step(0.0, [-0.6, 1.1, -2.0, 4.0], hold_reference(-1.2, 2.0))
        assert steps[solver].status is QpStatus.SOLVED
    sparse, condensed = steps["piqp"].plan, steps["daqp"].plan
    assert sparse.slack.max() > 1.0
    assert_allclose(condensed.slack, sparse.slack, rtol=0, atol=SLACK_TOLERANCE)
    assert_allclose(condensed.u, sparse.u, rtol=0, atol=PATHS_U0_TOLERANCE)


def test_warm_start_does_not_change_the_solution(both_replays):
    """Each step starts from the previous working set; a fresh model gives the same u0."""
    data, _, (u0_warm, _) = both_replays
    _, overrides = recorded_instances()
    for i in (10, 60, 120, 200):
        scenario = data["scenario"][i]
        fresh = MpcCore(ControllerSettings(solver="daqp", time_budget=10.0, **overrides[scenario]))
        fresh.command.last = data["u_last"][i].copy()
        step = fresh.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
        assert_allclose(step.u, u0_warm[i], rtol=0, atol=1e-9)


def test_iteration_limit_is_reported_and_falls_back():
    controller = MpcCore(ControllerSettings(solver="daqp", max_iterations=1, time_budget=10.0))
    step = controller.make_step(0.0, [-0.6, 1.1, -2.0, 4.0], hold_reference(-1.2, 2.0))
    assert step.status is QpStatus.MAX_ITERATIONS and step.fallback_active
    assert "the last command (no plan yet)" in step.warning
