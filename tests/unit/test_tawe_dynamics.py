"""The reduced TAWE model (thesis eq. 3.2-3.5) against the Exudyn closed-chain plant."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model.tawe_dynamics import TaweReducedModel


def exudyn_accelerations(plant, model, tau_wrist, u_exo):
    """Wrist accelerations of the Exudyn model: its own mass matrix and right-hand side
    (gravity, damping, Coriolis, loads) with the loop's acceleration constraint."""
    hd = plant._handles
    hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", [*tau_wrist, *u_exo, 0.0, 0.0, 0.0, 0.0])
    hd.solver.ComputeMassMatrix(hd.mbs)
    M = np.array(hd.solver.GetSystemMassMatrix())
    hd.solver.ComputeODE2RHS(hd.mbs)
    f = np.array(hd.solver.GetSystemResidual())[:8]
    data = hd.mbs.systemData
    x, v = np.asarray(data.GetODE2Coordinates()), np.asarray(data.GetODE2Coordinates_t())
    J = np.hstack(model.closure_jacobian(x[:2], x[2:]))
    eps = 1e-6
    J_dot = (np.hstack(model.closure_jacobian(x[:2] + eps * v[:2], x[2:] + eps * v[2:]))
             - np.hstack(model.closure_jacobian(x[:2] - eps * v[:2], x[2:] - eps * v[2:]))) / (2 * eps)
    augmented = np.block([[M, J.T], [J, np.zeros((6, 6))]])
    solution = np.linalg.solve(augmented, np.concatenate([f, -J_dot @ v]))
    return solution[:2], M, x, v


@pytest.mark.parametrize("seed", range(6))
def test_reduced_model_accelerations_match_the_exudyn_plant(seed):
    rng = np.random.default_rng(seed)
    q0, dq0 = rng.uniform([-0.7, -1.2], [0.4, 1.2]), rng.uniform(-2.0, 2.0, 2)
    tau_wrist, u_exo = rng.uniform(-0.3, 0.3, 2), rng.uniform(-1.0, 1.0, 2)
    # the serial wrist's tree is the reduced model's open tree coordinate for coordinate; the
    # split wrist's closed chain is checked against it over whole steps in test_tawe.py
    plant = WristPlantSimulator(PlantSettings(with_exoskeleton=True, wrist_kinematics="serial", q0_rud=q0[0],
                                              q0_fe=q0[1], dq0_rud=dq0[0], dq0_fe=dq0[1]))
    model = TaweReducedModel(plant.hand, wrist_damping=(0.1, 0.1, 0.1))
    expected, M_exudyn, x, v = exudyn_accelerations(plant, model, tau_wrist, u_exo)
    assert_allclose(model.mass_matrix(x), M_exudyn, rtol=0, atol=1e-12 * np.abs(M_exudyn).max())
    accelerations = model.accelerations(x[:2], v[:2], x[2:], tau_wrist, u_exo)
    assert np.max(np.abs(accelerations - expected)) < 1e-6 * np.max(np.abs(expected))


def test_actuator_jacobian_maps_w1_w2_torques():
    plant = WristPlantSimulator(PlantSettings(with_exoskeleton=True, q0_fe=0.2))
    model = TaweReducedModel(plant.hand)
    q, w = plant.state[:2], plant.exo_angles
    _, _, J_uT = model.reduced(q, np.zeros(2), w)
    # virtual work: u . dw = (J_u^T u) . dq for loop-consistent motion
    dq = np.array([0.3, -0.7])
    dw = model.exo_rates(q, w, dq)
    u = np.array([0.8, -0.4])
    assert_allclose(u @ dw[:2], (J_uT @ u) @ dq, rtol=1e-12)


def test_close_loop_converges_from_a_nearby_pose_and_refuses_an_open_one():
    import dataclasses

    from wrist_model import hand_preset
    from wrist_model.tawe import ClosureError, assemble, closure_residual

    hand = hand_preset("cad", "serial")
    model = TaweReducedModel(hand)
    q0, q = np.array([0.1, 0.4]), np.array([0.15, 0.55])
    w0 = assemble(hand, q0)
    w = model.close_loop(q, w0 + model.constraint_map(q0, w0)[2:] @ (q - q0))
    assert np.max(np.abs(closure_residual(hand, q, w))) <= 1e-13
    assert_allclose(w, assemble(hand, q), rtol=0, atol=1e-10)
    far = TaweReducedModel(dataclasses.replace(hand, dorsum_p_E=np.array([0.0, 1.0, 0.0])))  # 1 m away
    with pytest.raises(ClosureError, match="does not close at q_rud = 0.1 rad, q_fe = 0.4 rad"):
        far.close_loop(q0, w0)
