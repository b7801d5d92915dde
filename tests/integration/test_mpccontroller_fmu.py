"""Integration tests: the built MPCController.fmu under FMPy."""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings, QpStatus, make_controller
from controller_fmu.mpccontroller_fmu import REFERENCE_INPUTS, STATE_INPUTS, TREMOR_INPUTS
from tests.fmu_harness import FMI2_ERROR, FMI2_WARNING, FmuHarness, rss_growth_over_cycles

H, N = 0.005, 20
REFERENCE_NAMES = [name for row in REFERENCE_INPUTS for name in row]
TREMOR_NAMES = [name for row in TREMOR_INPUTS for name in row]
DIAGNOSTICS = ("qp_status", "qp_iterations")


@pytest.fixture(scope="module")
def controller_fmu(project_fmu):
    return project_fmu("MPCController")


@pytest.fixture(scope="module")
def controller(controller_fmu):
    return FmuHarness(controller_fmu)


def preview(k):
    times = k * H + H * np.arange(1, N + 1)
    reference = np.column_stack([0.1 * np.sin(2 * times), 0.3 * np.sin(1.5 * times),
                                 0.2 * np.cos(2 * times), 0.45 * np.cos(1.5 * times)])
    tremor = 0.2 * np.column_stack([np.sin(30 * times), np.cos(25 * times)])
    return reference, tremor


def fmu_step(inst, k, x, outputs=("tau_exo_rud", "tau_exo_fe")):
    """FMI 2.0 order at t_k: set the inputs, get the command (computed from them; or the
    ``outputs`` named), step."""
    reference, tremor = preview(k)
    inst.slave.setReal([inst.vr[n] for n in (*STATE_INPUTS, *REFERENCE_NAMES, *TREMOR_NAMES)],
                       [*map(float, x), *reference.ravel(), *tremor.ravel()])
    u = np.array(inst.get(*outputs))
    inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
    return u


def integers(inst, *names):
    return inst.slave.getInteger([inst.vr[n] for n in names])


def boolean(inst, name):
    return bool(inst.slave.getBoolean([inst.vr[name]])[0])


def test_fmpy_validate_reports_no_problem(controller_fmu):
    assert validate_fmu(str(controller_fmu)) == []


def test_model_description_follows_the_contract(controller):
    variables = {v.name: v for v in controller.md.modelVariables}
    for name in ("q_rud", "ref_q_fe[20]"):
        assert variables[name].unit == "rad" and variables[name].causality == "input"
    for name in ("dq_fe", "ref_dq_rud[1]"):
        assert variables[name].unit == "rad/s"
    assert variables["pred_tremor_fe[7]"].unit == "N.m"
    assert variables["tau_exo_fe"].unit == "N.m" and variables["solve_time"].unit == "s"
    assert variables["qp_status"].type == "Integer" and variables["fallback_active"].type == "Boolean"
    assert variables["mode"].type == "String" and variables["horizon"].type == "Integer"
    assert variables["tau_fe_min"].start == "-12.0" and variables["tau_fe_max"].start == "7.0"
    inputs = [v for v in controller.md.modelVariables if v.causality == "input"]
    assert len(inputs) == 4 + 6 * N + 2    # state, previews, the disturbance estimate
    assert variables["tau_bias_est_rud"].unit == "N.m" and variables["tau_bias_est_fe"].start == "0.0"
    # every output depends directly on the inputs of the same step (no dependency list = all)
    names = [u.variable.name for u in controller.md.outputs]
    assert names == ["tau_exo_rud", "tau_exo_fe", "tau_exo_pred_rud", "tau_exo_pred_fe", "solve_time", "qp_status",
                     "qp_iterations", "slack_max", "fallback_active"]
    assert variables["tau_exo_pred_fe"].unit == "N.m"
    assert variables["actuator_model"].start == "ideal" and variables["actuator_bandwidth"].unit == "Hz"
    assert all(u.dependencies is None for u in controller.md.outputs)


@pytest.mark.parametrize("options", [{"mode": "mpc"}, {"mode": "pd"},
                                     {"mode": "mpc", "tremor_model": "bmflc_naive", "discretisation": "zoh"},
                                     {"mode": "mpc", "solver": "daqp"},
                                     {"mode": "mpc", "solver": "daqp", "tremor_model": "bmflc_naive"},
                                     {"mode": "mpc", "solver": "daqp", "actuator_model": "lag",
                                      "actuator_bandwidth": 20.0, "actuator_dead_time": 0.002}])
def test_fmu_reproduces_the_core(controller, options):
    """The command, and the joint torque the actuator model expects, step for step."""
    from plant_exudyn import WristPlantSimulator

    mode = options["mode"]
    inst = controller.initialized(f"replay-{mode}", time_budget=10.0, **options)
    core = make_controller(ControllerSettings(time_budget=10.0, **options))
    plant = WristPlantSimulator()
    x = plant.state
    for k in range(100):
        u_fmu, expected_fmu = np.split(fmu_step(inst, k, x, ("tau_exo_rud", "tau_exo_fe", "tau_exo_pred_rud",
                                                              "tau_exo_pred_fe")), 2)
        reference, tremor = preview(k)
        u_core = core.make_step(plant.time, x, reference, tremor).u
        assert_allclose(u_fmu, u_core, rtol=0, atol=1e-12)
        assert_allclose(expected_fmu, core.applied_torque, rtol=0, atol=1e-12)
        x = plant.make_step(plant.time + H, u_fmu)
    expected_status = QpStatus.SOLVED if mode == "mpc" else QpStatus.NO_QP
    assert integers(inst, "qp_status")[0] == expected_status
    assert not boolean(inst, "fallback_active")
    inst.slave.terminate()
    inst.slave.freeInstance()


def test_nan_state_holds_the_last_command_and_logs_a_warning(controller):
    inst = controller.initialized("nan-state", time_budget=10.0)
    x = np.array([0.05, -0.2, 0.0, 0.0])
    held = fmu_step(inst, 0, x)
    bad = fmu_step(inst, 1, [0.05, math.nan, 0.0, 0.0])  # no exception: the step succeeds
    assert_allclose(bad, held, rtol=0, atol=0)
    # read at t = 0.01 s with the NaN state still set: held again, warned again
    assert integers(inst, "qp_status")[0] == QpStatus.INVALID_STATE
    assert boolean(inst, "fallback_active")
    warnings = [m for status, m in inst.logs if status == FMI2_WARNING]
    assert [w.split(":")[0] for w in warnings] == ["t=0.005 s", "t=0.01 s"]
    assert "t=0.005 s: state [0.05, nan, 0.0, 0.0] (rad, rad/s) is non-finite" in warnings[0]
    fmu_step(inst, 2, x)  # and it recovers with the next finite state (the command of t = 0.01 s redone)
    assert integers(inst, "qp_status")[0] == QpStatus.SOLVED and not boolean(inst, "fallback_active")
    inst.slave.freeInstance()


@pytest.mark.parametrize("solver", ["daqp", "piqp"])
def test_an_absurd_state_sample_is_ridden_through_and_the_controller_recovers(controller, solver):
    """A finite but impossible sample (dq_rud = 1e20 rad/s) once left the DAQP controller
    returning NaN for ever, with qp_status 0 and fallback_active false."""
    inst = controller.initialized(f"absurd-{solver}", solver=solver, time_budget=10.0)
    x = np.array([0.05, -0.2, 0.0, 0.0])
    held = fmu_step(inst, 0, x)
    bad = fmu_step(inst, 1, [0.05, -0.2, 1e20, 0.0])
    assert_allclose(bad, held, rtol=0, atol=0)
    assert integers(inst, "qp_status")[0] == QpStatus.INVALID_STATE and boolean(inst, "fallback_active")
    for k in range(2, 6):
        u = fmu_step(inst, k, x)
        assert np.isfinite(u).all()
    assert integers(inst, "qp_status")[0] == QpStatus.SOLVED and not boolean(inst, "fallback_active")
    inst.slave.freeInstance()


def test_non_finite_preview_is_an_fmi2_error_naming_the_variable(controller):
    inst = controller.initialized("nan-preview")
    with pytest.raises(FMICallException) as info:
        inst.set(**{"ref_q_fe[4]": math.inf})
    assert info.value.status == FMI2_ERROR
    assert (FMI2_ERROR, "ref_q_fe[4] must be a finite number (rad), got inf") in inst.logs
    inst.slave.freeInstance()


@pytest.mark.parametrize("parameters,messages", [
    ({"tau_fe_min": 8.0}, ["tau_fe_min must be < tau_fe_max (N*m): the bounds make the problem empty, "
                           "got tau_fe_min = 8.0 and tau_fe_max = 7.0"]),
    ({"q_weight_fe": 0.0, "r_weight_rud": -0.4},
     ["q_weight_fe must be in (0, 1e+09] (-), got 0.0", "r_weight_rud must be in (0, 1e+09] (-), got -0.4"]),
    ({"mode": "lqr"}, ["mode must be one of 'mpc', 'pd', got 'lqr'"]),
    ({"solver": "qpoases"}, ["solver must be one of 'piqp', 'cvxpy', 'daqp', got 'qpoases'"]),
])
def test_bad_parameters_are_fmi2_errors_at_initialization(controller, parameters, messages):
    logs = controller.initialization_error_logs(**parameters)
    for message in messages:
        assert (FMI2_ERROR, message) in logs


def test_horizon_longer_than_the_preview_is_rejected(controller):
    assert (FMI2_ERROR, "horizon must be in [1, 20] samples (the preview length of this FMU), "
                        "got 30") in controller.initialization_error_logs(horizon=30)


def test_step_size_other_than_the_sample_time_is_an_fmi2_error(controller):
    inst = controller.initialized("step-size")
    with pytest.raises(FMICallException) as info:
        inst.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    assert info.value.status == FMI2_ERROR
    assert any("communicationStepSize must equal sample_time = 0.005 s" in m for _, m in inst.logs)
    inst.slave.freeInstance()


def test_closed_loop_with_the_plant_fmu(controller, wristplant):
    """Both FMUs in one process, stepped Gauss-Seidel as docs/signals.md orders them (a short
    stand-in for the master's closed loop)."""
    from tremor_sources.harmonics import quasi_periodic_reference

    reference = quasi_periodic_reference(seed=1)
    q0 = reference.value(0.0)
    plant = wristplant.initialized("plant", q0_rud=float(q0[0]), q0_fe=float(q0[1]))
    ctrl = controller.initialized("ctrl", time_budget=10.0)
    outputs = ["q_rud", "q_fe", "dq_rud", "dq_fe"]
    x, errors = np.array(plant.get(*outputs)), []
    for k in range(400):
        times = k * H + H * np.arange(1, N + 1)
        values = np.hstack([reference.value(times), reference.rate(times)]).ravel()
        ctrl.slave.setReal([ctrl.vr[n] for n in (*STATE_INPUTS, *REFERENCE_NAMES)], [*x, *values])
        plant.set(tau_exo_rud=ctrl.get("tau_exo_rud")[0], tau_exo_fe=ctrl.get("tau_exo_fe")[0])
        ctrl.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        plant.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        x = np.array(plant.get(*outputs))
        errors.append(x[:2] - reference.value((k + 1) * H))
    assert np.sqrt(np.mean(np.square(errors[200:]), axis=0)).max() < 0.005
    for inst in (plant, ctrl):
        inst.slave.terminate()
        inst.slave.freeInstance()


def test_the_command_follows_the_inputs_set_at_the_same_time(controller):
    """FMI 2.0 step semantics: a setReal of the state followed by getReal at the same time
    gives the command of that state; setting another state before doStep redoes it from the
    controller's state at that time, as the core does from the same state."""
    inst = controller.initialized("redo", time_budget=10.0, mode="pd")
    core = make_controller(ControllerSettings(time_budget=10.0, mode="pd"))
    reference, tremor = preview(0)
    for x in ([0.1, -0.2, 0.0, 0.0], [0.3, 0.1, 0.2, -0.1]):
        inst.set(**dict(zip(STATE_INPUTS, x)), **dict(zip(REFERENCE_NAMES, reference.ravel().tolist())))
        assert_allclose(inst.get("tau_exo_rud", "tau_exo_fe"), core.make_step(0.0, x, reference, tremor).u,
                        rtol=0, atol=1e-15)
    inst.slave.freeInstance()


def test_next_step_timing_publishes_the_command_for_the_predicted_state(controller):
    """output_timing = next_step: doStep(t_k) publishes the core's command for the state
    predicted at t_k+1 (nominal model, the command being applied, the tremor forecast, plus
    what the model missed over the last step) and the previews shifted by one sample; the
    command read at t_k does not follow the inputs."""
    from controller_fmu.controller import predict_state, shift_preview

    inst = controller.initialized("ahead", time_budget=10.0, solver="daqp", output_timing="next_step")
    core = make_controller(ControllerSettings(time_budget=10.0, solver="daqp"))
    u_core = core.make_step(0.0, np.zeros(4), np.zeros((N, 4)), np.zeros((N, 2))).u  # from the initial inputs
    now, model_now, x = None, None, np.array([0.05, -0.1, 0.3, -0.2])
    for k in range(20):
        reference, tremor = preview(k)
        x = x + 0.01 * np.array([1.0, -0.5, 0.2, 0.1])
        inst.slave.setReal([inst.vr[n] for n in (*STATE_INPUTS, *REFERENCE_NAMES, *TREMOR_NAMES)],
                           [*map(float, x), *reference.ravel(), *tremor.ravel()])
        assert_allclose(inst.get("tau_exo_rud", "tau_exo_fe"), u_core, rtol=0, atol=1e-12)
        inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        predicted = predict_state(core.model, x, u_core, tremor, H, "zero_order", now)
        missed = x - model_now if model_now is not None else 0.0
        now, model_now = tremor[0], predicted
        u_core = core.make_step((k + 1) * H, predicted + missed, shift_preview(reference), shift_preview(tremor)).u
    inst.slave.freeInstance()


@pytest.mark.parametrize("solver", ["piqp", "daqp"])
def test_fifty_instantiate_free_cycles_do_not_grow_memory(controller, solver):
    """As for the plant (see tests/integration/test_wristplant_fmu.py): RSS after 50 more
    cycles, each with a QP solver set up and stepped, stays within 1 MiB."""
    def cycle(i):
        inst = controller.initialized(f"cycle{i}", time_budget=10.0, solver=solver)
        for k in range(5):
            inst.slave.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
        inst.slave.terminate()
        inst.slave.freeInstance()

    growth = rss_growth_over_cycles(cycle)
    assert growth < 1024 * 1024, f"RSS grew by {growth / 1024:.0f} KiB over 50 cycles"


@pytest.mark.parametrize("kinematics", ["split", "serial"])
@pytest.mark.parametrize("preset", ["cad", "p5_female"])
def test_nominal_model_predicts_one_step_of_the_plant_fmu(wristplant, preset, kinematics):
    """The controller's nominal dynamics (RK4 at 1 ms, as the plant integrates) against one
    5 ms doStep of WristPlant.fmu with the same preset and wrist: < 1e-6 rad (the bound of
    a model that drives any plant) on the serial wrist; the split wrist's plant
    (generalized-alpha, here at 0.1 ms, its Euler-rate damping held at the step's predicted
    midpoint) within 1e-5 rad and 1e-2 rad/s (measured 4.0e-6 rad and 5.2e-3 rad/s on the
    light p5_female at 2 rad/s)."""
    from controller_fmu.nominal_model import nominal_model_from_settings

    model = nominal_model_from_settings(ControllerSettings(nominal_preset=preset,
                                                           nominal_wrist_kinematics=kinematics))
    x0, torque = np.array([-0.3, 0.6, 1.2, -2.0]), np.array([0.7, -1.1])
    plant = wristplant.initialized(f"one-step-{preset}-{kinematics}", hand_preset=preset,
                                   wrist_kinematics=kinematics, exo_internal_step=1e-4, q0_rud=x0[0],
                                   q0_fe=x0[1], dq0_rud=x0[2], dq0_fe=x0[3])
    plant.set(tau_exo_rud=torque[0], tau_exo_fe=torque[1])
    plant.slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
    measured = np.array(plant.get("q_rud", "q_fe", "dq_rud", "dq_fe"))
    x, dt = x0.copy(), H / 5
    for _ in range(5):
        k1 = model.dynamics(x, torque)
        k2 = model.dynamics(x + dt / 2 * k1, torque)
        k3 = model.dynamics(x + dt / 2 * k2, torque)
        k4 = model.dynamics(x + dt * k3, torque)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    serial = kinematics == "serial"
    assert np.abs(x[:2] - measured[:2]).max() < (1e-6 if serial else 1e-5)
    assert_allclose(x[2:], measured[2:], rtol=0, atol=1e-6 if serial else 1e-2)
    plant.slave.freeInstance()
