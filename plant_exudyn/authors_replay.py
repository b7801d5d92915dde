"""Replay of the thesis authors' saved simulation runs through our plant (``tremorsim
validate-authors PATH``).

The authors' public repository (``SubhamSS/Tremor-Suppressing-Exoskeleton``) keeps its 60 s
runs in ``Data/``: a state record and an input record per run, one column per 2 ms step
(the state at t_i, the inputs held over [t_i, t_i+1]). It carries no licence, so nothing of
it is copied here: the files are read from the user's checkout at run time.

* forearm runs: state rows ``[dev, flex, sup]`` and their rates, input rows 1-2 the body
  torques about the wrist base's z axis and the hand's x axis (N*m);
* TAWE runs: state rows ``[dev, flex, sup, w1..w6]`` and their rates, input rows 1-2 the
  body torques on the hand, rows 3-4 the actuator torques at w1, w2.

Two checks per run and wrist kinematics:

* open-loop replay: from the recorded state at the start of each window, our plant
  (``WristPlantSimulator``, macro step = their 2 ms step, their inputs held) runs open loop;
  the largest angle error against the record within the first 0.1, 0.5 and 1 s, median and
  worst over the windows, per axis;
* inverse dynamics: on each recorded 2 ms interval, the generalized force our analytic
  model needs for the recorded motion (accelerations from the recorded rates, state at the
  interval's midpoint) minus the one the recorded inputs give: its RMS per axis (N*m).

Their records do not keep the split constraint exactly: their generated constraint-derivative
term is twice the exact one, so their supination drifts off ``sup(dev, flex)`` (by up to
2 mrad; ``supination_drift_rms``). We do not copy that. To tell that drift from a model
difference, the split-wrist row also gives the inverse-dynamics residual on their recorded
supination (``torque_rms_recorded_sup``): the open tree with ``sup`` as a coordinate of its
own (``FreeSupinationTree``), at the recorded ``dev, sup, flex`` (and ``w1..w6``), projected on
the null space of the constraints' Jacobian there. The projection removes every force along
the constraints (their Lagrange multipliers and any constraint stabilisation), so what is
left is the rigid-body physics of the two models, not the kinematic drift.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wrist_model.hand import HandModel
from wrist_model.tawe import EXO_DAMPING, attach_jacobian, point_jacobian
from wrist_model.tawe_dynamics import OpenTree, exo_bodies
from wrist_model.wrist_kinematics import WristKinematics

FOREARM_RUNS = ("arm_no_trem",)
TAWE_RUNS = ("tawe_traj_track_no_trem", "zero_track_TAWE_MPC", "zero_track_TAWE_PD", "zero_track_bmflc")
HORIZONS = (0.1, 0.5, 1.0)   # s


class AuthorsDataError(ValueError):
    """The checkout does not hold the expected run files."""


@dataclass
class Run:
    """One saved run: times (s), states and inputs (one row per step), whether it has the TAWE."""

    name: str
    step: float
    states: np.ndarray
    inputs: np.ndarray
    with_exoskeleton: bool

    @property
    def q(self) -> np.ndarray:
        return self.states[:, :2]

    @property
    def dq(self) -> np.ndarray:
        n = self.states.shape[1] // 2
        return self.states[:, n:n + 2]


@dataclass
class RunResult:
    """Residual tables of one run for one wrist kinematics."""

    run: str
    kinematics: str
    replay: dict = field(default_factory=dict)     # horizon -> (median [rud, fe], worst [rud, fe]) rad
    torque_rms: np.ndarray = None                  # N*m per axis
    input_rms: np.ndarray = None                   # N*m per axis (the recorded wrist-side inputs)
    torque_rms_recorded_sup: np.ndarray = None     # N*m per axis, split wrist only (see the module docstring)
    supination_drift_rms: float = math.nan         # rad: recorded sup minus sup(dev, flex), split wrist only
    windows: int = 0


def authors_gravity(checkout: Path) -> float:
    """The authors' gravitational acceleration (m/s^2), the first entry of their system
    parameters in ``Arm_Parameters.m``."""
    text = (checkout / "Arm_Parameters.m").read_text(errors="replace")
    match = re.search(r"P_Sys_Val\s*=\s*\[\s*([-+0-9.eE]+)", text)
    if not match:
        raise AuthorsDataError(f"{checkout / 'Arm_Parameters.m'}: no system parameter vector P_Sys_Val")
    return float(match.group(1))


def load_run(checkout: Path, name: str, step: float = 0.002) -> Run:
    """Read ``Data/<name>.mat`` and ``Data/<name>_inp.mat`` from the checkout."""
    from scipy.io import loadmat

    paths = [checkout / "Data" / f"{name}.mat", checkout / "Data" / f"{name}_inp.mat"]
    missing = [str(p) for p in paths if not p.exists()]
    if missing:
        raise AuthorsDataError(f"missing run files: {', '.join(missing)} (PATH must be a checkout of the "
                               "authors' repository)")
    states = np.asarray(loadmat(paths[0])["simStateData"], dtype=float).T
    inputs = np.asarray(loadmat(paths[1])["simInputData"], dtype=float).T
    if states.shape[1] not in (6, 18) or len(states) != len(inputs):
        raise AuthorsDataError(f"{name}: unexpected record shapes {states.shape}, {inputs.shape}")
    return Run(name, step, states, inputs, with_exoskeleton=states.shape[1] == 18)


def plant_settings(run: Run, kinematics: str, gravity: float, k: int):
    """Plant settings that start from the recorded state at step k (no end stops: the
    authors' model has none)."""
    from plant_exudyn.settings import PlantSettings

    q, dq = run.q[k], run.dq[k]
    return PlantSettings(hand_preset="cad", wrist_kinematics=kinematics, with_exoskeleton=run.with_exoskeleton,
                         gravity_z=-gravity, end_stops=False, exo_internal_step=run.step,
                         q0_rud=float(q[0]), q0_fe=float(q[1]), dq0_rud=float(dq[0]), dq0_fe=float(dq[1]))


def _wrist_and_exo_inputs(run: Run, k: int):
    u = run.inputs[k]
    if run.with_exoskeleton:
        return (u[2], u[3]), (u[0], u[1])    # exo at w1, w2; body torques on the hand
    return (u[0], u[1]), (0.0, 0.0)


def replay_windows(run: Run, kinematics: str, gravity: float, windows: int) -> dict:
    """Largest angle error per window within each horizon: ``{horizon: (n_windows, 2)}``."""
    from plant_exudyn.simulator import WristPlantSimulator

    length = int(round(max(HORIZONS) / run.step))
    starts = np.linspace(0, len(run.states) - length - 1, windows).astype(int)
    errors = {h: [] for h in HORIZONS}
    for k0 in starts:
        plant = WristPlantSimulator(plant_settings(run, kinematics, gravity, k0))
        worst = np.zeros((length, 2))
        for j in range(length):
            exo, wrist = _wrist_and_exo_inputs(run, k0 + j)
            state = plant.make_step(plant.time + run.step, exo, wrist)
            worst[j] = np.abs(state[:2] - run.q[k0 + j + 1])
        for h in HORIZONS:
            errors[h].append(worst[:int(round(h / run.step))].max(axis=0))
    return {h: np.array(v) for h, v in errors.items()}


def inverse_dynamics_residual(run: Run, kinematics: str, gravity: float, stride: int):
    """Per recorded interval (every ``stride``-th): generalized force needed for the recorded
    motion minus the recorded inputs' (N*m, (n, 2)), and the inputs' generalized forces."""
    from wrist_model.hand import hand_preset

    hand = hand_preset("cad", kinematics)
    g = (0.0, 0.0, -gravity)
    h = run.step
    damping = (0.1, 0.1, 0.1)
    rows = range(0, len(run.states) - 1, stride)
    residual, applied = [], []
    if run.with_exoskeleton:
        from wrist_model.tawe import assemble
        from wrist_model.tawe_dynamics import TaweReducedModel

        model = TaweReducedModel(hand, g, damping, 0.05)
        w = None
    for k in rows:
        q = 0.5 * (run.q[k] + run.q[k + 1])
        dq = 0.5 * (run.dq[k] + run.dq[k + 1])
        ddq = (run.dq[k + 1] - run.dq[k]) / h
        exo, wrist = _wrist_and_exo_inputs(run, k)
        if run.with_exoskeleton:
            w = assemble(hand, q, w)
            M_r, f_r, J_uT = model.reduced(q, dq, w, wrist, (0.0, 0.0))
            force = J_uT @ np.asarray(exo, float)
            residual.append(M_r @ ddq - f_r - force)
            applied.append(force + hand.input_map(q) @ np.asarray(wrist, float))
        else:
            M, dM = hand.mass_matrix_derivatives(q)
            force = hand.input_map(q) @ np.asarray(exo, float)
            needed = (M @ ddq + hand.velocity_terms(q, dq, dM) + hand.damping_matrix(q, damping) @ dq
                      - hand.gravity_torque(q, g))
            residual.append(needed - force)
            applied.append(force)
    return np.array(residual), np.array(applied)


@dataclass(frozen=True)
class FreeSupinationTree(OpenTree):
    """The authors' open tree with the supination as a coordinate of its own:
    ``theta = [dev, sup, flex]``, then ``w1..w6`` with the exoskeleton (rad). The hand turns
    about the wrist joint centre by ``R_FW Rz(dev) Ry(sup) Rx(flex)``; the split constraint
    and the TAWE closure are left to ``constraint_jacobian``."""

    hand: HandModel
    gravity: tuple[float, float, float]
    with_exoskeleton: bool

    def _hand_motion(self, theta):
        dev, sup, flex = (float(a) for a in theta[:3])
        R = self.hand.R_FW @ self.hand.wrist.rotation((dev, flex), sup=sup)
        return R, self.hand.R_FW @ WristKinematics.euler_axes(dev, sup)[0]

    def bodies(self, theta):
        """The hand, then the exo links: (mass, inertia about the COM in F, J_v, J_omega,
        COM position), the Jacobians 3x3 or 3x9."""
        theta = np.asarray(theta, dtype=float)
        R, axes = self._hand_motion(theta)
        J_omega = np.zeros((3, len(theta)))
        J_omega[:, :3] = axes
        r = R @ self.hand.com_E
        bodies = [(self.hand.mass, R @ self.hand.inertia_E @ R.T, np.cross(J_omega.T, r).T, J_omega,
                   self.hand.p_W + r)]
        if self.with_exoskeleton:
            bodies += exo_bodies(theta[3:], 3)
        return bodies

    def body_torque_forces(self, theta, tau) -> np.ndarray:
        """Generalized forces of the body torques ``tau = [about the base z axis, about the
        hand's x axis]`` (N*m)."""
        R, axes = self._hand_motion(theta)
        torque = self.hand.R_FW[:, 2] * tau[0] + R[:, 0] * tau[1]
        forces = np.zeros(len(theta))
        forces[:3] = axes.T @ torque
        return forces

    def projected_residual(self, theta, dtheta, ddtheta, body_torques, actuator_torques=None,
                           wrist_damping: float = 0.1, exo_damping: float = EXO_DAMPING) -> np.ndarray:
        """``N^T (M theta'' + c + D theta' - gravity - applied)`` (N*m, 2) with N the null
        space of ``constraint_jacobian(theta)`` in coordinates along dev and flex: the
        generalized force along the constrained motion that the applied torques (body
        torques on the hand; actuator torques at w1, w2) leave unexplained. D: viscous
        damping on the three Euler rates and the exo joints (N*m*s/rad)."""
        theta, dtheta = np.asarray(theta, float), np.asarray(dtheta, float)
        bodies = self.bodies(theta)
        damping = np.full(len(theta), exo_damping)
        damping[:3] = wrist_damping
        unbalanced = (self.mass_matrix(theta, bodies) @ np.asarray(ddtheta, float) + self.coriolis(theta, dtheta)
                      + damping * dtheta - self.gravity_forces(theta, bodies)
                      - self.body_torque_forces(theta, body_torques))
        if actuator_torques is not None:
            unbalanced[3:5] -= np.asarray(actuator_torques, float)
        return self.constrained_directions(theta).T @ unbalanced

    def constrained_directions(self, theta) -> np.ndarray:
        """N (3x2 or 9x2): the null space of ``constraint_jacobian(theta)``, the columns the
        rates of unit dev' and of unit flex'."""
        from scipy.linalg import null_space

        N = null_space(self.constraint_jacobian(theta))
        return N @ np.linalg.inv(N[[0, 2]])

    def constraint_jacobian(self, theta) -> np.ndarray:
        """Rows: the split constraint's gradient, then (with the exoskeleton) the closure
        frame's velocity and angular velocity, exo side minus hand side (1x3 or 7x9)."""
        theta = np.asarray(theta, dtype=float)
        G = np.zeros((7 if self.with_exoskeleton else 1, len(theta)))
        G[0, :3] = WristKinematics.split_constraint_gradient(*theta[:3])
        if self.with_exoskeleton:
            R, axes = self._hand_motion(theta)
            G[1:, :3] = -point_jacobian(axes.T, R @ self.hand.dorsum_p_E)
            G[1:, 3:] = attach_jacobian(theta[3:])
        return G


def recorded_supination_residual(run: Run, gravity: float, stride: int) -> np.ndarray:
    """Per recorded interval (every ``stride``-th): the inverse-dynamics residual on the
    recorded ``dev, sup, flex`` (and ``w``), projected on the constraints' null space and
    expressed along dev and flex (N*m, (n, 2)); see the module docstring."""
    from wrist_model.hand import hand_preset

    tree = FreeSupinationTree(hand_preset("cad", "split"), (0.0, 0.0, -gravity), run.with_exoskeleton)
    n = run.states.shape[1] // 2
    order = [0, 2, 1] + list(range(3, n))      # their [dev, flex, sup, w..] -> [dev, sup, flex, w..]
    theta_all, rate_all = run.states[:, :n][:, order], run.states[:, n:][:, order]
    h = run.step
    residual = []
    for k in range(0, len(run.states) - 1, stride):
        u = run.inputs[k]
        residual.append(tree.projected_residual(
            0.5 * (theta_all[k] + theta_all[k + 1]), 0.5 * (rate_all[k] + rate_all[k + 1]),
            (rate_all[k + 1] - rate_all[k]) / h, u[:2], u[2:4] if run.with_exoskeleton else None))
    return np.array(residual)


def supination_drift(run: Run) -> np.ndarray:
    """Recorded supination minus the split constraint's ``sup(dev, flex)`` per record (rad)."""
    split = WristKinematics("split")
    return run.states[:, 2] - np.array([split.supination(q) for q in run.q])


def validate_run(run: Run, kinematics: str, gravity: float, windows: int, stride: int) -> RunResult:
    errors = replay_windows(run, kinematics, gravity, windows)
    residual, applied = inverse_dynamics_residual(run, kinematics, gravity, stride)
    result = RunResult(run.name, kinematics, windows=windows)
    for h, e in errors.items():
        result.replay[h] = (np.median(e, axis=0), e.max(axis=0))
    result.torque_rms = np.sqrt(np.mean(residual ** 2, axis=0))
    result.input_rms = np.sqrt(np.mean(applied ** 2, axis=0))
    if kinematics == "split":
        recorded = recorded_supination_residual(run, gravity, stride)
        result.torque_rms_recorded_sup = np.sqrt(np.mean(recorded ** 2, axis=0))
        result.supination_drift_rms = float(np.sqrt(np.mean(supination_drift(run) ** 2)))
    return result


def format_results(results: list[RunResult]) -> str:
    """The residual tables: one row per run and kinematics."""
    head = ["run", "wrist"] + [f"{h:g} s median / worst (rad) RUD | FE" for h in HORIZONS] + \
           ["inv. dyn. RMS (N*m) RUD | FE", "on their recorded sup RUD | FE", "their sup drift RMS (rad)",
            "input RMS RUD | FE"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        cells = [r.run, r.kinematics]
        for h in HORIZONS:
            median, worst = r.replay[h]
            cells.append(f"{median[0]:.1e} / {worst[0]:.1e} | {median[1]:.1e} / {worst[1]:.1e}")
        cells.append(f"{r.torque_rms[0]:.2e} | {r.torque_rms[1]:.2e}")
        if r.torque_rms_recorded_sup is None:
            cells += ["- | -", "-"]
        else:
            cells.append(f"{r.torque_rms_recorded_sup[0]:.2e} | {r.torque_rms_recorded_sup[1]:.2e}")
            cells.append(f"{r.supination_drift_rms:.1e}")
        cells.append(f"{r.input_rms[0]:.3f} | {r.input_rms[1]:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def validate_authors(checkout: Path, runs=FOREARM_RUNS + TAWE_RUNS, kinematics=("split", "serial"),
                     windows: int = 20, stride: int = 10, progress=None) -> list[RunResult]:
    """Every run through the plant with each wrist kinematics (see the module docstring)."""
    checkout = Path(checkout)
    if not checkout.is_dir():
        raise AuthorsDataError(f"no such directory: {checkout}")
    if windows < 1 or stride < 1:
        raise ValueError(f"windows and stride must be >= 1, got {windows}, {stride}")
    gravity = authors_gravity(checkout)
    results = []
    for name in runs:
        run = load_run(checkout, name)
        for kin in kinematics:
            results.append(validate_run(run, kin, gravity, windows, stride))
            if progress:
                progress(results[-1])
    return results


def replay_aim_met(result: RunResult) -> bool:
    """The aim: median 0.1 s error <= 1e-4 rad, worst <= 1e-3 rad, torque residual <= 3e-4 N*m RMS."""
    median, worst = result.replay[0.1]
    return bool(median.max() <= 1e-4 and worst.max() <= 1e-3 and result.torque_rms.max() <= 3e-4
                and math.isfinite(float(result.torque_rms.max())))
