"""WristPlantC.fmu, the C source FMU of the forearm-wrist plant, against an independent
solution of wrist_model's equations (scipy's DOP853 on ``HandModel.accelerations``) and
against the Exudyn plant (another formulation: Exudyn's kinematic tree, for the split wrist
a constrained z-x-z-x chain under generalized-alpha, against the C file's M(q), c, tau_g on
the Euler angles), on both wrist kinematics, and swapped into the shipped scenarios with
``--swap``."""
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from orchestrator.master import CoSimulation
from orchestrator.scenario import FmuInterface, ScenarioError, same_unit
from tremorsim.run import load_scenario
from tests.fmu_harness import FmuHarness

pytest.importorskip("plant_c.build")
H = 0.005
STATE = ("q_rud", "q_fe", "dq_rud", "dq_fe")


@pytest.fixture(scope="module")
def c_plant(fmu_dir):
    from plant_c.build import CPlantBuildError, build_c_plant

    try:
        return build_c_plant(fmu_dir, force=True)[0]
    except CPlantBuildError as exc:
        pytest.skip(str(exc))


def test_fmpy_validate_reports_no_problem(c_plant):
    assert validate_fmu(str(c_plant)) == []


def test_its_sources_alone_build_a_working_fmu_with_fmpy_compile(c_plant, tmp_path):
    """What a host's tool does on a platform with no binary in the FMU (Windows): build it
    from sources/ (FMPy's CMake project, all warnings on), then run it: the same answer."""
    import shutil

    from fmpy import extract, simulate_fmu
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("no cmake")
    unzipped = extract(str(c_plant), unzipdir=str(tmp_path / "source only"))
    shutil.rmtree(f"{unzipped}/binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=str(tmp_path / "build"), all_warnings=True)
    result = simulate_fmu(unzipped, stop_time=0.1, output_interval=H)
    reference = simulate_fmu(str(c_plant), stop_time=0.1, output_interval=H)
    # (another compiler and flags: equal up to rounding)
    assert np.abs(result["q_fe"] - reference["q_fe"]).max() <= 1e-12 and abs(result["q_fe"][-1]) > 0.01


@pytest.mark.parametrize("preset", ["cad", "p95_male"])
def test_split_wrist_follows_wrist_models_equations(c_plant, preset):
    """The default (split) wrist from a moving start under changing body torques, 0.5 s:
    each 5 ms step against scipy's DOP853 (rtol = atol = 1e-12) on wrist_model's
    M q'' = B tau - D q' - c + tau_g with the same held torques: 1e-9 rad (measured 2.0e-11
    for cad, 6.2e-11 for p95_male: RK4's error at 1 ms), with the induced supination."""
    from scipy.integrate import solve_ivp

    from wrist_model.hand import hand_preset

    hand = hand_preset(preset, "split")
    x = np.array([-0.2, 0.3, 0.5, -1.0])
    c = FmuHarness(c_plant).initialized(f"split-{preset}", hand_preset=preset, q0_rud=x[0], q0_fe=x[1],
                                        dq0_rud=x[2], dq0_fe=x[3], end_stops=False)
    worst = 0.0
    for k in range(100):
        t = k * H
        tau = np.array([0.05 * np.sin(3 * t) + 0.1, 0.1 * np.cos(2 * t) + 0.2])
        c.set(tau_exo_rud=tau[0], tau_exo_fe=tau[1])
        c.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)

        def f(_, y, tau=tau):
            return np.concatenate([y[2:], hand.accelerations(y[:2], y[2:], tau, (0.1, 0.1, 0.1))])

        x = solve_ivp(f, (0.0, H), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        worst = max(worst, np.abs(np.array(c.get("q_rud", "q_fe")) - x[:2]).max())
    assert abs(c.get("q_sup")[0] - hand.supination(x[:2])) <= 1e-9
    assert np.abs(x[:2]).max() > 0.3 and abs(hand.supination(x[:2])) > 0.005  # not the small-angle limit
    assert worst <= 1e-9
    c.slave.freeInstance()


# the Exudyn plant's split wrist integrates its constrained chain by generalized-alpha at
# exo_internal_step (2.5 ms), its Euler-rate damping held at each step's predicted midpoint:
# in this open-loop motion it leaves the exact equations by 2.3e-5 rad (cad) and 1.9e-5 rad
# (p95_male), 3.3e-6 / 3.1e-6 at 0.5 ms (measured), where the C plant is within 1e-10
OPEN_LOOP_BOUND = {"serial": 1e-9, "split": 5e-5}


@pytest.mark.parametrize("kinematics", ["serial", "split"])
@pytest.mark.parametrize("preset", ["cad", "p95_male"])
def test_c_plant_follows_the_exudyn_plant_open_loop(c_plant, wristplant, preset, kinematics):
    """2 s of torques, a ramped tremor (first-order hold) and a user torque, the hand falling
    through a large range (end stops off: Exudyn switches its stop contact between steps,
    the C plant in every RK4 stage): the same trajectory to 1e-9 rad on the serial wrist
    (measured: ~1e-13), within the Exudyn plant's integration error on the split wrist."""
    params = dict(hand_preset=preset, tremor_hold="first_order", q0_fe=0.2, q0_rud=-0.1, end_stops=False,
                  wrist_kinematics=kinematics)
    exudyn = wristplant.initialized(f"exudyn-{preset}-{kinematics}", **params)
    c = FmuHarness(c_plant).initialized("c", **params)
    worst = 0.0
    for k in range(400):
        t = k * H
        inputs = dict(tau_exo_rud=0.05 * np.sin(3 * t), tau_exo_fe=0.1 * np.cos(2 * t) + 0.2,
                      tau_tremor_rud=0.1 * np.sin(30 * t), tau_tremor_fe=0.1 * np.cos(27 * t),
                      dtau_tremor_rud=3 * np.cos(30 * t), dtau_tremor_fe=-2.7 * np.sin(27 * t),
                      tau_user_rud=0.01, tau_user_fe=-0.02)
        for inst in (exudyn, c):
            inst.set(**inputs)
            inst.slave.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        a, b = np.array(exudyn.get(*STATE)), np.array(c.get(*STATE))
        worst = max(worst, np.abs(a[:2] - b[:2]).max())
    assert np.abs(a[:2]).max() > 0.5  # a large motion, not a small-angle check
    assert worst <= OPEN_LOOP_BOUND[kinematics]
    for inst in (exudyn, c):
        inst.slave.freeInstance()


def test_bad_parameter_is_an_fmi2_error_naming_it(c_plant):
    from fmpy.fmi1 import FMICallException

    inst = FmuHarness(c_plant).instantiate("bad")
    inst.set(mass_scale=-1.0, hand_preset="robot")
    inst.slave.setupExperiment(startTime=0.0)
    inst.slave.enterInitializationMode()
    with pytest.raises(FMICallException):
        inst.slave.exitInitializationMode()
    messages = [m for _, m in inst.logs]
    assert any("hand_preset must be one of cad, mannequin, p5_female, p95_male, got 'robot'" in m for m in messages)
    assert any("mass_scale must be in (0, 10]" in m for m in messages)
    inst.slave.freeInstance()


def run(name, stop_time, kinematics, **swap):
    """``name`` with the plant and the MPC's nominal model on ``kinematics``."""
    overrides = {"stop_time": stop_time, "plant.wrist_kinematics": kinematics,
                 "controller.nominal_wrist_kinematics": kinematics}
    with CoSimulation(load_scenario(name, overrides, **swap)) as cosim:
        return cosim.run(progress=False)


def signals(result, *names):
    """The recorded columns ``names`` of a run (each plant records its own variables)."""
    return result.rows[:, [result.columns.index(name) for name in names]]


ANGLES = ("plant.q_rud", "plant.q_fe")


# closed loop: the serial plants agree to round-off; on the split wrist the difference is the
# Exudyn plant's integration error (see OPEN_LOOP_BOUND; benchmarks/c_plant.py measured, over
# 20 s, 2.0e-5 rad between the plants, the Exudyn plant 2.75e-5 rad and the C plant 1.2e-11 rad
# from a scipy solution of wrist_model's equations on the inputs each received)
CLOSED_LOOP_BOUND = {"serial": 1e-9, "split": 5e-5}


@pytest.mark.parametrize("kinematics", ["serial", "split"])
def test_swapped_into_the_headline_scenario_it_gives_the_exudyn_answer(c_plant, kinematics):
    exudyn = run("posture_tremor_mpc_bmflc", 2.5, kinematics)
    c = run("posture_tremor_mpc_bmflc", 2.5, kinematics, swaps={"plant": str(c_plant)})
    assert np.abs(signals(exudyn, *ANGLES) - signals(c, *ANGLES)).max() <= CLOSED_LOOP_BOUND[kinematics]


def test_parameters_the_swapped_fmu_lacks_are_listed_and_dropped_only_on_request(c_plant):
    with pytest.raises(ScenarioError, match=r"has no variable for the parameter\(s\) with_exoskeleton"):
        load_scenario("tawe_tracking", swaps={"plant": str(c_plant)})
    scenario = load_scenario("tawe_tracking", swaps={"plant": str(c_plant)}, drop_missing=True)
    assert "with_exoskeleton" not in scenario.instance("plant").parameters
    assert any("dropped the parameter(s) with_exoskeleton" in note for note in scenario.notes)


def test_units_are_compared_by_their_base_units():
    ours = FmuInterface(None, "a", "2.0", "", "a", {}, {"N.m": (1, 2, -2, 0, 0, 0, 0, 0, 1.0, 0.0)})
    theirs = FmuInterface(None, "b", "2.0", "", "b", {}, {"N*m": (1, 2, -2, 0, 0, 0, 0, 0, 1.0, 0.0)})
    undefined = FmuInterface(None, "c", "2.0", "", "c", {}, {})
    assert same_unit(ours, "N.m", theirs, "N*m")
    assert same_unit(ours, "N.m", undefined, "N*m")   # our spelling table knows N*m
    assert not same_unit(ours, "N.m", theirs, "rad")
    assert not same_unit(undefined, "lbf.ft", undefined, "N.m")  # unknown: not equal


@pytest.mark.slow
@pytest.mark.parametrize("kinematics", ["serial", "split"])
def test_c_plant_in_posture_tremor_mpc_bmflc_over_20_s(c_plant, kinematics):
    """20 s: 1e-6 rad on the serial wrist (measured 2.5e-15); on the split wrist within the
    Exudyn plant's integration error (see CLOSED_LOOP_BOUND)."""
    exudyn = run("posture_tremor_mpc_bmflc", 20.0, kinematics)
    c = run("posture_tremor_mpc_bmflc", 20.0, kinematics, swaps={"plant": str(c_plant)})
    difference = np.abs(signals(exudyn, *ANGLES) - signals(c, *ANGLES)).max()
    turns = [np.median(signals(result, "plant.dostep_time")) * 1e6 for result in (exudyn, c)]
    print(f"C plant vs Exudyn ({kinematics}) over 20 s: {difference:.3g} rad; plant turn median "
          f"{turns[0]:.1f} us (Exudyn) vs {turns[1]:.1f} us (C)")
    assert difference <= (1e-6 if kinematics == "serial" else CLOSED_LOOP_BOUND["split"])
