"""The split wrist (``wrist_model.wrist_kinematics``) against references derived here.

The model under test works in the Euler angles (dev, flex) with the induced supination from
the implicit constraint on the quaternion. The reference below is a second formulation:
Lagrange's equations of the z-x-z-x chain in its own joint angles ``p = [a, b]`` (joint 3 =
joint 1, joint 4 = joint 2), with the chain's angular velocity summed joint by joint, the
mass matrix's derivatives, the gravity and damping forces by finite differences, and the
Euler angles taken from the chain's rotation matrix by the textbook ZYX extraction.
"""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from wrist_model.hand import DEFAULT_GRAVITY, MANNEQUIN_DIMENSIONS, STANDARD_GRAVITY, hand_preset, rot_x, rot_z

POSES = [(0.0, 0.0), (0.3, -0.6), (-0.7, 1.1), (0.4, 0.9), (-0.2, -1.2)]
RATES = [(0.0, 0.0), (1.0, -2.0), (-3.0, 0.5), (2.0, 4.0), (0.7, -1.5)]
DAMPING = (0.1, 0.2, 0.3)


class ChainReference:
    """Lagrange's equations of the z-x-z-x chain in its joint angles p (independent code)."""

    def __init__(self, hand, gravity=DEFAULT_GRAVITY):
        self.hand, self.g = hand, np.asarray(gravity, float)

    def rotation(self, p):                  # R_FE: base, then z(a) x(b) z(a) x(b)
        S = rot_z(p[0]) @ rot_x(p[1])
        return self.hand.R_FW @ S @ S

    def omega_columns(self, p):             # angular velocity in F per unit p', joint by joint
        a_axis1 = np.array([0.0, 0.0, 1.0])
        b_axis1 = rot_z(p[0]) @ np.array([1.0, 0.0, 0.0])
        S = rot_z(p[0]) @ rot_x(p[1])
        return self.hand.R_FW @ np.column_stack([a_axis1 + S @ a_axis1, b_axis1 + S @ b_axis1])

    def mass_matrix(self, p):
        R, W = self.rotation(p), self.omega_columns(p)
        r = R @ self.hand.com_E
        Jv = np.column_stack([np.cross(W[:, i], r) for i in range(2)])
        inertia = R @ self.hand.inertia_E @ R.T
        return self.hand.mass * Jv.T @ Jv + W.T @ inertia @ W

    def potential(self, p):
        return -self.hand.mass * self.g @ (self.rotation(p) @ self.hand.com_E)

    @staticmethod
    def euler(R_WE):                        # ZYX: (dev, sup, flex)
        return np.array([np.arctan2(R_WE[1, 0], R_WE[0, 0]), -np.arcsin(R_WE[2, 0]),
                         np.arctan2(R_WE[2, 1], R_WE[2, 2])])

    def euler_of(self, p):
        return self.euler(self.hand.R_FW.T @ self.rotation(p))

    def euler_jacobian(self, p, eps=1e-6):
        return np.column_stack([(self.euler_of(p + eps * e) - self.euler_of(p - eps * e)) / (2 * eps)
                                for e in np.eye(2)])

    def accelerations(self, p, dp, tau, damping, eps=1e-6):
        """p'' under body torques tau and damping (d_rud, d_fe, d_sup) on the Euler rates."""
        M = self.mass_matrix(p)
        dM = [(self.mass_matrix(p + eps * e) - self.mass_matrix(p - eps * e)) / (2 * eps) for e in np.eye(2)]
        # d/dt(M p') - dT/dp = M p'' + sum_k dM/dp_k p'_k p' - 1/2 [p'^T dM/dp_i p']_i
        velocity = sum(dM[k] * dp[k] for k in range(2)) @ dp - 0.5 * np.array([dp @ dM[i] @ dp for i in range(2)])
        dV = np.array([(self.potential(p + eps * e) - self.potential(p - eps * e)) / (2 * eps) for e in np.eye(2)])
        R, W = self.rotation(p), self.omega_columns(p)
        torque = tau[0] * self.hand.R_FW[:, 2] + tau[1] * R[:, 0]   # about base z and hand x
        Phi = self.euler_jacobian(p)
        rates = Phi @ dp                      # (dev, sup, flex)'
        Q = W.T @ torque - Phi.T @ (np.asarray(damping)[[0, 2, 1]] * rates) - dV - velocity
        return np.linalg.solve(M, Q)

    def euler_motion(self, p, dp, ddp, dt=1e-4):
        """(q, q', q'') of the Euler angles dev, flex along p + p' t + p'' t^2 / 2."""
        path = [self.euler_of(p + dp * t + 0.5 * ddp * t * t)[[0, 2]] for t in (-dt, 0.0, dt)]
        return path[1], (path[2] - path[0]) / (2 * dt), (path[2] - 2 * path[1] + path[0]) / dt ** 2


@pytest.mark.parametrize("preset", ["cad", "mannequin"])
def test_split_wrist_accelerations_equal_the_chain_lagrange_equations(preset):
    hand = hand_preset(preset)
    ref = ChainReference(hand, gravity=(0.5, 1.0, -9.80665))
    for (a, b), dp in zip([(0.0, 0.0), (0.15, -0.3), (-0.35, 0.55), (0.2, 0.45)], RATES):
        p, dp = np.array([a, b]), np.array(dp) * 0.5
        tau = np.array([0.3, -0.4])
        ddp = ref.accelerations(p, dp, tau, DAMPING)
        q, dq, ddq_ref = ref.euler_motion(p, dp, ddp)
        ddq = hand.accelerations(q, dq, tau, DAMPING, gravity=(0.5, 1.0, -9.80665))
        assert_allclose(ddq, ddq_ref, rtol=1e-5, atol=1e-4)


def test_split_rotation_is_the_square_of_a_z_x_pair():
    wrist = hand_preset("cad").wrist
    for q in POSES:
        a, b = wrist.half_angles(q)
        S = rot_z(a) @ rot_x(b)
        assert_allclose(S @ S, wrist.rotation(q), atol=1e-14)
        assert_allclose(ChainReference.euler(S @ S)[[0, 2]], q, atol=1e-13)


def test_rates_map_both_ways():
    wrist = hand_preset("cad").wrist
    for q, dq in zip(POSES, RATES):
        dp = wrist.half_angle_rates(q, dq)
        q_back, dq_back, sup = wrist.from_half_angles(wrist.half_angles(q), dp)
        assert_allclose(q_back, q, atol=1e-13)
        assert_allclose(dq_back, dq, atol=1e-12)
        assert_allclose(sup, wrist.supination(q), atol=1e-14)


def test_induced_supination_is_minus_a_quarter_of_dev_times_flex_near_zero():
    wrist = hand_preset("cad").wrist
    for scale in (1e-1, 1e-2):
        dev, flex = 0.7 * scale, -1.1 * scale
        # the next terms are of fourth order
        assert abs(wrist.supination((dev, flex)) + dev * flex / 4) < 0.05 * scale ** 4 + 1e-17


def test_energy_is_conserved_without_damping():
    hand = hand_preset("cad")

    def f(x):
        return np.concatenate([x[2:], hand.accelerations(x[:2], x[2:])])

    x = np.array([0.3, 0.2, 1.5, -2.0])
    energy0 = hand.energy(x[:2], x[2:])
    h = 5e-4
    for _ in range(600):   # 0.3 s of free motion under gravity, RK4
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert abs(hand.energy(x[:2], x[2:]) - energy0) < 1e-9
    assert abs(x[0] - 0.3) > 1e-2   # it moved


def test_mannequin_static_gravity_torque_closed_form():
    # palm down, COM at L/2 along the hand's y axis: V = m g L/2 cos(sup) sin(flex) with
    # sup = sup(dev, flex), so tau = -dV/dq by the chain rule through the induced supination
    hand = hand_preset("mannequin")
    half_length = MANNEQUIN_DIMENSIONS[0] * 1e-3 / 2
    mgl = hand.mass * STANDARD_GRAVITY * half_length
    for q in POSES[1:]:
        sup, grad, _ = hand.wrist.supination_derivatives(q)
        expected = -mgl * (np.array([0.0, np.cos(sup) * np.cos(q[1])]) - np.sin(sup) * np.sin(q[1]) * grad)
        assert_allclose(hand.gravity_torque(np.array(q)), expected, atol=1e-14)


def test_small_angle_limit_is_the_serial_wrist():
    split, serial = hand_preset("cad"), hand_preset("cad", "serial")
    assert_allclose(split.mass_matrix(np.zeros(2)), serial.mass_matrix(np.zeros(2)), atol=1e-16)
    assert_allclose(split.gravity_torque(np.zeros(2)), serial.gravity_torque(np.zeros(2)), atol=1e-16)
    for scale in (1e-2, 1e-3):
        q = np.array([0.6, -0.8]) * scale
        # the two wrists differ by the induced supination, of second order in the angles
        assert np.abs(split.R_FE(q) - serial.R_FE(q)).max() < 0.3 * scale ** 2
        assert np.abs(split.mass_matrix(q) - serial.mass_matrix(q)).max() < 1e-4 * scale
        assert_allclose(split.input_map(q), np.eye(2), atol=0.3 * scale ** 2)


def test_input_map_and_damping_follow_the_euler_rates():
    hand = hand_preset("cad")
    for q in POSES:
        sup, grad, _ = hand.wrist.supination_derivatives(q)
        assert_allclose(hand.input_map(q), [[1.0, -np.sin(sup)], [-np.sin(sup), 1.0]], atol=1e-15)
        dq = np.array([0.4, -0.9])
        # power of the damping = minus the sum of d_i times each Euler rate squared
        rates = np.array([dq[0], grad @ dq, dq[1]])
        assert_allclose(dq @ hand.damping_matrix(q, DAMPING) @ dq, np.dot(np.array(DAMPING)[[0, 2, 1]], rates ** 2),
                        rtol=1e-13)
