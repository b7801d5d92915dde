"""The reduced TAWE model (thesis eq. 3.2-3.5) against the Exudyn closed-chain plant."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from plant_exudyn import PlantSettings, WristPlantSimulator
from wrist_model.tawe import closure_jacobian, consistent_rates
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
    J = np.hstack(closure_jacobian(model.hand, x[:2], x[2:]))
    eps = 1e-6
    J_dot = (np.hstack(closure_jacobian(model.hand, x[:2] + eps * v[:2], x[2:] + eps * v[2:]))
             - np.hstack(closure_jacobian(model.hand, x[:2] - eps * v[:2], x[2:] - eps * v[2:]))) / (2 * eps)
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
    dw = consistent_rates(model.hand, q, w, dq)
    u = np.array([0.8, -0.4])
    assert_allclose(u @ dw[:2], (J_uT @ u) @ dq, rtol=1e-12)


def test_assembly_from_a_nearby_pose_converges_and_refuses_an_open_loop():
    import dataclasses

    from wrist_model import hand_preset
    from wrist_model.tawe import ClosureError, assemble, closure_residual

    hand = hand_preset("cad", "serial")
    model = TaweReducedModel(hand)
    q0, q = np.array([0.1, 0.4]), np.array([0.15, 0.55])
    w0 = assemble(hand, q0)
    w = assemble(hand, q, w0 + model.constraint_map(q0, w0)[2:] @ (q - q0))
    assert np.max(np.abs(closure_residual(hand, q, w))) <= 1e-13
    assert_allclose(w, assemble(hand, q), rtol=0, atol=1e-10)   # the same branch as walking from zero
    far = dataclasses.replace(hand, dorsum_p_E=np.array([0.0, 1.0, 0.0]))  # 1 m away
    with pytest.raises(ClosureError, match="does not close at q_rud = 0.1 rad, q_fe = 0.4 rad from the guess"):
        assemble(far, q0, w0)


@pytest.mark.parametrize("kinematics", ["serial", "split"])
def test_analytic_closure_jacobian_against_differences_of_the_residual(kinematics):
    """At a closed pose the residual's position rows change by J's position rows, its
    orientation rows (the rotation vector in the back-of-hand frame) by R_dorsum^T times
    J's angular rows; the consistent rates keep the loop closed to second order."""
    from wrist_model import hand_preset
    from wrist_model.tawe import assemble, closure_residual

    hand = hand_preset("cad", kinematics)
    q = np.array([-0.3, 0.7])
    w = assemble(hand, q)
    J_q, J_w = closure_jacobian(hand, q, w)
    R_dorsum = hand.dorsum_pose(q)[1]
    eps = 1e-6
    for J, column in [(J_q, lambda e: (closure_residual(hand, q + eps * e, w) - closure_residual(hand, q - eps * e, w))),
                      (J_w, lambda e: (closure_residual(hand, q, w + eps * e) - closure_residual(hand, q, w - eps * e)))]:
        numeric = np.column_stack([column(e) / (2 * eps) for e in np.eye(J.shape[1])])
        assert_allclose(numeric, np.vstack([J[:3], R_dorsum.T @ J[3:]]), rtol=0, atol=1e-8)
    dq = np.array([0.8, -1.1])
    dw = consistent_rates(hand, q, w, dq)
    drift = [np.max(np.abs(closure_residual(hand, q + s * dq, w + s * dw))) for s in (1e-3, 2e-3)]
    assert drift[1] / drift[0] == pytest.approx(4.0, rel=0.05)   # second order: the first-order term is gone
