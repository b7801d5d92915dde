"""The forearm-wrist plant in Exudyn, stepped one communication (macro) step at a time.

Model: the forearm is the fixed base; an ``ObjectKinematicTree`` in minimal coordinates
``[q_rud, q_fe]`` holds two revolute joints (RUD about z of the wrist base frame, then FE
about the rotated x axis, see ``wrist_model.hand``) and the hand. A massless intermediate
link carries the FE axis. Wrist viscous damping is the tree's joint D-term with zero
velocity offset; the soft end stops are ``CoordinateSpringDamperExt`` limit stops, so all
forces are evaluated in C++ inside every integrator stage (no Python callbacks).

With the TAWE exoskeleton (``with_exoskeleton``) six more joints w1..w6 branch from the
forearm in the same tree and a ``JointGeneric`` closes the loop at the back of the hand
(``wrist_model.tawe``); the initial exo angles are assembled from the wrist angles, with
consistent rates.

Integration: a fixed internal step ``h / ceil(h / internal_step)``, inputs held constant
over the macro step (zero-order hold, as the FMI co-simulation step delivers them).
Forearm only: explicit RK4, chosen over the implicit generalized-alpha solver because the
wrist is not stiff at 1 ms (end stops included: omega*dt < 0.5 for every preset), it needs
no Newton iterations and its energy error is of 4th order. With the closed chain: implicit
generalized-alpha on the index-3 constraints (see ``exudyn_simulation_settings``) at
``h / ceil(h / exo_internal_step)`` (default 2.5 ms), restarted with consistent
accelerations whenever the held torques change, which keeps it second order across the
torque jumps between macro steps (see ``_restart_with_consistent_accelerations``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim_common.contract import FIRST_ORDER
from plant_exudyn.settings import PlantSettings
from wrist_model.hand import HandModel, hand_preset
from wrist_model.tawe import ATTACH_POINT, TAWE_JOINTS, assemble, closure_residual, consistent_rates


@dataclass
class _ExudynHandles:
    system_container: object
    mbs: object
    solver: object
    simulation_settings: object
    node: int
    tree: int


def build_exudyn_model(settings: PlantSettings, hand: HandModel, w0=None, dw0=None):
    """Create the Exudyn system for ``settings`` (not yet assembled into a solver).

    Without the exoskeleton the tree holds the two wrist joints; with it, six more joints
    w1..w6 branch from the forearm (``wrist_model.tawe``) and a ``JointGeneric`` closes the
    loop at the back of the hand. ``w0``, ``dw0``: a consistent initial exoskeleton
    configuration (rad, rad/s). Returns ``(system_container, mbs, node, tree)``; exposed so
    tests can run the very same model through ``mbs.SolveDynamic`` in one continuous run.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.rigidBodyUtilities import HomogeneousTransformation

    exo = TAWE_JOINTS if settings.with_exoskeleton else ()
    n = 2 + len(exo)
    joint_types = [exu.JointType.RevoluteZ, exu.JointType.RevoluteX]
    joint_types += [getattr(exu.JointType, f"Revolute{j.axis.upper()}") for j in exo]
    system_container = exu.SystemContainer()
    mbs = system_container.AddSystem()
    node = mbs.AddNode(eii.NodeGenericODE2(
        numberOfODE2Coordinates=n,
        referenceCoordinates=[0.0] * n,
        initialCoordinates=[settings.q0_rud, settings.q0_fe, *(w0 if exo else ())],
        initialCoordinates_t=[settings.dq0_rud, settings.dq0_fe, *(dw0 if exo else ())]))
    damping = [settings.damping_rud, settings.damping_fe] + [settings.exo_damping] * len(exo)
    tree = mbs.AddObject(eii.ObjectKinematicTree(
        nodeNumber=node,
        jointTypes=joint_types,
        linkParents=[-1, 0] + [2 + j.parent if j.parent >= 0 else -1 for j in exo],
        jointTransformations=exu.Matrix3DList([hand.R_FW, np.eye(3)] + [j.R_offset for j in exo]),
        jointOffsets=exu.Vector3DList([hand.p_W, [0.0, 0.0, 0.0]] + [j.offset for j in exo]),
        linkInertiasCOM=exu.Matrix3DList([np.zeros((3, 3)), hand.inertia_E] + [j.inertia for j in exo]),
        linkCOMs=exu.Vector3DList([[0.0, 0.0, 0.0], hand.com_E] + [j.com for j in exo]),
        linkMasses=[0.0, hand.mass] + [j.mass for j in exo],
        baseOffset=[0.0, 0.0, 0.0],
        gravity=list(settings.gravity),
        jointForceVector=[0.0] * n,
        jointPControlVector=[0.0] * n,
        jointDControlVector=damping,
        jointPositionOffsetVector=[0.0] * n,
        jointVelocityOffsetVector=[0.0] * n))
    if exo:
        attach = mbs.AddMarker(eii.MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=n - 1,
                                                           localPosition=ATTACH_POINT))
        dorsum = mbs.AddMarker(eii.MarkerKinematicTreeRigid(
            objectNumber=tree, linkNumber=1,
            localHT=HomogeneousTransformation(hand.dorsum_R_E, hand.dorsum_p_E)))
        mbs.AddObject(eii.ObjectJointGeneric(markerNumbers=[attach, dorsum], constrainedAxes=[1] * 6))
    if settings.end_stops:
        ground = mbs.AddNode(eii.NodePointGround())
        ground_marker = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
        limits = [(settings.stop_rud_lower, settings.stop_rud_upper),
                  (settings.stop_fe_lower, settings.stop_fe_upper)]
        for coordinate, (lower, upper) in enumerate(limits):
            joint_marker = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=node,
                                                                  coordinate=coordinate))
            contact_state = mbs.AddNode(eii.NodeGenericData(numberOfDataCoordinates=3,
                                                            initialCoordinates=[0.0, 0.0, 0.0]))
            mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamperExt(
                markerNumbers=[ground_marker, joint_marker], nodeNumber=contact_state,
                stiffness=0.0, damping=0.0, useLimitStops=True,
                limitStopsLower=lower, limitStopsUpper=upper,
                limitStopsStiffness=settings.stop_stiffness,
                limitStopsDamping=settings.stop_damping))
    return system_container, mbs, node, tree


def exudyn_simulation_settings(end_time: float, number_of_steps: int, constrained: bool = False):
    """Solver settings shared by the stepped plant and a continuous reference run.

    Unconstrained (forearm only): explicit RK4. Constrained (with the TAWE loop): implicit
    generalized-alpha on the index-3 closure (constraints hold at position level every
    step, so nothing drifts and no projection is needed), spectral radius 0.9 for numerical
    damping of the constraint's high-frequency modes, modified Newton converged well below
    the 1e-9 closure tolerance.
    """
    import exudyn as exu

    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.startTime = 0.0
    ti.endTime = end_time
    ti.numberOfSteps = number_of_steps
    ti.verboseMode = 0
    if constrained:
        ti.solverType = exu.DynamicSolverType.GeneralizedAlpha
        ti.generalizedAlpha.spectralRadius = 0.9
        # measured over 20 s at the default 2.5 ms step: closure errors at most 1.3e-10 m/rad
        # (1e-6: 5.3e-10 at the same cost; 1e-8: 1e-11 at 4 % more)
        ti.newton.relativeTolerance = 1e-7
        ti.newton.absoluteTolerance = 1e-10
        ti.newton.useModifiedNewton = True
        ti.adaptiveStep = False
    else:
        ti.solverType = exu.DynamicSolverType.RK44
        ti.explicit.computeEndOfStepAccelerations = False
    ss.solution.file.write = False
    ss.solution.sensors.writePeriod = 1e12
    ss.show.computationTime = False
    ss.show.statistics = False
    return ss


class WristPlantSimulator:
    """The forearm-wrist plant: ``setup`` at construction, then ``make_step`` per macro step.

    Time follows an integer step counter, ``t = t_base + k*h``, rebased whenever the macro
    step size changes, so long runs accumulate no rounding drift.
    """

    def __init__(self, settings: PlantSettings | None = None, start_time: float = 0.0):
        self.settings = settings if settings is not None else PlantSettings()
        self.settings.validate_or_raise()
        self.hand = hand_preset(self.settings.hand_preset, "serial").scaled(self.settings.mass_scale)
        self._t_base = float(start_time)
        self._k = 0
        self._h = None
        self.with_exoskeleton = self.settings.with_exoskeleton
        self._handles = self._setup()

    def _setup(self) -> _ExudynHandles:
        import exudyn as exu

        w0 = dw0 = None
        if self.with_exoskeleton:
            q0 = np.array([self.settings.q0_rud, self.settings.q0_fe])
            w0 = assemble(self.hand, q0)  # raises ClosureError naming the angles
            dw0 = consistent_rates(self.hand, q0, w0, [self.settings.dq0_rud, self.settings.dq0_fe])
        sc, mbs, node, tree = build_exudyn_model(self.settings, self.hand, w0, dw0)
        mbs.Assemble()
        ss = exudyn_simulation_settings(end_time=1.0, number_of_steps=1, constrained=self.with_exoskeleton)
        solver = exu.MainSolverImplicitSecondOrder() if self.with_exoskeleton else exu.MainSolverExplicit()
        solver.InitializeSolver(mbs, ss)
        return _ExudynHandles(sc, mbs, solver, ss, node, tree)

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return self._t_base + self._k * (self._h or 0.0)

    @property
    def state(self) -> np.ndarray:
        """``[q_rud, q_fe, dq_rud, dq_fe]`` (rad, rad/s)."""
        data = self._handles.mbs.systemData
        return np.concatenate([data.GetODE2Coordinates()[:2], data.GetODE2Coordinates_t()[:2]])

    @property
    def exo_angles(self) -> np.ndarray:
        """Exoskeleton joint angles w1..w6 (rad); empty without the exoskeleton."""
        return np.asarray(self._handles.mbs.systemData.GetODE2Coordinates()[2:])

    def closure_residual(self) -> np.ndarray:
        """Loop-closure error now: position (m, 3) and orientation (rad, 3)."""
        data = self._handles.mbs.systemData
        coordinates = np.asarray(data.GetODE2Coordinates())
        return closure_residual(self.hand, coordinates[:2], coordinates[2:])

    def closure_error(self) -> float:
        """Largest loop-closure error now (m or rad): the closing joint's algebraic
        equations (position and orientation) as Exudyn evaluates them, about 7 us (a tenth
        of ``closure_residual``, which they equal); 0 without the exoskeleton."""
        if not self.with_exoskeleton:
            return 0.0
        hd = self._handles
        hd.solver.ComputeAlgebraicEquations(hd.mbs)
        return float(np.abs(hd.solver.GetSystemResidual()[-hd.solver.GetAEsize():]).max())

    @property
    def step_setting(self) -> str:
        """The setting that bounds the integrator's step: ``internal_step`` (RK4) or, with
        the exoskeleton, ``exo_internal_step`` (generalized-alpha)."""
        return "exo_internal_step" if self.with_exoskeleton else "internal_step"

    def internal_steps(self, h: float) -> int:
        """Number of integrator steps used for a macro step ``h`` (s)."""
        return max(1, math.ceil(h / getattr(self.settings, self.step_setting) - 1e-9))

    def make_step(self, t: float, tau_exo, tau_tremor=(0.0, 0.0), tau_user=(0.0, 0.0),
                  dtau_tremor=(0.0, 0.0)) -> np.ndarray:
        """Integrate from ``time`` to ``t`` (s) with the torques held (N*m, [rud, fe]) and
        return the state at ``t``, ``[q_rud, q_fe, dq_rud, dq_fe]`` (the cores' step protocol,
        ``cosim_common.core``).

        Forearm model: the exoskeleton, tremor and user torques all act at the wrist joints.
        With the exoskeleton, ``tau_exo`` acts at its actuated joints w1 and w2 instead.
        With ``tremor_hold = "first_order"`` the tremor torque ramps as ``tau_tremor + s *
        dtau_tremor`` (N*m/s) over the step: each internal step gets the ramp's value at its
        midpoint (its mean over that step). A step ``t - time`` equal to the previous one
        within 1e-9 of it continues the integer step counter (``t`` itself is not summed).
        """
        h = t - self.time if isinstance(t, (int, float)) else math.nan
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"t must be a finite time after the plant time {self.time:.9g} s, got {t!r}")
        if self._h is not None and abs(h - self._h) <= 1e-9 * self._h:
            h = self._h
        else:  # a new step size: the caller's h, free of the subtraction's last-digit rounding
            h = float(f"{h:.12g}")
        name = self.step_setting
        if h < getattr(self.settings, name) * (1.0 - 1e-12):
            raise ValueError(f"{name} must be in (0, {h:g}] s (not longer than the macro "
                             f"step), got {getattr(self.settings, name)!r}")
        if self._h is None or h != self._h:
            self._t_base, self._k, self._h = self.time, 0, h
        wrist = [float(tau_tremor[i]) + float(tau_user[i]) for i in range(2)]
        t0, t1, n = self.time, self._t_base + (self._k + 1) * h, self.internal_steps(h)
        ramp = (float(dtau_tremor[0]), float(dtau_tremor[1]))
        dt = h / n
        if self.settings.tremor_hold == FIRST_ORDER and ramp != (0.0, 0.0):
            for j in range(n):  # one solve per internal step, at the ramp's midpoint value
                s = (j + 0.5) * dt
                self._solve([wrist[0] + s * ramp[0], wrist[1] + s * ramp[1]], tau_exo,
                            t0 + j * dt, t1 if j == n - 1 else t0 + (j + 1) * dt, 1, dt)
        else:
            self._solve(wrist, tau_exo, t0, t1, n, dt)
        self._k += 1
        return self.state

    def _solve(self, wrist, tau_exo, t_start: float, t_end: float, n: int, dt: float) -> None:
        """Integrate from t_start to t_end (s) in n steps of dt (s) with the joint torques held
        (new torques: the closed chain restarts with consistent accelerations, also at each
        step of a tremor ramp, whose increments would otherwise add a first-order error)."""
        if self.with_exoskeleton:
            torque = wrist + [float(tau_exo[0]), float(tau_exo[1]), 0.0, 0.0, 0.0, 0.0]
        else:
            torque = [wrist[i] + float(tau_exo[i]) for i in range(2)]
        hd = self._handles
        hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", torque)
        if self.with_exoskeleton:
            self._restart_with_consistent_accelerations(t_start)
        it = hd.solver.it
        # the solvers start from their own current time, which only SolveSteps advances
        it.currentTime = it.startTime = t_start
        it.endTime = t_end
        it.numberOfSteps = n
        # the solvers take steps of maxStepSize (clipped to endTime), so set both
        it.initialStepSize = it.maxStepSize = dt
        hd.solver.SolveSteps(hd.mbs, hd.simulation_settings)

    def _restart_with_consistent_accelerations(self, t_start: float) -> None:
        """Restart generalized-alpha from the current state with accelerations consistent
        with the new loads. Its algorithmic accelerations otherwise carry the previous loads
        into the next step, a first-order error at every change of a held torque: over four
        5 ms steps of jumps by up to 3 N*m, 1.7e-3 rad at 2.5 ms and 8e-4 rad at 1 ms against
        the exact reduced model, restarted 2.8e-5 rad at 2.5 ms (tests/unit/test_tawe.py).
        The restart costs about 90 us, fewer internal steps save more."""
        import exudyn as exu

        hd, initial = self._handles, exu.ConfigurationType.Initial
        data = hd.mbs.systemData
        data.SetODE2Coordinates(data.GetODE2Coordinates(), configuration=initial)
        data.SetODE2Coordinates_t(data.GetODE2Coordinates_t(), configuration=initial)
        data.SetAECoordinates(data.GetAECoordinates(), configuration=initial)
        data.SetDataCoordinates(data.GetDataCoordinates(), configuration=initial)
        hd.solver.it.currentTime = hd.solver.it.startTime = t_start
        hd.solver.InitializeSolverInitialConditions(hd.mbs, hd.simulation_settings)

    def energy(self) -> float:
        """Mechanical energy of the hand (J): kinetic plus gravity potential."""
        x = self.state
        return self.hand.energy(x[:2], x[2:], self.settings.gravity)
