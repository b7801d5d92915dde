"""Unit tests of the Exudyn plant core (no FMI)."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model import HAND_PRESETS
from wrist_model.hand import MANNEQUIN_DIMENSIONS, STANDARD_GRAVITY
from wrist_model.wrist_kinematics import WRIST_KINEMATICS
from plant_exudyn.simulator import build_exudyn_model, exudyn_simulation_settings

H = 0.005  # s, the communication step
HANGING = (0.0, STANDARD_GRAVITY, 0.0)  # forearm pointing down: the hand hangs at q = 0
POSES = [(0.0, 0.0), (0.3, -0.6), (-0.6, 1.1), (0.4, 0.9)]


@pytest.mark.parametrize("kinematics", WRIST_KINEMATICS)
@pytest.mark.parametrize("preset", HAND_PRESETS)
def test_static_gravity_torque_is_analytical(preset, kinematics):
    """The analytical holding torque keeps the Exudyn hand at rest (|dq| after one step
    below 1e-12 rad/s means the torques agree to about 2e-13 N*m); the inputs are body
    torques, so the holding ones solve ``B(q) tau = -tau_g``."""
    for q in POSES:
        settings = PlantSettings(hand_preset=preset, wrist_kinematics=kinematics, q0_rud=q[0], q0_fe=q[1])
        plant = WristPlantSimulator(settings)
        holding = plant.hand.holding_torque(np.array(q), settings.gravity)
        state = plant.make_step(plant.time + H, holding)
        assert_allclose(state[:2], q, atol=1e-14)
        assert_allclose(state[2:], 0.0, atol=1e-12)
        assert np.linalg.norm(holding) > 0.02  # a real load, not a hand without gravity


def test_mannequin_gravity_torque_closed_form_in_exudyn():
    # palm down: tau_fe = -m g L/2 cos(q_fe); hold it with exactly that torque
    half_length = MANNEQUIN_DIMENSIONS[0] * 1e-3 / 2
    for q in POSES:
        plant = WristPlantSimulator(PlantSettings(hand_preset="mannequin", wrist_kinematics="serial",
                                                  q0_rud=q[0], q0_fe=q[1]))
        tau_fe = 0.400 * STANDARD_GRAVITY * half_length * math.cos(q[1])
        assert_allclose(plant.make_step(plant.time + H, (0.0, tau_fe))[2:], 0.0, atol=1e-12)


def _zero_crossing_period(t, x):
    idx = np.where((x[:-1] < 0) & (x[1:] >= 0))[0]
    crossings = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return np.mean(np.diff(crossings))


@pytest.mark.parametrize("kinematics", WRIST_KINEMATICS)
@pytest.mark.parametrize("axis", [0, 1])
def test_small_oscillation_period_of_the_mannequin(axis, kinematics):
    """Undamped hanging mannequin: T = 2 pi sqrt(I_pivot / (m g L/2)) within 0.5 %."""
    L, B, D = (d * 1e-3 for d in MANNEQUIN_DIMENSIONS)
    m = 0.400
    side = B if axis == 0 else D  # RUD swings about z (L x B face), FE about x (L x D face)
    inertia_pivot = m * (L**2 + side**2) / 12 + m * (L / 2) ** 2
    expected = 2 * math.pi * math.sqrt(inertia_pivot / (m * STANDARD_GRAVITY * L / 2))
    q0 = [0.0, 0.0]
    q0[axis] = 0.01
    plant = WristPlantSimulator(PlantSettings(
        hand_preset="mannequin", wrist_kinematics=kinematics, damping_rud=0.0, damping_fe=0.0,
        damping_sup=0.0, gravity_x=HANGING[0],
        gravity_y=HANGING[1], gravity_z=HANGING[2], q0_rud=q0[0], q0_fe=q0[1]))
    steps = int(10.0 / H)
    trajectory = np.array([plant.make_step(plant.time + H, (0.0, 0.0))[axis] for _ in range(steps)])
    t = H * np.arange(1, steps + 1)
    assert_allclose(_zero_crossing_period(t, trajectory), expected, rtol=5e-3)


@pytest.mark.parametrize("kinematics", WRIST_KINEMATICS)
@pytest.mark.parametrize("preset,gravity,q0,dq0", [
    ("mannequin", HANGING, (0.4, -0.5), (1.0, 0.5)),
    ("cad", HANGING, (0.3, 0.6), (-0.5, 1.0)),
    ("cad", (0.0, 0.0, -STANDARD_GRAVITY), (0.2, 0.4), (0.0, 0.0)),  # palm down, no stops
])
def test_energy_is_conserved_without_damping(preset, gravity, q0, dq0, kinematics):
    """Zero damping, no end stops: mechanical energy drift over 10 s below 1e-4 of the
    energy above the hanging rest position on the serial wrist (RK4). The split wrist's
    constraints take generalized-alpha (spectral radius 0.9), whose numerical dissipation
    at 1 ms is measured 4.5e-4 and 2.7e-4 hanging, 1.0e-2 on the large palm-down swing."""
    plant = WristPlantSimulator(PlantSettings(
        hand_preset=preset, wrist_kinematics=kinematics, damping_rud=0.0, damping_fe=0.0, damping_sup=0.0,
        end_stops=False, exo_internal_step=1e-3,
        gravity_x=gravity[0], gravity_y=gravity[1], gravity_z=gravity[2],
        q0_rud=q0[0], q0_fe=q0[1], dq0_rud=dq0[0], dq0_fe=dq0[1]))
    rest = -plant.hand.mass * STANDARD_GRAVITY * np.linalg.norm(plant.hand.com_E)
    e0 = plant.energy()
    drift = []
    for _ in range(int(10.0 / H)):
        plant.make_step(plant.time + H, (0.0, 0.0))
        drift.append(plant.energy() - e0)
    tolerance = 1e-4 if kinematics == "serial" else 1e-3 if gravity == HANGING else 2e-2
    assert np.max(np.abs(drift)) / (e0 - rest) < tolerance


def test_macro_steps_equal_one_continuous_exudyn_run():
    """5 ms macro steps with held torques reproduce one continuous SolveDynamic run of the
    same model with the same piecewise-constant torque (< 1e-8 rad)."""
    import exudyn as exu

    rng = np.random.default_rng(7)
    n_macro = 400
    profile = rng.uniform(-0.6, 0.6, size=(n_macro, 2))
    settings = PlantSettings(hand_preset="cad", wrist_kinematics="serial", q0_rud=0.1, q0_fe=-0.2)
    plant = WristPlantSimulator(settings)
    stepped = np.array([plant.make_step(plant.time + H, profile[k]) for k in range(n_macro)])

    sc, mbs, node, tree, _, _ = build_exudyn_model(settings, plant.hand)
    recorded = {}
    steps_per_macro = plant.internal_steps(H)
    dt = H / steps_per_macro

    def pre_step(mbs_, t):
        start = t - dt  # Exudyn passes the time at the end of the coming step
        k = int(round(start / H))
        if abs(start - k * H) < 1e-12:
            recorded[k] = np.concatenate([mbs_.systemData.GetODE2Coordinates(),
                                          mbs_.systemData.GetODE2Coordinates_t()])
        mbs_.SetObjectParameter(tree, "jointForceVector", list(profile[int(start / H + 1e-9)]))
        return True

    mbs.SetPreStepUserFunction(pre_step)
    mbs.Assemble()
    ss = exudyn_simulation_settings(end_time=n_macro * H, number_of_steps=n_macro * steps_per_macro)
    mbs.SolveDynamic(ss, solverType=exu.DynamicSolverType.RK44)
    final = np.concatenate([mbs.systemData.GetODE2Coordinates(), mbs.systemData.GetODE2Coordinates_t()])
    continuous = np.array([recorded[k] for k in range(1, n_macro)] + [final])
    assert np.max(np.abs(stepped[:, :2] - continuous[:, :2])) < 1e-8
    assert_allclose(stepped[:, 2:], continuous[:, 2:], atol=1e-7)


def test_end_stops_catch_a_hand_pushed_past_the_range_of_motion():
    push = (-3.0, -5.0)  # N*m, towards ulnar and flexion
    settings = PlantSettings(hand_preset="mannequin", wrist_kinematics="serial")
    plant = WristPlantSimulator(settings)
    for _ in range(400):
        state = plant.make_step(plant.time + H, push)
    # static penetration ~ torque / stiffness (3 / 100 and 5 / 100 rad) plus gravity
    assert settings.stop_rud_lower - 0.05 < state[0] < settings.stop_rud_lower
    assert settings.stop_fe_lower - 0.07 < state[1] < settings.stop_fe_lower
    free = WristPlantSimulator(PlantSettings(hand_preset="mannequin", wrist_kinematics="serial", end_stops=False))
    for _ in range(400):
        free_state = free.make_step(free.time + H, push)
    assert free_state[1] < settings.stop_fe_lower - 0.5


def test_split_end_stops_act_on_the_half_angles():
    """Split wrist: the stops hold its joint angles a, b at half the stop angles (plus a
    quarter of the serial penetration: four times the stiffness on half the angle)."""
    push = (-3.0, -5.0)
    settings = PlantSettings(hand_preset="mannequin")
    plant = WristPlantSimulator(settings)
    for _ in range(400):
        state = plant.make_step(plant.time + H, push)
    a, b = plant.hand.wrist.half_angles(state[:2])
    assert settings.stop_rud_lower / 2 - 0.03 < a < settings.stop_rud_lower / 2
    assert settings.stop_fe_lower / 2 - 0.03 < b < settings.stop_fe_lower / 2


def test_time_follows_an_integer_step_counter():
    plant = WristPlantSimulator(PlantSettings(wrist_kinematics="serial"), start_time=1.0)
    for _ in range(2000):
        plant.make_step(plant.time + H, (0.0, 0.0))
    assert plant.time == 1.0 + 2000 * H  # exact: t = t0 + k*h, no accumulated sum
    plant.make_step(plant.time + 0.002, (0.0, 0.0))
    assert_allclose(plant.time, 11.002, rtol=0, atol=1e-12)


@pytest.mark.parametrize("with_exoskeleton,tremor_hold", [(False, "zero_order"), (True, "zero_order"),
                                                           (False, "first_order")])
def test_trajectory_does_not_depend_on_the_start_time(with_exoskeleton, tremor_hold):
    """Also with the tremor ramp, which the split wrist evaluates at Exudyn's absolute time."""
    settings = PlantSettings(hand_preset="cad", q0_fe=0.2, with_exoskeleton=with_exoskeleton, tremor_hold=tremor_hold)
    from_zero, from_later = WristPlantSimulator(settings), WristPlantSimulator(settings, start_time=-3.25)
    ramped = tremor_hold == "first_order"
    for k in range(100):
        torque = (0.2 * np.sin(0.1 * k), 0.4)
        tremor, slope = ((0.1 * np.sin(0.3 * k), 0.0), (6.0 * np.cos(0.3 * k), 1.0)) if ramped else ((0.0, 0.0),) * 2
        assert_allclose(from_later.make_step(from_later.time + H, torque, tremor, (0.0, 0.0), slope),
                        from_zero.make_step(from_zero.time + H, torque, tremor, (0.0, 0.0), slope), rtol=0, atol=1e-11)
    assert_allclose(from_later.time, -3.25 + 100 * H, atol=1e-12)


def test_settings_report_every_problem_at_once():
    bad = PlantSettings(hand_preset="robot", mass_scale=-1.0, internal_step=0.01,
                        damping_fe=float("nan"), q0_fe=2.0, exo_damping=-0.1)
    with pytest.raises(SettingsError) as info:
        WristPlantSimulator(bad)
    problems = "\n".join(info.value.problems)
    assert len(info.value.problems) == 6
    for text in ("hand_preset must be one of 'cad'", "mass_scale must be in (0, 10]",
                 "internal_step must be in (0, 0.001] s", "damping_fe must be a finite number",
                 "q0_fe must be in [-1.39626, 1.39626] rad", "exo_damping must be in [0, 10]"):
        assert text in problems


def test_a_macro_step_shorter_than_the_internal_step_is_one_step_of_its_length():
    """internal_step bounds the RK4 step: a 0.5 ms macro step with internal_step = 1 ms is
    one 0.5 ms step, as with internal_step = 0.5 ms (the FMU handles any step size)."""
    coarse = WristPlantSimulator(PlantSettings(wrist_kinematics="serial", internal_step=1e-3, q0_fe=0.4))
    fine = WristPlantSimulator(PlantSettings(wrist_kinematics="serial", internal_step=5e-4, q0_fe=0.4))
    assert coarse.internal_steps(0.0005) == 1
    np.testing.assert_array_equal(coarse.make_step(coarse.time + 0.0005, (0.1, -0.2)),
                                  fine.make_step(fine.time + 0.0005, (0.1, -0.2)))


@pytest.mark.parametrize("kinematics", WRIST_KINEMATICS)
def test_first_order_hold_ramps_the_tremor_inside_the_step(kinematics):
    """A tremor torque ramped over each 5 ms step (dtau_tremor) against a 0.1 ms staircase of
    the same ramps (each 0.1 ms step at its midpoint value, integrated at 0.1 ms), where the
    held (zero-order) torque is 1e-2 rad off, on the hanging mannequin. The serial wrist
    holds each internal step at the ramp's midpoint (measured 1.0e-5 rad); the split wrist
    integrates the ramp itself in one solve per step (3.1e-5 rad; its earlier midpoint
    staircase with a restart per internal step: 5.2e-5)."""
    from tremor_sources.harmonics import HarmonicSignal

    tremor = HarmonicSignal.random(np.arange(3.0, 6.01, 0.5), 0.1, seed=0).value(H * np.arange(401))
    hanging = dict(hand_preset="mannequin", gravity_x=0.0, gravity_y=STANDARD_GRAVITY, gravity_z=0.0,
                   wrist_kinematics=kinematics)
    ramped = WristPlantSimulator(PlantSettings(tremor_hold="first_order", **hanging))
    held = WristPlantSimulator(PlantSettings(**hanging))
    fine = WristPlantSimulator(PlantSettings(internal_step=1e-4, exo_internal_step=1e-4, **hanging))
    ramp_error = held_error = 0.0
    for k in range(400):
        slope = (tremor[k + 1] - tremor[k]) / H
        a = ramped.make_step(ramped.time + H, (0.0, 0.0), tremor[k], (0.0, 0.0), slope)
        b = held.make_step(held.time + H, (0.0, 0.0), tremor[k])
        for j in range(50):
            c = fine.make_step(fine.time + 1e-4, (0.0, 0.0), tremor[k] + (j + 0.5) * 1e-4 * slope)
        ramp_error = max(ramp_error, np.max(np.abs(a - c)[:2]))
        held_error = max(held_error, np.max(np.abs(b - c)[:2]))
    assert ramp_error < 5e-5 and held_error > 100 * ramp_error


def test_first_order_hold_without_a_slope_is_the_zero_order_hold():
    ramped = WristPlantSimulator(PlantSettings(tremor_hold="first_order", q0_fe=0.2))
    held = WristPlantSimulator(PlantSettings(q0_fe=0.2))
    for k in range(50):
        assert_allclose(ramped.make_step(ramped.time + H, (0.1, 0.2), (0.05, -0.05)), held.make_step(held.time + H, (0.1, 0.2), (0.05, -0.05)),
                        rtol=0, atol=0)
