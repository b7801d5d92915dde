"""Unit tests of the TAWE exoskeleton: kinematics, loop closure, and the closed-chain plant."""
import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model import hand_preset
from wrist_model.tawe import TAWE_JOINTS, ClosureError, assemble, closure_residual, exo_frames

H = 0.005


def test_published_geometry_closes_at_the_zero_pose():
    # the reference numbers close the loop at w = 0, q = 0 to about 9 um and 0.003 deg
    residual = closure_residual(hand_preset("cad"), np.zeros(2), np.zeros(6))
    assert np.max(np.abs(residual[:3])) < 1e-5
    assert np.max(np.abs(residual[3:])) < 1e-4


@pytest.mark.parametrize("preset", ["cad", "mannequin", "p95_male"])
def test_assembly_closes_the_loop_over_the_range_of_motion(preset):
    hand = hand_preset(preset)
    for q in [(0.0, 0.0), (0.44, 1.31), (-0.79, -1.31), (-0.79, 1.31), (0.44, -1.31), (0.2, -0.4)]:
        w = assemble(hand, q)
        assert np.max(np.abs(closure_residual(hand, np.array(q), w))) < 1e-12
    assert np.max(np.abs(assemble(hand, (0.0, 0.0)))) < 1e-3  # the offsets are the zero pose


def test_unreachable_closure_is_refused_naming_the_angles():
    hand = dataclasses.replace(hand_preset("cad"), dorsum_p_E=np.array([0.0, 1.0, 0.0]))  # 1 m away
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
        plant.make_step(H, (0.3 * np.sin(2.1 * t), 0.6 + 0.5 * np.sin(1.3 * t)),
                        (0.1 * np.sin(31.4 * t), 0.1 * np.cos(28.0 * t)))
        worst = max(worst, np.max(np.abs(plant.closure_residual())))
    assert worst < 1e-9


def _total_energy(plant) -> float:
    """Hand plus every exoskeleton link: kinetic and gravity potential (J)."""
    data = plant._handles.mbs.systemData
    x, v = np.asarray(data.GetODE2Coordinates()), np.asarray(data.GetODE2Coordinates_t())
    g = np.array(plant.settings.gravity)
    energy = plant.hand.energy(x[:2], v[:2], g)
    eps = 1e-7
    now, ahead, behind = exo_frames(x[2:]), exo_frames(x[2:] + eps * v[2:]), exo_frames(x[2:] - eps * v[2:])
    for joint, (p, R), (p1, R1), (p0, R0) in zip(TAWE_JOINTS, now, ahead, behind):
        velocity = ((p1 + R1 @ joint.com) - (p0 + R0 @ joint.com)) / (2 * eps)
        spin = (R1 - R0) / (2 * eps) @ R.T
        omega = np.array([spin[2, 1], spin[0, 2], spin[1, 0]])
        energy += 0.5 * joint.mass * velocity @ velocity + 0.5 * omega @ (R @ joint.inertia @ R.T) @ omega
        energy -= joint.mass * g @ (p + R @ joint.com)
    return energy


@pytest.mark.parametrize("gravity_z,internal_step,tolerance", [(0.0, 1e-3, 1e-7), (-9.80665, 2.5e-4, 2e-4)])
def test_closed_chain_conserves_energy_without_damping(gravity_z, internal_step, tolerance):
    """Constraint forces do no work: with all damping off, the energy of hand and linkage
    stays constant (measured: 2.4e-9 relative without gravity at 1 ms; with gravity the
    hand swings through full turns and the error, 5e-5 at 0.25 ms, falls as dt^2)."""
    plant = _plant(exo_damping=0.0, damping_rud=0.0, damping_fe=0.0, end_stops=False,
                   dq0_rud=0.2, dq0_fe=0.5, gravity_z=gravity_z, internal_step=internal_step)
    e0 = _total_energy(plant)
    drift = 0.0
    for _ in range(200):
        plant.make_step(H, (0.0, 0.0))
        drift = max(drift, abs(_total_energy(plant) - e0))
    assert drift / abs(e0) < tolerance


def test_actuators_drive_the_wrist_through_the_linkage():
    free, driven = _plant(gravity_z=0.0), _plant(gravity_z=0.0)
    for _ in range(40):
        a = free.make_step(H, (0.0, 0.0))
        b = driven.make_step(H, (0.0, 0.2))  # w2 only
    assert np.max(np.abs(b[:2] - a[:2])) > 1e-3
    assert_allclose(free.state[:2], [0.1, 0.3], atol=1e-9)  # nothing moves without load
