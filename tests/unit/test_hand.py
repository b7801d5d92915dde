"""Unit tests of the hand presets and their kinematics (no Exudyn)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from wrist_model.hand import (DEFAULT_GRAVITY, HAND_PRESETS, MANNEQUIN_DIMENSIONS, STANDARD_GRAVITY,
                               hand_preset)

POSES = [(0.0, 0.0), (0.3, -0.6), (-0.7, 1.1), (0.4, 0.9)]


def test_percentile_hands_keep_the_mannequin_density():
    nominal = hand_preset("mannequin").mass
    assert_allclose(nominal, 0.400)
    # thesis: 58 % and 162 %; reference document: 0.584 and 1.629 of the nominal volume
    assert_allclose(hand_preset("p5_female").mass / nominal, 0.584, atol=5e-4)
    assert_allclose(hand_preset("p95_male").mass / nominal, 1.629, atol=5e-4)


def test_cad_hand_matches_the_reference_numbers():
    hand = hand_preset("cad")
    assert_allclose(hand.mass, 0.656)
    # COM distance from the wrist centre: |l12 + R(-10 deg) c| = |(-27.14, 77.36, -0.07)| mm
    assert_allclose(np.linalg.norm(hand.com_E), np.hypot(27.14, 77.36) * 1e-3, rtol=1e-4)
    assert_allclose(np.trace(hand.inertia_E), 0.656 * (2.259e-3 + 1.430e-3 + 3.354e-3), rtol=1e-12)


@pytest.mark.parametrize("name", HAND_PRESETS)
def test_mass_matrix_is_symmetric_positive_definite(name):
    hand = hand_preset(name)
    for q in POSES:
        M = hand.mass_matrix(np.array(q))
        assert_allclose(M, M.T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_mannequin_gravity_torque_closed_form():
    # palm down, cuboid COM at L/2 on the hand axis: tau_rud = 0, tau_fe = -m g L/2 cos(q_fe)
    hand = hand_preset("mannequin", "serial")
    half_length = MANNEQUIN_DIMENSIONS[0] * 1e-3 / 2
    for q in POSES:
        expected = [0.0, -hand.mass * STANDARD_GRAVITY * half_length * np.cos(q[1])]
        assert_allclose(hand.gravity_torque(np.array(q)), expected, atol=1e-14)


@pytest.mark.parametrize("name", HAND_PRESETS)
def test_gravity_torque_is_minus_the_potential_gradient(name):
    hand = hand_preset(name)
    eps = 1e-6
    for q in POSES:
        q = np.array(q)
        grad = [(hand.energy(q + eps * e, [0, 0]) - hand.energy(q - eps * e, [0, 0])) / (2 * eps)
                for e in np.eye(2)]
        assert_allclose(hand.gravity_torque(q, DEFAULT_GRAVITY), -np.array(grad), atol=1e-9)


def test_unknown_preset_names_the_choices():
    with pytest.raises(ValueError, match="hand_preset must be one of cad, mannequin"):
        hand_preset("robot")
