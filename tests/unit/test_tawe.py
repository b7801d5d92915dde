"""Unit tests of the TAWE exoskeleton: kinematics, loop closure, and the closed-chain plant."""
import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import ControllerSettings
from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model import hand_preset
from wrist_model.tawe import TAWE_JOINTS, ClosureError, assemble, closure_residual, consistent_rates, exo_frames

H = 0.005


def test_published_geometry_closes_at_the_zero_pose():
    # the reference numbers close the loop at w = 0, q = 0 to about 9 um and 0.003 deg
    residual = closure_residual(hand_preset("cad", "serial"), np.zeros(2), np.zeros(6))
    assert np.max(np.abs(residual[:3])) < 1e-5
    assert np.max(np.abs(residual[3:])) < 1e-4


@pytest.mark.parametrize("preset", ["cad", "mannequin", "p95_male"])
def test_assembly_closes_the_loop_over_the_range_of_motion(preset):
    hand = hand_preset(preset, "serial")
    lower, upper = ControllerSettings().state_bounds   # the corners of the range of motion
    corners = [(r, f) for r in (lower[0], upper[0]) for f in (lower[1], upper[1])]
    for q in [(0.0, 0.0), *corners, (0.2, -0.4)]:
        w = assemble(hand, q)
        assert np.max(np.abs(closure_residual(hand, np.array(q), w))) < 1e-12
    assert np.max(np.abs(assemble(hand, (0.0, 0.0)))) < 1e-3  # the offsets are the zero pose


def test_unreachable_closure_is_refused_naming_the_angles():
    hand = dataclasses.replace(hand_preset("cad", "serial"), dorsum_p_E=np.array([0.0, 1.0, 0.0]))  # 1 m away
    with pytest.raises(ClosureError, match=r"does not close at q_rud = 0.1 rad, q_fe = 0.2 rad"):
        assemble(hand, (0.1, 0.2))


def test_exo_frames_follow_the_chain():
    frames = exo_frames(np.zeros(6))
    assert_allclose(frames[0][0], np.array([-68.6, 12.0, 21.5]) * 1e-3)
    # w3 sits 120 mm along y of the Link12 frame
    p2, R2 = frames[1]
    assert_allclose(frames[2][0], p2 + R2 @ np.array([0.0, 0.12, 0.0]), atol=1e-15)


def _plant(**overrides):
    settings = dict(with_exoskeleton=True, q0_rud=0.1, q0_fe=0.3)
    settings.update(overrides)
    return WristPlantSimulator(PlantSettings(**settings))


def test_closure_holds_within_1e9_over_a_60_s_run():
    plant = _plant()
    worst = 0.0
    for k in range(int(60.0 / H)):
        t = k * H
        plant.make_step(plant.time + H, (0.3 * np.sin(2.1 * t), 0.6 + 0.5 * np.sin(1.3 * t)),
                        (0.1 * np.sin(31.4 * t), 0.1 * np.cos(28.0 * t)))
        worst = max(worst, np.max(np.abs(plant.closure_residual())))
    assert worst < 1e-9


def test_closure_error_is_the_largest_closure_residual():
    """The plant's fast closure output (the closing joint's own displacement and rotation in
    Exudyn) against the kinematic residual of wrist_model; 0 without the exoskeleton."""
    plant = _plant(dq0_fe=2.0)
    for k in range(40):
        plant.make_step(plant.time + H, (0.5, -0.4), (0.1 * np.sin(31.4 * k * H), 0.0))
        assert_allclose(plant.closure_error(), np.max(np.abs(plant.closure_residual())), rtol=1e-3, atol=1e-14)
    assert plant.closure_error() > 0.0
    assert WristPlantSimulator(PlantSettings()).closure_error() == 0.0


def _total_energy(plant) -> float:
    """Hand plus every exoskeleton link: kinetic and gravity potential (J)."""
    data = plant._handles.mbs.systemData
    w, dw = plant.exo_angles, np.asarray(data.GetODE2Coordinates_t())[-6:]
    g = np.array(plant.settings.gravity)
    energy = plant.energy()
    eps = 1e-7
    now, ahead, behind = exo_frames(w), exo_frames(w + eps * dw), exo_frames(w - eps * dw)
    for joint, (p, R), (p1, R1), (p0, R0) in zip(TAWE_JOINTS, now, ahead, behind):
        velocity = ((p1 + R1 @ joint.com) - (p0 + R0 @ joint.com)) / (2 * eps)
        spin = (R1 - R0) / (2 * eps) @ R.T
        omega = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
        energy += 0.5 * joint.mass * velocity @ velocity + 0.5 * omega @ (R @ joint.inertia @ R.T) @ omega
        energy -= joint.mass * g @ (p + R @ joint.com)
    return energy


@pytest.mark.parametrize("gravity_z,internal_step,tolerance", [(0.0, 2.5e-3, 5e-7), (-9.80665, 2.5e-4, 2e-4)])
def test_closed_chain_conserves_energy_without_damping(gravity_z, internal_step, tolerance):
    """Constraint forces do no work: with all damping off, the energy of hand and linkage
    stays constant (measured: 7e-8 relative without gravity at the default 2.5 ms; with
    gravity the hand swings through full turns and the error, 6e-5 at 0.25 ms on the serial
    wrist and 7.9e-4 on the split one, falls as dt^2)."""
    plant = _plant(exo_damping=0.0, damping_rud=0.0, damping_fe=0.0, damping_sup=0.0, end_stops=False,
                   dq0_rud=0.2, dq0_fe=0.5, gravity_z=gravity_z, exo_internal_step=internal_step)
    e0 = _total_energy(plant)
    drift = 0.0
    for _ in range(200):
        plant.make_step(plant.time + H, (0.0, 0.0))
        drift = max(drift, abs(_total_energy(plant) - e0))
    assert drift / abs(e0) < (tolerance if gravity_z == 0.0 else 1e-3)


JUMP_TOLERANCE = 5e-5  # rad, over the 4 steps below


def reduced_model_rk4(model, x, w, torques, dt):
    """RK4 of the exact reduced model on (q, dq, w), each torque pair held over one macro step."""
    def rhs(y, u):
        q, dq, w = y[:2], y[2:4], y[4:]
        return np.concatenate([dq, model.accelerations(q, dq, w, (0.0, 0.0), u), consistent_rates(model.hand, q, w, dq)])

    y, states = np.concatenate([x, w]), []
    for u in torques:
        for _ in range(round(H / dt)):
            k1 = rhs(y, u)
            k2 = rhs(y + dt / 2 * k1, u)
            k3 = rhs(y + dt / 2 * k2, u)
            k4 = rhs(y + dt * k3, u)
            y = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        states.append(y[:4])
    return np.array(states)


def test_held_torque_jumps_are_integrated_to_second_order():
    """Every macro step brings new held torques; the plant restarts generalized-alpha with
    consistent accelerations, so a jump costs no first-order error. Against RK4 of the exact
    reduced model over 4 steps of jumps by up to 3 N*m: 2.8e-5 rad at the default 2.5 ms
    (1.1e-4 at 5 ms, 4.4e-6 at 1 ms: second order); without the restart 1.7e-3 rad at
    2.5 ms and 8.0e-4 at 1 ms (first order)."""
    from wrist_model.tawe_dynamics import TaweReducedModel

    plant = _plant(end_stops=False)
    torques = [(3.0, -2.0), (-1.0, 2.5), (0.5, 0.0), (2.0, 1.0)]
    expected = reduced_model_rk4(TaweReducedModel(plant.hand), plant.state, plant.exo_angles, torques, 2.5e-4)
    measured = np.array([plant.make_step(plant.time + H, u) for u in torques])
    assert np.abs(measured[:, :2] - expected[:, :2]).max() < JUMP_TOLERANCE


def test_actuators_drive_the_wrist_through_the_linkage():
    free, driven = _plant(gravity_z=0.0), _plant(gravity_z=0.0)
    for _ in range(40):
        a = free.make_step(free.time + H, (0.0, 0.0))
        b = driven.make_step(driven.time + H, (0.0, 0.2))  # w2 only
    assert np.max(np.abs(b[:2] - a[:2])) > 1e-3
    assert_allclose(free.state[:2], [0.1, 0.3], atol=1e-9)  # nothing moves without load


def test_exo_internal_step_is_checked():
    assert PlantSettings(exo_internal_step=0.01).validate() == ["exo_internal_step must be in (0, 0.005] s, got 0.01"]
    plant = _plant(exo_internal_step=5e-3)
    assert plant.internal_steps(0.0025) == 1  # a shorter macro step: one step of its length
    assert plant.internal_steps(H) == 1 and _plant().internal_steps(H) == 2
