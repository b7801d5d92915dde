"""The open tree with a free supination coordinate (plant_exudyn.authors_replay.
FreeSupinationTree) against the constrained models of wrist_model: a second formulation
(body Jacobians of a three-angle hand and the TAWE links, the constraints removed by a
numerical null space) of the split wrist's Lagrangian with its implicit supination."""
import numpy as np
import pytest

from plant_exudyn.authors_replay import FreeSupinationTree
from wrist_model.hand import DEFAULT_GRAVITY, hand_preset
from wrist_model.tawe import assemble
from wrist_model.tawe_dynamics import TaweReducedModel

RNG = np.random.default_rng(7)
DAMPING = (0.1, 0.1, 0.1)


def euler_motion(hand, q, dq, ddq):
    """``(theta, theta', theta'')`` in ``[dev, sup, flex]`` of a motion on the split constraint."""
    sup, grad, hess = hand.wrist.supination_derivatives(q)
    return (np.array([q[0], sup, q[1]]), np.array([dq[0], grad @ dq, dq[1]]),
            np.array([ddq[0], grad @ ddq + dq @ hess @ dq, ddq[1]]))


@pytest.mark.parametrize("trial", range(5))
def test_the_forearm_tree_balances_the_split_wrists_accelerations(trial):
    hand = hand_preset("cad", "split")
    tree = FreeSupinationTree(hand, DEFAULT_GRAVITY, with_exoskeleton=False)
    q, dq = RNG.uniform([-0.35, -0.8], [0.35, 0.8]), RNG.uniform(-4.0, 4.0, 2)
    tau = RNG.uniform(-0.5, 0.5, 2)
    ddq = hand.accelerations(q, dq, tau, DAMPING, DEFAULT_GRAVITY)
    residual = tree.projected_residual(*euler_motion(hand, q, dq, ddq), tau)
    scale = np.abs(hand.mass_matrix(q) @ ddq).max()
    assert np.abs(residual).max() < 1e-7 * max(scale, 1.0)
    # and a wrong acceleration is seen
    assert np.abs(tree.projected_residual(*euler_motion(hand, q, dq, ddq + [0.0, 1.0]), tau)).max() > 1e-3


@pytest.mark.parametrize("trial", range(3))
def test_the_tawe_tree_projects_to_the_reduced_models_terms(trial):
    hand = hand_preset("cad", "split")
    tree = FreeSupinationTree(hand, DEFAULT_GRAVITY, with_exoskeleton=True)
    reduced = TaweReducedModel(hand, DEFAULT_GRAVITY, DAMPING)
    q = RNG.uniform([-0.3, -0.6], [0.3, 0.6])
    w = assemble(hand, q)
    theta = np.concatenate([[q[0], hand.supination(q), q[1]], w])
    N = tree.constrained_directions(theta)
    M_r, gravity_r, D_r, J_uT, _ = reduced.configuration_terms(q, w)
    # the free tree's constrained rates are the reduced model's: exo rates equal, sup' = grad q'
    assert np.allclose(N[3:], reduced.constraint_map(q, w)[2:], atol=1e-9)
    assert np.allclose(N[1], hand.wrist.supination_derivatives(q)[1], atol=1e-12)
    bodies = tree.bodies(theta)
    assert np.allclose(N.T @ tree.mass_matrix(theta, bodies) @ N, M_r, rtol=1e-9, atol=1e-12)
    assert np.allclose(N.T @ tree.gravity_forces(theta, bodies), gravity_r, rtol=1e-9, atol=1e-12)
    assert np.allclose(N[3:5].T, J_uT, atol=1e-9)
