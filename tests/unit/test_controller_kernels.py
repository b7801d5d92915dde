"""The compiled kernels (controller_fmu/mpc_kernels.c) against their numpy references: the
tabulated models' dynamics and Jacobians, the DAQP backend's condensing (LAPACK Cholesky and
the explicit Toeplitz products there, forward and backward recursions here) and the plans it
leads to; the choice of implementation and its errors. The compiled DAQP path is also the
default that test_controller_daqp.py compares with the sparse PIQP path."""
import warnings

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, MpcCore
from controller_fmu import kernels
from controller_fmu.controller import stage_tremor
from controller_fmu.nominal_model import nominal_model_from_settings
from tests.unit.test_controller_mpc import recorded_instances

TERMS_RTOL = 1e-10   # measured: 6e-13 (the same Chebyshev sums in another order)
LAG = {"actuator_model": "lag", "actuator_bandwidth": 20.0, "actuator_dead_time": 0.002}
LAG_TORQUE = np.array([0.4, -0.3])   # the lag's torque now (N*m), for the cases with LAG
PLAN_ATOL = 1e-9     # N*m, rad: measured 9e-12 on the recorded instances


def random_states(count, seed=0):
    rng = np.random.default_rng(seed)
    # beyond the tables' boxes too (clamped in both forms)
    x = rng.uniform([-1.3, -1.8, -20.0, -20.0], [0.9, 1.8, 20.0, 20.0], (count, 4))
    return x, rng.uniform(-10.0, 10.0, (count, 2)), rng.uniform(-2.0, 2.0, (count, 2))


@pytest.mark.parametrize("overrides", [{}, {"with_exoskeleton": True}], ids=["split", "tawe"])
def test_compiled_tabulated_terms_equal_the_numpy_model(overrides):
    model = nominal_model_from_settings(ControllerSettings(kernels="c", **overrides))
    assert model._compiled is not None
    for x, u, tau in zip(*random_states(300)):
        for jacobians in (True, False):
            compiled = model._evaluate(x, u, tau, jacobians)
            reference = model._evaluate_numpy(x, u, tau, jacobians)
            assert compiled.shape == reference.shape
            assert_allclose(compiled, reference, rtol=TERMS_RTOL, atol=TERMS_RTOL * np.abs(reference).max())
        table = model.table.derivatives(float(x[0]), float(x[1]))[0, 0]   # the terms alone (PD's gravity)
        assert_allclose(np.concatenate([np.ravel(t) for t in model.terms(x[:2])]),
                        np.concatenate([np.ravel(table[e]) for e in ([[0, 1], [1, 2]], slice(3, 5), [[5, 6], [6, 7]],
                                                                      [[8, 9], [10, 11]], [[12, 13], [14, 15]])]),
                        rtol=TERMS_RTOL, atol=TERMS_RTOL * np.abs(table).max())


def _condensed(settings, data, i):
    """The least-distance form and the plan of recorded instance i on one controller."""
    controller = MpcCore(settings)
    controller.command.last = data["u_last"][i].copy()
    controller.actuator_torque = LAG_TORQUE.copy()
    step = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
    qp = controller.qp
    linear, lower, upper = qp._linear_form()
    return step.plan, qp._rows.copy(), linear.copy(), lower.copy(), upper.copy()


@pytest.mark.parametrize("overrides", [
    {}, {"rate_weight_rud": 5.0, "rate_weight_fe": 3.0}, {"tremor_model": "bmflc_naive", "bmflc_components": 4},
    {"horizon": 7, "nominal_wrist_kinematics": "serial"}, LAG,
    {**LAG, "tremor_model": "bmflc_naive", "bmflc_components": 4, "rate_weight_fe": 3.0}],
    ids=["default", "input_rate", "bmflc", "short_serial", "lag", "lag_bmflc_rate"])
def test_compiled_condensing_equals_the_numpy_condensing(overrides):
    data, scenario_overrides = recorded_instances()
    horizon = overrides.get("horizon", 20)
    for i in (3, 100, 150, 219):  # tracking, range of motion, torque limits, fast with tremor
        data_i = {key: data[key] for key in ("u_last", "x0")}
        data_i["reference"], data_i["tremor"] = data["reference"][:, :horizon], data["tremor"][:, :horizon]
        base = {**scenario_overrides[data["scenario"][i]], **overrides, "time_budget": 10.0}
        compiled = _condensed(ControllerSettings(kernels="c", **base), data_i, i)
        reference = _condensed(ControllerSettings(kernels="numpy", **base), data_i, i)
        for got, want in zip(compiled[1:], reference[1:]):   # rows, linear cost, bounds
            assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        assert_plans_equal(compiled[0], reference[0])


def assert_plans_equal(got, want):
    """The same status and plan (inputs, states, slacks, amplitudes) within PLAN_ATOL."""
    assert got.status is want.status
    for name in ("u", "x", "slack", "phi"):
        if getattr(want, name) is None:
            assert getattr(got, name) is None
        else:
            assert_allclose(getattr(got, name), getattr(want, name), rtol=0, atol=PLAN_ATOL)


def test_compiled_plan_states_are_a_rollout_of_the_linear_model():
    """An independent check of the compiled recursions: the plan's states against
    x+ = A x + B u + e stepped in numpy."""
    data, scenario_overrides = recorded_instances()
    i = 219
    controller = MpcCore(ControllerSettings(kernels="c", time_budget=10.0, **scenario_overrides[data["scenario"][i]]))
    controller.command.last = data["u_last"][i].copy()
    step = controller.make_step(0.0, data["x0"][i], data["reference"][i], data["tremor"][i])
    s = controller.settings
    lin = controller.model.discretize(data["x0"][i], data["u_last"][i], s.sample_time, s.discretisation)
    affine = lin.K + stage_tremor(data["tremor"][i], s.tremor_hold) @ lin.E.T
    x, rollout = data["x0"][i], []
    for k in range(s.horizon):
        x = lin.A @ x + lin.B @ step.plan.u[k] + affine[k]
        rollout.append(x)
    assert_allclose(step.plan.x, rollout, rtol=0, atol=1e-10)


FUSED_CASES = [{}, {"tremor_hold": "first_order"}, {"rate_weight_rud": 5.0, "rate_weight_fe": 3.0},
               {"tremor_model": "bmflc_naive", "bmflc_components": 4}, {"with_exoskeleton": True},
               {"disturbance_compensation": True}, {"horizon": 1}, LAG, {**LAG, "with_exoskeleton": True},
               {**LAG, "horizon": 1}]


@pytest.mark.parametrize("overrides", FUSED_CASES,
                         ids=["default", "first_order", "input_rate", "bmflc", "tawe", "bias", "horizon_1", "lag",
                              "lag_tawe", "lag_horizon_1"])
def test_fused_step_equals_the_step_in_separate_parts(overrides):
    """One compiled call (linearisation, Euler, stage tremor, condensing) against
    ``discretize``, ``stage_tremor`` and ``condense`` called one after the other."""
    data, scenario_overrides = recorded_instances()
    horizon = overrides.get("horizon", 20)
    for i in (3, 100, 150, 219):
        base = {**scenario_overrides[data["scenario"][i]], "nominal_wrist_kinematics": "split",
                **overrides, "time_budget": 10.0}
        fused, separate = MpcCore(ControllerSettings(**base)), MpcCore(ControllerSettings(**base), fuse_step=False)
        assert fused.fused and not separate.fused
        steps = []
        for core in (fused, separate):
            core.command.last = data["u_last"][i].copy()
            core.actuator_torque = LAG_TORQUE.copy()
            steps.append(core.make_step(0.0, data["x0"][i], data["reference"][i][:horizon],
                                        data["tremor"][i][:horizon], bias=[0.03, -0.05]))
        assert_plans_equal(steps[0].plan, steps[1].plan)
        assert_allclose(steps[0].u, steps[1].u, rtol=0, atol=PLAN_ATOL)


@pytest.mark.parametrize("overrides", [{"nominal_wrist_kinematics": "serial"}, {"discretisation": "zoh"},
                                       {"kernels": "numpy"}, {"solver": "piqp"}],
                         ids=["serial", "zoh", "numpy", "piqp"])
def test_steps_the_compiled_call_does_not_cover_run_in_parts(overrides):
    assert not MpcCore(ControllerSettings(**overrides)).fused


def test_fused_step_refuses_and_holds_as_the_separate_step():
    """Bad inputs give the separate step's errors in its order: the previews first, then the
    state (held), then the disturbance estimate."""
    data, _ = recorded_instances()
    x0, reference, tremor = data["x0"][3], data["reference"][3], data["tremor"][3]
    nan_reference = reference.copy()
    nan_reference[4, 1] = np.nan
    far = x0 + [0.0, 0.0, 500.0, 0.0]    # a rate no wrist reaches: a sensor fault
    cases = [((x0, nan_reference, tremor, None), "previews must be finite"),
             ((x0, reference[:5], tremor, None), "must have shape"),
             ((np.array([np.nan, 0.0, 0.0, 0.0]), nan_reference, tremor, None), "previews must be finite"),
             ((far, reference, tremor, None), "hold"),
             ((np.array([0.1, np.nan, 0.0, 0.0]), reference, tremor, None), "hold"),
             ((x0[:3], reference, tremor, None), "hold"),
             ((x0, reference, tremor, [np.inf, 0.0]), "disturbance estimate"),
             ((x0, reference, tremor, [0.0, 0.0, 0.0]), "disturbance estimate"),
             ((far, reference, tremor, [np.nan, 0.0]), "hold")]
    for fuse in (True, False):
        core = MpcCore(ControllerSettings(disturbance_compensation=True), fuse_step=fuse)
        assert core.fused is fuse
        core.command.last = np.array([0.2, -0.1])
        for args, expected in cases:
            if expected == "hold":
                step = core.make_step(0.0, *args)
                assert step.status.name == "INVALID_STATE" and step.fallback_active
                assert_allclose(step.u, [0.2, -0.1], rtol=0, atol=0)
            else:
                with pytest.raises(ValueError, match=expected):
                    core.make_step(0.0, *args)
        good = core.make_step(0.0, x0, reference, tremor, [0.0, 0.0])   # and it goes on
        assert good.status.name == "SOLVED"


def test_numpy_kernels_are_selectable_and_unknown_ones_refused():
    assert kernels.load("numpy") is None
    assert MpcCore(ControllerSettings(kernels="numpy")).qp._kernel is None
    problems = ControllerSettings(kernels="fortran").validate()
    assert any("kernels" in p and "fortran" in p for p in problems)
    with pytest.raises(ValueError, match="kernels must be one of"):
        kernels.load("fortran")


def test_without_a_compiler_c_is_an_error_and_auto_warns(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("TREMORCOSIM_CACHE", str(tmp_path / "cache"))
    kernels._build.cache_clear()
    try:
        with pytest.raises(kernels.KernelBuildError, match="no-such-compiler"):
            kernels.load("c")
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            assert kernels.load("auto") is None
        assert any("numpy kernels" in str(w.message) for w in caught)
        assert not list((tmp_path / "cache").glob("*.so"))   # no half-written library left
    finally:
        kernels._build.cache_clear()


def test_a_changed_source_builds_its_own_library(monkeypatch, tmp_path):
    """The cache key is the source's hash: an edited source is compiled, not the old build loaded."""
    source = tmp_path / "mpc_kernels.c"
    source.write_text(kernels.SOURCE.read_text())
    monkeypatch.setattr(kernels, "SOURCE", source)
    monkeypatch.setenv("TREMORCOSIM_CACHE", str(tmp_path / "cache"))
    kernels._build.cache_clear()
    try:
        kernels.load("c")
        source.write_text(kernels.SOURCE.read_text() + "\n/* edited */\n")
        kernels._build.cache_clear()
        kernels.load("c")
        assert len(list((tmp_path / "cache").glob("mpc_kernels-*.so"))) == 2
    finally:
        kernels._build.cache_clear()


def test_a_deep_copy_of_a_core_shares_the_compiled_model():
    """Cores with no undo of their own are deep-copied at every input change (the FMU facade's
    redo_safely): the immutable tabulated model is shared, not copied."""
    import copy

    model = nominal_model_from_settings(ControllerSettings(kernels="c"))
    holder = copy.deepcopy({"model": model, "state": np.zeros(4)})
    assert holder["model"] is model
    x, u, tau = (a[0] for a in random_states(1))
    assert_allclose(holder["model"].dynamics(x, u, tau), model._evaluate_numpy(x, u, tau, False), rtol=1e-12)
