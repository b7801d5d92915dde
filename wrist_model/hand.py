"""Rigid-body data and kinematics of the hand on the 2-DOF wrist (pure numpy, no Exudyn).

Frames and conventions (the authors' model, reference document section 1):

* Forearm frame F (IMU1): fixed, x across the forearm (to the right for a right arm),
  y along the forearm towards the hand, z up; the palm faces down. Gravity is given in F,
  default ``(0, 0, -9.80665)`` m/s^2. Pointing the forearm elsewhere = rotating gravity.
* Wrist base frame W: rotation ``R_FW`` and origin ``p_W`` in F.
* RUD joint (proximal): rotation about z of W by ``q_rud``. Positive = radial deviation
  (the hand of a right arm turns towards the thumb), negative = ulnar deviation.
* FE joint (distal): rotation about x of the RUD-rotated frame by ``q_fe``. Positive =
  extension (the back of the hand rises when the palm faces down), negative = flexion.
  So gravity pulls a palm-down hand towards flexion (negative ``q_fe``).
* Distal frame E: ``R_FE(q) = R_FW R_WE(q)``, origin ``p_W``; ``R_WE`` follows the wrist's
  kinematics (``wrist_model.wrist_kinematics``): ``Rz(q_rud) Ry(sup) Rx(q_fe)`` with the
  induced supination ``sup`` of the authors' split wrist (``kinematics = "split"``, the
  default: the rotation divided evenly between radiocarpal and midcarpal z-x pairs), or
  ``sup = 0`` for the serial RUD-then-FE joint pair (``kinematics = "serial"``). The hand's
  centre of mass ``com_E`` and its inertia about the centre of mass ``inertia_E`` are given in E.
* Torques on the hand are body torques (N*m): RUD about the base z axis, FE about the hand's
  x axis, positive in the positive angle directions above; for the serial wrist these are
  its joint torques.

Pronation-supination is not actuated (thesis assumption A3); the split wrist's is induced
by its kinematics. All values in SI units.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from wrist_model.wrist_kinematics import WRIST_KINEMATICS, WristKinematics, check_kinematics

STANDARD_GRAVITY = 9.80665  # m/s^2
DEFAULT_GRAVITY = (0.0, 0.0, -STANDARD_GRAVITY)  # m/s^2 in the forearm frame (palm down)
WRIST_DAMPING = 0.1  # N*m*s/rad: the wrist's viscous damping about each axis (reference document)
# the wrist's range of motion (thesis 3.2.2, after its ref. [79]), rad: RUD ulnar 45 deg to
# radial 25 deg, FE flexion 75 deg to extension 75 deg; the controller's soft state bounds and
# the box every generated tracking reference stays in
RANGE_OF_MOTION = {"rud": (-0.79, 0.44), "fe": (-1.31, 1.31)}


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ypr(rx: float, ry: float, rz: float) -> np.ndarray:
    """The authors' ``ypr(rx, ry, rz) = Rz(rz) Ry(ry) Rx(rx)`` (angles in rad)."""
    return rot_z(rz) @ rot_y(ry) @ rot_x(rx)


@dataclass(frozen=True)
class HandModel:
    """Mass properties of the hand and the placement of the wrist axes.

    Attributes:
        name: preset name.
        mass: hand mass (kg).
        com_E: centre of mass in the distal frame E (m).
        inertia_E: inertia tensor about the centre of mass, in E (kg*m^2).
        R_FW: rotation of the wrist base frame W in the forearm frame F.
        p_W: wrist joint centre in F (m); both axes pass through it.
        dorsum_p_E, dorsum_R_E: the frame on the back of the hand (the authors' IMU2, where
            the TAWE exoskeleton attaches), as origin and rotation in E.
        description: where the numbers come from.
        kinematics: ``split`` (the authors' wrist) or ``serial`` (``wrist_model.wrist_kinematics``).
    """

    name: str
    mass: float
    com_E: np.ndarray
    inertia_E: np.ndarray
    R_FW: np.ndarray
    p_W: np.ndarray
    dorsum_p_E: np.ndarray
    dorsum_R_E: np.ndarray
    description: str = ""
    kinematics: str = "split"

    def __post_init__(self):
        check_kinematics(self.kinematics)

    @property
    def wrist(self) -> WristKinematics:
        """The kinematics of the wrist's rotation."""
        return _WRISTS[self.kinematics]

    def with_kinematics(self, kinematics: str) -> "HandModel":
        """Same hand on the ``split`` or the ``serial`` wrist."""
        return replace(self, kinematics=kinematics)

    def scaled(self, mass_scale: float) -> "HandModel":
        """Same geometry, mass and inertia multiplied by ``mass_scale`` (-)."""
        return replace(self, mass=self.mass * mass_scale, inertia_E=self.inertia_E * mass_scale)

    def R_FE(self, q: np.ndarray) -> np.ndarray:
        """Rotation of the distal frame E in F for wrist angles ``q = [q_rud, q_fe]`` (rad)."""
        return self.R_FW @ self.wrist.rotation(q)

    def axes(self, q: np.ndarray) -> np.ndarray:
        """The hand's angular velocity in F per unit ``q'`` (3x2); for the serial wrist the
        unit joint axes ``[a_rud, a_fe]``."""
        return self.R_FW @ self.wrist.angular_jacobian(q)

    def supination(self, q) -> float:
        """The induced supination (rad); 0 on the serial wrist."""
        return self.wrist.supination(q)

    def input_map(self, q) -> np.ndarray:
        """Generalized forces per body torque ``[tau_rud, tau_fe]`` (2x2, see the module docstring)."""
        return self.wrist.input_map(q)

    def damping_matrix(self, q, damping) -> np.ndarray:
        """``D(q)`` (2x2, N*m*s/rad) for viscous damping ``(d_rud, d_fe, d_sup)`` on the
        Euler rates (``d_sup`` acts on the split wrist's induced supination only)."""
        return self.wrist.damping_matrix(q, damping)

    def dorsum_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Origin (m) and rotation of the back-of-hand frame in F."""
        R = self.R_FE(q)
        return self.p_W + R @ self.dorsum_p_E, R @ self.dorsum_R_E

    def com_offset(self, q: np.ndarray) -> np.ndarray:
        """Centre of mass relative to the wrist joint centre, in F (m)."""
        return self.R_FE(q) @ self.com_E

    def jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Angular and centre-of-mass velocity Jacobians (3x2 each) in F."""
        J_w = self.axes(q)
        r = self.com_offset(q)
        J_v = np.column_stack([np.cross(J_w[:, i], r) for i in range(2)])
        return J_w, J_v

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space mass matrix M(q) (kg*m^2)."""
        J_w, J_v = self.jacobians(q)
        R = self.R_FE(q)
        inertia_F = R @ self.inertia_E @ R.T
        return self.mass * J_v.T @ J_v + J_w.T @ inertia_F @ J_w

    def gravity_torque(self, q: np.ndarray, gravity=DEFAULT_GRAVITY) -> np.ndarray:
        """Joint torques that gravity exerts on the hand (N*m); holding needs the negative."""
        _, J_v = self.jacobians(q)
        return J_v.T @ (self.mass * np.asarray(gravity, dtype=float))

    def holding_torque(self, q, gravity=DEFAULT_GRAVITY) -> np.ndarray:
        """Body torques ``[tau_rud, tau_fe]`` (N*m) that hold the hand at rest at q against
        gravity: ``B(q) tau = -tau_g(q)``."""
        return -np.linalg.solve(self.input_map(q), self.gravity_torque(q, gravity))

    def inertia_about_joint(self) -> np.ndarray:
        """Inertia about the wrist joint centre, in E (kg*m^2, parallel-axis theorem)."""
        c = np.asarray(self.com_E, dtype=float)
        return self.inertia_E + self.mass * (c @ c * np.eye(3) - np.outer(c, c))

    def mass_matrix_derivatives(self, q) -> tuple[np.ndarray, np.ndarray]:
        """``(M 2x2, dM 2x2x2)`` with ``dM[:, :, k] = dM/dq_k`` (kg*m^2 per rad), analytic:
        ``M = J_b^T K J_b`` with the body angular-velocity Jacobian ``J_b = R_WE^T J_w`` and
        ``K`` the inertia about the joint centre."""
        wrist = self.wrist
        derivatives = wrist.supination_derivatives(q)
        J, dJ = wrist.angular_jacobian_derivatives(q, derivatives)
        R = wrist.rotation(q, derivatives[0])
        K = self.inertia_about_joint()
        J_b = R.T @ J
        M = J_b.T @ K @ J_b
        dM = np.empty((2, 2, 2))
        for k in range(2):
            # d(R^T)/dq_k = -R^T [J_k]x
            wx, wy, wz = J[:, k]
            dJ_b = R.T @ (dJ[:, :, k] - np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]]) @ J)
            dM[:, :, k] = dJ_b.T @ K @ J_b + J_b.T @ K @ dJ_b
        return M, dM

    def velocity_terms(self, q, dq, dM=None) -> np.ndarray:
        """Coriolis and centripetal torques ``c(q, q')`` (N*m): Christoffel symbols of M
        (``dM``: ``mass_matrix_derivatives(q)[1]`` if known)."""
        dM = self.mass_matrix_derivatives(q)[1] if dM is None else dM
        dq = np.asarray(dq, dtype=float)
        christoffel = 0.5 * (dM + dM.transpose(0, 2, 1) - dM.transpose(2, 0, 1))
        return np.einsum("ijk,j,k->i", christoffel, dq, dq)

    def accelerations(self, q, dq, tau=(0.0, 0.0), damping=(0.0, 0.0, 0.0),
                      gravity=DEFAULT_GRAVITY) -> np.ndarray:
        """Wrist accelerations ``q''`` (rad/s^2) under body torques ``tau`` (N*m), viscous
        ``damping`` (d_rud, d_fe, d_sup) on the Euler rates and gravity (m/s^2):
        ``M q'' = B tau - D q' - c + tau_g``."""
        dq = np.asarray(dq, dtype=float)
        M, dM = self.mass_matrix_derivatives(q)
        rhs = (self.input_map(q) @ np.asarray(tau, dtype=float) - self.damping_matrix(q, damping) @ dq
               - self.velocity_terms(q, dq, dM) + self.gravity_torque(q, gravity))
        return np.linalg.solve(M, rhs)

    def energy(self, q: np.ndarray, dq: np.ndarray, gravity=DEFAULT_GRAVITY) -> float:
        """Kinetic plus gravitational potential energy (J), zero potential at the joint centre."""
        dq = np.asarray(dq, dtype=float)
        kinetic = 0.5 * dq @ self.mass_matrix(q) @ dq
        potential = -self.mass * np.dot(np.asarray(gravity, dtype=float), self.com_offset(q))
        return float(kinetic + potential)

    def energy_of_motion(self, R_WE, omega_W, gravity=DEFAULT_GRAVITY) -> float:
        """The same energy (J) from the hand's rotation in W and its angular velocity in W
        (rad/s): valid at any pose, also where the Euler angles are singular."""
        omega_E = np.asarray(R_WE).T @ np.asarray(omega_W, dtype=float)
        kinetic = 0.5 * omega_E @ self.inertia_about_joint() @ omega_E
        potential = -self.mass * np.dot(np.asarray(gravity, dtype=float), self.R_FW @ np.asarray(R_WE) @ self.com_E)
        return float(kinetic + potential)


# --- presets ---------------------------------------------------------------------------

MM = 1e-3
_CAD_R_FW = ypr(np.radians(-10.0), np.radians(15.0), np.radians(5.0))
_CAD_P_W = np.array([-6.28, 70.0, -41.0]) * MM
_R_HAND = ypr(0.0, 0.0, np.radians(-10.0))  # distal frame E -> hand frame IMU2


_L12 = -_R_HAND @ (np.array([11.76, -60.87, -27.98]) * MM)  # E origin -> IMU2, in E (CAD)


def _cad_hand() -> HandModel:
    """The authors' CAD hand (reference section 1): frames IMU1 -> wrist -> IMU2 -> COM."""
    l12 = _L12
    com_imu2 = np.array([-15.38, 16.49, -28.05]) * MM          # IMU2 -> COM, in IMU2
    mass = 0.656
    xx, xy, xz, yy, yz, zz = 2.259e-3, -5.823e-4, 1.027e-4, 1.430e-3, 2.206e-4, 3.354e-3
    inertia_imu2 = mass * np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return HandModel(
        name="cad", mass=mass,
        com_E=l12 + _R_HAND @ com_imu2,
        inertia_E=_R_HAND @ inertia_imu2 @ _R_HAND.T,
        R_FW=_CAD_R_FW, p_W=_CAD_P_W, dorsum_p_E=l12, dorsum_R_E=_R_HAND,
        description="CAD hand of the TAWE authors: 0.656 kg, tilted wrist base ypr(-10, 15, 5) deg",
    )


# Thesis Table 3.1 (mm): length along the forearm, breadth across, depth vertical.
MANNEQUIN_DIMENSIONS = (97.875, 81.69, 40.105)
MANNEQUIN_MASS = 0.400  # kg
PERCENTILE_DIMENSIONS = {
    "p5_female": (83.45, 68.78, 32.62),
    "p95_male": (115.69, 94.4, 47.82),
}


def cuboid_hand(name: str, length_mm: float, breadth_mm: float, depth_mm: float,
                mass: float, description: str) -> HandModel:
    """Uniform cuboid hand, wrist joint at the centre of its proximal face, axes aligned with
    the forearm frame (W = F rotated by nothing), palm down."""
    L, B, D = length_mm * MM, breadth_mm * MM, depth_mm * MM
    inertia = mass / 12.0 * np.diag([L**2 + D**2, B**2 + D**2, L**2 + B**2])
    # the back-of-hand frame where it is on the CAD hand at the zero pose, so an attached
    # exoskeleton closes at the same place whatever the hand
    return HandModel(name=name, mass=mass, com_E=np.array([0.0, L / 2.0, 0.0]),
                     inertia_E=inertia, R_FW=np.eye(3), p_W=_CAD_P_W,
                     dorsum_p_E=_CAD_R_FW @ _L12, dorsum_R_E=_CAD_R_FW @ _R_HAND,
                     description=description)


def _mannequin_density() -> float:
    L, B, D = (d * MM for d in MANNEQUIN_DIMENSIONS)
    return MANNEQUIN_MASS / (L * B * D)


def _cuboid_preset(name: str) -> HandModel:
    if name == "mannequin":
        return cuboid_hand(name, *MANNEQUIN_DIMENSIONS, MANNEQUIN_MASS,
                           "thesis mannequin: uniform 400 g cuboid 97.875 x 81.69 x 40.105 mm")
    dims = PERCENTILE_DIMENSIONS[name]
    mass = _mannequin_density() * np.prod([d * MM for d in dims])
    return cuboid_hand(name, *dims, float(mass),
                       f"thesis Table 3.1 {name} dimensions at the mannequin's density "
                       f"({mass / MANNEQUIN_MASS:.1%} of its mass)")


HAND_PRESETS = ("cad", "mannequin", "p5_female", "p95_male")
_WRISTS = {name: WristKinematics(name) for name in WRIST_KINEMATICS}


def hand_preset(name: str, kinematics: str = "split") -> HandModel:
    """Return the named hand preset (one of ``HAND_PRESETS``) on the ``split`` (default) or
    ``serial`` wrist."""
    check_kinematics(kinematics)
    if name == "cad":
        return _cad_hand().with_kinematics(kinematics)
    if name in ("mannequin", *PERCENTILE_DIMENSIONS):
        return _cuboid_preset(name).with_kinematics(kinematics)
    raise ValueError(f"hand_preset must be one of {', '.join(HAND_PRESETS)}, got {name!r}")
