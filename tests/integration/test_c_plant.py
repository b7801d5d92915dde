"""WristPlantC.fmu, the C source FMU of the forearm-wrist plant, against the Exudyn plant
(an independent formulation: Exudyn's kinematic tree against the closed-form M(q), c, tau_g
of the C file), and swapped into the shipped scenarios with ``--swap``."""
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


@pytest.mark.parametrize("preset", ["cad", "p95_male"])
def test_c_plant_follows_the_exudyn_plant_open_loop(c_plant, wristplant, preset):
    """2 s of torques, a ramped tremor (first-order hold) and a user torque, the hand falling
    through a large range (end stops off: Exudyn switches its stop contact between steps,
    the C plant in every RK4 stage): the same trajectory to 1e-9 rad (measured: ~1e-13)."""
    params = dict(hand_preset=preset, tremor_hold="first_order", q0_fe=0.2, q0_rud=-0.1, end_stops=False)
    exudyn = wristplant.initialized(f"exudyn-{preset}", wrist_kinematics="serial", **params)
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
    assert worst <= 1e-9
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


# the C plant implements the serial wrist only: the Exudyn plant it is compared with runs
# the serial wrist too (its default is the split wrist), and so does the MPC's nominal model
SERIAL = {"controller.nominal_wrist_kinematics": "serial"}


def run(name, stop_time, **swap):
    overrides = {"stop_time": stop_time, **SERIAL}
    if not swap:
        overrides["plant.wrist_kinematics"] = "serial"
    with CoSimulation(load_scenario(name, overrides, **swap)) as cosim:
        return cosim.run(progress=False)


def test_swapped_into_the_headline_scenario_it_gives_the_exudyn_answer(c_plant):
    exudyn, c = run("posture_tremor_mpc_bmflc", 2.5), run("posture_tremor_mpc_bmflc", 2.5,
                                                          swaps={"plant": str(c_plant)})
    columns = [exudyn.columns.index(f"plant.{n}") for n in ("q_rud", "q_fe")]
    assert np.abs(exudyn.rows[:, columns] - c.rows[:, columns]).max() <= 1e-9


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
def test_c_plant_in_posture_tremor_mpc_bmflc_over_20_s(c_plant):
    exudyn = run("posture_tremor_mpc_bmflc", 20.0)
    c = run("posture_tremor_mpc_bmflc", 20.0, swaps={"plant": str(c_plant)})
    columns = [exudyn.columns.index(f"plant.{n}") for n in ("q_rud", "q_fe")]
    difference = np.abs(exudyn.rows[:, columns] - c.rows[:, columns]).max()
    step = exudyn.columns.index("plant.dostep_time")
    print(f"C plant vs Exudyn over 20 s: {difference:.3g} rad; plant step median "
          f"{np.median(exudyn.rows[:, step]) * 1e6:.1f} us (Exudyn) vs {np.median(c.rows[:, step]) * 1e6:.1f} us (C)")
    assert difference <= 1e-6
