"""The forearm-wrist plant in Exudyn, stepped one communication (macro) step at a time.

Model: the forearm is the fixed base; an ``ObjectKinematicTree`` holds the wrist joints
and the hand (``wrist_model.hand``, ``wrist_model.wrist_kinematics``).

* ``wrist_kinematics = "split"`` (the authors' wrist): four revolute joints z, x, z, x
  (radiocarpal and midcarpal pairs, massless links between them) with coordinates
  ``[a, b, a', b']`` and two ``CoordinateConstraint`` s ``a' = a``, ``b' = b``, so the hand
  turns by ``(Rz(a) Rx(b))^2``. The outputs are the Euler angles dev, flex of that rotation
  and their rates, plus the induced supination. The wrist torques are body torques on the
  hand (``LoadTorqueVector``: RUD about the base z axis, FE body-fixed about the hand's x
  axis). Damping acts on the three Euler rates: ``D_p = Phi^T D(q) Phi`` in the joint
  coordinates (``Phi = dq/dp``), an ``ObjectGenericODE2`` damping matrix set at each macro
  step from the configuration predicted at its midpoint (what that leaves out is of third
  order in h per step: against the exact model 4e-6 rad/s over one 5 ms step at 1 rad/s
  and 100 rad/s^2, up to 1e-3 rad/s under 3 N*m on the light mannequin). The soft end stops act on a, b at half the
  stop angles (exact where the other angle is zero, dev ~ 2a and flex ~ 2b), with four
  times the stop stiffness and damping (the same torque per Euler angle near there).
  Constrained, so integrated by generalized-alpha (below) like the TAWE.
* ``serial``: two revolute joints in minimal coordinates ``[q_rud, q_fe]`` (RUD about z of
  the wrist base frame, then FE about the rotated x axis); joint torques; damping is the
  tree's joint D-term; soft end stops are ``CoordinateSpringDamperExt`` limit stops, so all
  forces are evaluated in C++ inside every integrator stage (no Python callbacks).

With the TAWE exoskeleton (``with_exoskeleton``) six more joints w1..w6 branch from the
forearm in the same tree and a ``JointGeneric`` closes the loop at the back of the hand
(``wrist_model.tawe``); the initial exo angles are assembled from the wrist angles, with
consistent rates; the exoskeleton torques act at w1, w2 as joint torques.

Integration: a fixed internal step ``h / ceil(h / internal_step)``, inputs held constant
over the macro step (zero-order hold, as the FMI co-simulation step delivers them).
Serial forearm only: explicit RK4, chosen over the implicit generalized-alpha solver
because the wrist is not stiff at 1 ms (end stops included: omega*dt < 0.5 for every
preset), it needs no Newton iterations and its energy error is of 4th order. With
constraints (the split wrist's coupled angles, the closed chain): implicit generalized-alpha
on the index-3 constraints (see ``exudyn_simulation_settings``) at
``h / ceil(h / exo_internal_step)`` (default 2.5 ms), restarted with consistent
accelerations whenever the held torques change, which keeps it second order across the
torque jumps between macro steps (see ``_restart_with_consistent_accelerations``). Exudyn's
explicit solvers accept only constraints to the ground, not the split's coupled angles.
A ramped tremor (``tremor_hold = "first_order"``) is, on the split wrist, a ramp in time
inside Exudyn (``attach_tremor_ramps``): one solve and one restart per macro step, the
torque continuous across the internal steps; on the serial wrist a staircase of midpoint
values, one RK4 solve per internal step.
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
    damper: int = -1           # split wrist: the ObjectGenericODE2 carrying the Euler-rate damping
    torque_loads: tuple = ()   # split wrist: (about the base z axis, about the hand's x axis)
    ramp: tuple = ()           # split wrist, first-order hold: symbolic (start time, RUD slope, FE slope)


def wrist_joint_count(settings: PlantSettings) -> int:
    """Tree coordinates of the wrist: 4 for the split wrist (a, b, a', b'), 2 for the serial."""
    return 4 if settings.wrist_kinematics == "split" else 2


def build_exudyn_model(settings: PlantSettings, hand: HandModel, w0=None, dw0=None, p0=None, dp0=None):
    """Create the Exudyn system for ``settings`` (not yet assembled into a solver).

    The tree holds the wrist's joints (split: z, x, z, x with the second pair's angles
    constrained to the first's; serial: z, x) and the hand; with the exoskeleton, six more
    joints w1..w6 branch from the forearm (``wrist_model.tawe``) and a ``JointGeneric``
    closes the loop at the back of the hand. ``p0``, ``dp0``: initial wrist joint angles and
    rates (rad, rad/s; default from the settings' q0, dq0); ``w0``, ``dw0``: a consistent
    initial exoskeleton configuration (rad, rad/s). Returns ``(system_container, mbs, node,
    tree, damper, torque_loads)``; exposed so tests can run the very same model through
    ``mbs.SolveDynamic`` in one continuous run.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii
    from exudyn.rigidBodyUtilities import HomogeneousTransformation

    split = settings.wrist_kinematics == "split"
    if p0 is None:
        q0, dq0 = (settings.q0_rud, settings.q0_fe), (settings.dq0_rud, settings.dq0_fe)
        p0, dp0 = hand.wrist.half_angles(q0), hand.wrist.half_angle_rates(q0, dq0)
    wrist_p0, wrist_dp0 = [float(v) for v in p0], [float(v) for v in dp0]
    if split:
        wrist_p0, wrist_dp0 = wrist_p0 * 2, wrist_dp0 * 2
    exo = TAWE_JOINTS if settings.with_exoskeleton else ()
    nw = len(wrist_p0)
    n = nw + len(exo)
    hand_link = nw - 1
    joint_types = [exu.JointType.RevoluteZ, exu.JointType.RevoluteX] * (nw // 2)
    joint_types += [getattr(exu.JointType, f"Revolute{j.axis.upper()}") for j in exo]
    system_container = exu.SystemContainer()
    mbs = system_container.AddSystem()
    node = mbs.AddNode(eii.NodeGenericODE2(
        numberOfODE2Coordinates=n,
        referenceCoordinates=[0.0] * n,
        initialCoordinates=[*wrist_p0, *(w0 if exo else ())],
        initialCoordinates_t=[*wrist_dp0, *(dw0 if exo else ())]))
    # split: the Euler-rate damping is the generic damper's (set per step), not the joints'
    damping = ([0.0] * nw if split else [settings.damping_rud, settings.damping_fe])
    damping += [settings.exo_damping] * len(exo)
    tree = mbs.AddObject(eii.ObjectKinematicTree(
        nodeNumber=node,
        jointTypes=joint_types,
        linkParents=list(range(-1, nw - 1)) + [nw + j.parent if j.parent >= 0 else -1 for j in exo],
        jointTransformations=exu.Matrix3DList([hand.R_FW] + [np.eye(3)] * (nw - 1) + [j.R_offset for j in exo]),
        jointOffsets=exu.Vector3DList([hand.p_W] + [[0.0, 0.0, 0.0]] * (nw - 1) + [j.offset for j in exo]),
        linkInertiasCOM=exu.Matrix3DList([np.zeros((3, 3))] * (nw - 1) + [hand.inertia_E]
                                         + [j.inertia for j in exo]),
        linkCOMs=exu.Vector3DList([[0.0, 0.0, 0.0]] * (nw - 1) + [hand.com_E] + [j.com for j in exo]),
        linkMasses=[0.0] * (nw - 1) + [hand.mass] + [j.mass for j in exo],
        baseOffset=[0.0, 0.0, 0.0],
        gravity=list(settings.gravity),
        jointForceVector=[0.0] * n,
        jointPControlVector=[0.0] * n,
        jointDControlVector=damping,
        jointPositionOffsetVector=[0.0] * n,
        jointVelocityOffsetVector=[0.0] * n))
    damper, torque_loads = -1, ()
    if split:
        coordinate = [mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=node, coordinate=i)) for i in range(4)]
        for i in range(2):   # the midcarpal pair turns by the radiocarpal pair's angles
            mbs.AddObject(eii.ObjectConnectorCoordinate(markerNumbers=[coordinate[i], coordinate[i + 2]]))
        damper = mbs.AddObject(eii.ObjectGenericODE2(
            nodeNumbers=[node], massMatrix=np.zeros((n, n)), stiffnessMatrix=np.zeros((n, n)),
            dampingMatrix=np.zeros((n, n)), forceVector=[0.0] * n))
        hand_marker = mbs.AddMarker(eii.MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=hand_link,
                                                                 localPosition=[0.0, 0.0, 0.0]))
        torque_loads = (mbs.AddLoad(eii.LoadTorqueVector(markerNumber=hand_marker, loadVector=[0.0] * 3,
                                                         bodyFixed=False)),
                        mbs.AddLoad(eii.LoadTorqueVector(markerNumber=hand_marker, loadVector=[0.0] * 3,
                                                         bodyFixed=True)))
    if exo:
        attach = mbs.AddMarker(eii.MarkerKinematicTreeRigid(objectNumber=tree, linkNumber=n - 1,
                                                           localPosition=ATTACH_POINT))
        dorsum = mbs.AddMarker(eii.MarkerKinematicTreeRigid(
            objectNumber=tree, linkNumber=hand_link,
            localHT=HomogeneousTransformation(hand.dorsum_R_E, hand.dorsum_p_E)))
        mbs.AddObject(eii.ObjectJointGeneric(markerNumbers=[attach, dorsum], constrainedAxes=[1] * 6))
    if settings.end_stops:
        ground = mbs.AddNode(eii.NodePointGround())
        ground_marker = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
        # split: on the half angles (see the module docstring)
        scale = 0.5 if split else 1.0
        gain = 1.0 / scale ** 2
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
                limitStopsLower=scale * lower, limitStopsUpper=scale * upper,
                limitStopsStiffness=gain * settings.stop_stiffness,
                limitStopsDamping=gain * settings.stop_damping))
    return system_container, mbs, node, tree, damper, torque_loads


def attach_tremor_ramps(mbs, torque_loads, rud_axis) -> tuple:
    """Give the split wrist's two body torques a ramp in time, evaluated inside Exudyn: each
    load is its ``loadVector`` plus ``(t - t0) * slope`` along its axis (RUD: ``rud_axis``,
    the base z axis in the forearm frame; FE: the hand's x axis). Symbolic user functions,
    so the integrator evaluates them in C++ at its own stage times, without a Python call.

    Returns the symbolic variables ``(t0, slope_rud, slope_fe)`` (s, N*m/s, N*m/s), set per
    macro step with ``SetValue``; they must stay alive as long as ``mbs``."""
    import exudyn as exu
    from exudyn.advancedUtilities import CreateSymbolicUserFunction

    symbolic = exu.symbolic
    t0, slope_rud, slope_fe = (symbolic.Real(name, 0.0) for name in ("t0", "slope_rud", "slope_fe"))
    axis = [float(v) for v in rud_axis]

    def rud_ramp(mbs, t, loadVector):
        return [loadVector[i] + (t - t0) * slope_rud * axis[i] for i in range(3)]

    def fe_ramp(mbs, t, loadVector):
        return [loadVector[0] + (t - t0) * slope_fe, loadVector[1], loadVector[2]]

    functions = [CreateSymbolicUserFunction(mbs, ramp, "loadVectorUserFunction", load)
                 for ramp, load in zip((rud_ramp, fe_ramp), torque_loads)]
    for load, function in zip(torque_loads, functions):
        mbs.SetLoadParameter(load, "loadVectorUserFunction", function)
    mbs.variables["tremor_ramp_functions"] = functions   # the expression trees live as long as mbs
    return t0, slope_rud, slope_fe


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
        self.hand = hand_preset(self.settings.hand_preset, self.settings.wrist_kinematics).scaled(
            self.settings.mass_scale)
        self.split = self.settings.wrist_kinematics == "split"
        self._t_base = float(start_time)
        self._k = 0
        self._h = None
        self.with_exoskeleton = self.settings.with_exoskeleton
        self._implicit = self.with_exoskeleton or self.split
        self._nw = wrist_joint_count(self.settings)
        self._state_cache = None   # (coordinates, rates) -> wrist state, for repeated reads
        self._coordinate_cache = None   # (coordinates, rates) as Exudyn gave them, for repeated reads
        self._internal_for = (None, 0)   # (macro step, its internal steps), for the step size in use
        self._handles = self._setup()

    def _setup(self) -> _ExudynHandles:
        import exudyn as exu

        w0 = dw0 = None
        if self.with_exoskeleton:
            q0 = np.array([self.settings.q0_rud, self.settings.q0_fe])
            w0 = assemble(self.hand, q0)  # raises ClosureError naming the angles
            dw0 = consistent_rates(self.hand, q0, w0, [self.settings.dq0_rud, self.settings.dq0_fe])
        sc, mbs, node, tree, damper, loads = build_exudyn_model(self.settings, self.hand, w0, dw0)
        ramp = ()
        if self.split and self.settings.tremor_hold == FIRST_ORDER:
            ramp = attach_tremor_ramps(mbs, loads, self.hand.R_FW[:, 2])
        mbs.Assemble()
        ss = exudyn_simulation_settings(end_time=1.0, number_of_steps=1, constrained=self._implicit)
        solver = exu.MainSolverImplicitSecondOrder() if self._implicit else exu.MainSolverExplicit()
        solver.InitializeSolver(mbs, ss)
        self._rud_axis = tuple(float(v) for v in self.hand.R_FW[:, 2])
        self._initial = exu.ConfigurationType.Initial
        self._settings_start = ss.timeIntegration.startTime   # s: where a restart starts the solver
        self._damping = np.zeros((self._nw + (len(TAWE_JOINTS) if self.with_exoskeleton else 0),) * 2)
        return _ExudynHandles(sc, mbs, solver, ss, node, tree, damper, loads, ramp)

    @property
    def time(self) -> float:
        """Current simulation time (s)."""
        return self._t_base + self._k * (self._h or 0.0)

    def _wrist(self) -> tuple[np.ndarray, np.ndarray, float]:
        """``(q, dq, sup)``: the wrist's Euler angles, rates and induced supination now
        (computed once per state: ``_solve`` drops the cache)."""
        if self._state_cache is None:
            p, dp = self._coordinates()
            if self.split:
                q, dq, sup = self.hand.wrist.from_half_angles(p, dp)
            else:
                q, dq, sup = np.array(p[:2]), np.array(dp[:2]), 0.0
            self._state_cache = (q, dq, sup, np.array([q[0], q[1], dq[0], dq[1]]))
        return self._state_cache[:3]

    def _coordinates(self):
        """The tree's coordinates and rates now, read from Exudyn once per state (``_solve``
        drops them with the wrist state)."""
        if self._coordinate_cache is None:
            data = self._handles.mbs.systemData
            self._coordinate_cache = (data.GetODE2Coordinates(), data.GetODE2Coordinates_t())
        return self._coordinate_cache

    @property
    def state(self) -> np.ndarray:
        """``[q_rud, q_fe, dq_rud, dq_fe]`` (rad, rad/s): with the split wrist the Euler angles
        dev, flex of the hand's rotation and their rates."""
        self._wrist()
        return self._state_cache[3].copy()

    @property
    def supination(self) -> float:
        """The split wrist's induced supination (rad); 0 for the serial wrist."""
        return self._wrist()[2]

    @property
    def exo_angles(self) -> np.ndarray:
        """Exoskeleton joint angles w1..w6 (rad); empty without the exoskeleton."""
        return np.asarray(self._handles.mbs.systemData.GetODE2Coordinates()[self._nw:])

    def closure_residual(self) -> np.ndarray:
        """Loop-closure error now: position (m, 3) and orientation (rad, 3)."""
        return closure_residual(self.hand, self._wrist()[0], self.exo_angles)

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
        the split wrist or the exoskeleton, ``exo_internal_step`` (generalized-alpha)."""
        return "exo_internal_step" if self._implicit else "internal_step"

    def internal_steps(self, h: float) -> int:
        """Number of integrator steps used for a macro step ``h`` (s): the fewest whose
        length is at most the internal step (one step of h when h is shorter)."""
        return max(1, math.ceil(h / getattr(self.settings, self.step_setting) - 1e-9))

    def make_step(self, t: float, tau_exo, tau_tremor=(0.0, 0.0), tau_user=(0.0, 0.0),
                  dtau_tremor=(0.0, 0.0)) -> np.ndarray:
        """Integrate from ``time`` to ``t`` (s) with the torques held (N*m, [rud, fe]) and
        return the state at ``t``, ``[q_rud, q_fe, dq_rud, dq_fe]`` (the cores' step protocol,
        ``cosim_common.core``).

        Forearm model: the exoskeleton, tremor and user torques all act on the hand (split
        wrist: body torques, RUD about the base z axis and FE about the hand's x axis; serial:
        at its joints). With the exoskeleton, ``tau_exo`` acts at its actuated joints w1 and
        w2 instead.
        With ``tremor_hold = "first_order"`` the tremor torque ramps as ``tau_tremor + s *
        dtau_tremor`` (N*m/s) over the step. Split wrist: the ramp itself, evaluated by the
        integrator at its own times (``attach_tremor_ramps``), one solve per macro step.
        Serial wrist (RK4, joint torques): each internal step gets the ramp's value at its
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
        if self._h is None or h != self._h:
            self._t_base, self._k, self._h = self.time, 0, h
        wrist = [float(tau_tremor[i]) + float(tau_user[i]) for i in range(2)]
        if h != self._internal_for[0]:
            self._internal_for = (h, self.internal_steps(h))
        t0, t1, n = self.time, self._t_base + (self._k + 1) * h, self._internal_for[1]
        ramp = (float(dtau_tremor[0]), float(dtau_tremor[1]))
        dt = h / n
        hd = self._handles
        if hd.ramp:
            hd.ramp[1].SetValue(ramp[0])   # the start time is set at the restart
            hd.ramp[2].SetValue(ramp[1])
            self._solve(wrist, tau_exo, t0, t1, n, dt)
        elif self.settings.tremor_hold == FIRST_ORDER and ramp != (0.0, 0.0):
            for j in range(n):  # one solve per internal step, at the ramp's midpoint value
                s = (j + 0.5) * dt
                self._solve([wrist[0] + s * ramp[0], wrist[1] + s * ramp[1]], tau_exo,
                            t0 + j * dt, t1 if j == n - 1 else t0 + (j + 1) * dt, 1, dt)
        else:
            self._solve(wrist, tau_exo, t0, t1, n, dt)
        self._k += 1
        return self.state

    def _solve(self, wrist, tau_exo, t_start: float, t_end: float, n: int, dt: float) -> None:
        """Integrate from t_start to t_end (s) in n steps of dt (s) with the torques held
        (new torques: the implicit solver restarts with consistent accelerations, also at
        each step of a serial wrist's tremor staircase, whose increments would otherwise add
        a first-order error)."""
        hd = self._handles
        if self.split:
            p, dp = self._coordinates()
            if self.with_exoskeleton:
                hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", [0.0] * self._nw + [
                    float(tau_exo[0]), float(tau_exo[1]), 0.0, 0.0, 0.0, 0.0])
            else:   # all torques act on the hand; the tree's joint torques stay zero
                wrist = [wrist[i] + float(tau_exo[i]) for i in range(2)]
            self._set_split_loads(wrist, p, dp, t_end - t_start)
            self._restart_with_consistent_accelerations(t_start, p, dp)
        else:
            if self.with_exoskeleton:
                torque = wrist + [float(tau_exo[0]), float(tau_exo[1]), 0.0, 0.0, 0.0, 0.0]
            else:
                torque = [wrist[i] + float(tau_exo[i]) for i in range(2)]
            hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", torque)
            if self._implicit:
                self._restart_with_consistent_accelerations(t_start, *self._coordinates())
        it = hd.solver.it
        # the solvers start from their own current time, which only SolveSteps advances
        it.currentTime = it.startTime = t_start
        it.endTime = t_end
        it.numberOfSteps = n
        # the solvers take steps of maxStepSize (clipped to endTime), so set both
        it.initialStepSize = it.maxStepSize = dt
        hd.solver.SolveSteps(hd.mbs, hd.simulation_settings)
        self._state_cache = self._coordinate_cache = None

    def _set_split_loads(self, wrist, p, dp, span: float) -> None:
        """The split wrist's body torques ``wrist`` (N*m, [rud, fe]) and its Euler-rate damping
        in the joint coordinates, ``Phi^T D(q) Phi`` at the configuration predicted for the
        middle of the next ``span`` (s) from the joint angles and rates ``p``, ``dp``."""
        hd, s = self._handles, self.settings
        # Phi's columns: Euler rates (dev, sup, flex) per unit a', b'
        _, _, _, (ca, cb) = self.hand.wrist.euler_map_scalars((p[0] + 0.5 * span * dp[0], p[1] + 0.5 * span * dp[1]))
        d_rud, d_sup, d_fe = s.damping_rud, s.damping_sup, s.damping_fe
        damping = self._damping
        damping[0, 0] = d_rud * ca[0] * ca[0] + d_sup * ca[1] * ca[1] + d_fe * ca[2] * ca[2]
        damping[0, 1] = damping[1, 0] = d_rud * ca[0] * cb[0] + d_sup * ca[1] * cb[1] + d_fe * ca[2] * cb[2]
        damping[1, 1] = d_rud * cb[0] * cb[0] + d_sup * cb[1] * cb[1] + d_fe * cb[2] * cb[2]
        hd.mbs.SetObjectParameter(hd.damper, "dampingMatrix", damping.tolist())   # (a list converts faster)
        rud, axis = float(wrist[0]), self._rud_axis
        hd.mbs.SetLoadParameter(hd.torque_loads[0], "loadVector", [axis[0] * rud, axis[1] * rud, axis[2] * rud])
        hd.mbs.SetLoadParameter(hd.torque_loads[1], "loadVector", [float(wrist[1]), 0.0, 0.0])

    def _restart_with_consistent_accelerations(self, t_start: float, p, dp) -> None:
        """Restart generalized-alpha from the current state (joint coordinates ``p``, rates
        ``dp``) with accelerations consistent with the new loads at ``t_start`` (s). Its
        algorithmic accelerations otherwise carry the previous loads
        into the next step, a first-order error at every change of a held torque: over four
        5 ms steps of jumps by up to 3 N*m, 1.7e-3 rad at 2.5 ms and 8e-4 rad at 1 ms against
        the exact reduced model, restarted 2.8e-5 rad at 2.5 ms (tests/unit/test_tawe.py).
        The restart costs about 30 us, fewer internal steps save more."""
        hd, initial = self._handles, self._initial
        data = hd.mbs.systemData
        data.SetODE2Coordinates(p, initial)
        data.SetODE2Coordinates_t(dp, initial)
        data.SetAECoordinates(data.GetAECoordinates(), initial)
        data.SetDataCoordinates(data.GetDataCoordinates(), initial)
        # (the solver's times are the settings' after this; _solve sets this step's)
        if hd.ramp:   # the initial accelerations see the loads at the settings' start time: ramp at 0
            hd.ramp[0].SetValue(self._settings_start)
        hd.solver.InitializeSolverInitialConditions(hd.mbs, hd.simulation_settings)
        if hd.ramp:
            hd.ramp[0].SetValue(t_start)

    def energy(self) -> float:
        """Mechanical energy of the hand (J): kinetic plus gravity potential (from the joint
        coordinates, so also where the Euler angles are singular)."""
        data = self._handles.mbs.systemData
        p, dp = data.GetODE2Coordinates()[:2], data.GetODE2Coordinates_t()[:2]
        wrist = self.hand.wrist
        return self.hand.energy_of_motion(wrist.half_angle_rotation(p), wrist.half_angle_jacobian(p) @ dp,
                                          self.settings.gravity)
