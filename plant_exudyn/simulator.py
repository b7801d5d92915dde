"""The forearm-wrist plant in Exudyn, stepped one communication (macro) step at a time.

Model: the forearm is the fixed base; an ``ObjectKinematicTree`` in minimal coordinates
``[q_rud, q_fe]`` holds two revolute joints (RUD about z of the wrist base frame, then FE
about the rotated x axis, see ``wrist_model.hand``) and the hand. A massless intermediate
link carries the FE axis. Wrist viscous damping is the tree's joint D-term with zero
velocity offset; the soft end stops are ``CoordinateSpringDamperExt`` limit stops, so all
forces are evaluated in C++ inside every integrator stage (no Python callbacks).

Integration: explicit RK4 with a fixed internal step ``h / ceil(h / internal_step)``,
inputs held constant over the macro step (zero-order hold, as the FMI co-simulation step
delivers them). RK4 was chosen over the implicit generalized-alpha solver because the wrist
is not stiff at 1 ms (end stops included: omega*dt < 0.5 for every preset), it needs no
Newton iterations and its energy error is of 4th order.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wrist_model.hand import HandModel, hand_preset
from plant_exudyn.settings import PlantSettings


@dataclass
class _ExudynHandles:
    system_container: object
    mbs: object
    solver: object
    simulation_settings: object
    node: int
    tree: int


def build_exudyn_model(settings: PlantSettings, hand: HandModel):
    """Create the Exudyn system for ``settings`` (not yet assembled into a solver).

    Returns ``(system_container, mbs, node, tree)``; exposed so tests can run the very same
    model through ``mbs.SolveDynamic`` in one continuous run.
    """
    import exudyn as exu
    import exudyn.itemInterface as eii

    system_container = exu.SystemContainer()
    mbs = system_container.AddSystem()
    node = mbs.AddNode(eii.NodeGenericODE2(
        numberOfODE2Coordinates=2,
        referenceCoordinates=[0.0, 0.0],
        initialCoordinates=[settings.q0_rud, settings.q0_fe],
        initialCoordinates_t=[settings.dq0_rud, settings.dq0_fe]))
    damping = [settings.damping_rud, settings.damping_fe]
    tree = mbs.AddObject(eii.ObjectKinematicTree(
        nodeNumber=node,
        jointTypes=[exu.JointType.RevoluteZ, exu.JointType.RevoluteX],
        linkParents=[-1, 0],
        jointTransformations=exu.Matrix3DList([hand.R_FW, np.eye(3)]),
        jointOffsets=exu.Vector3DList([hand.p_W, [0.0, 0.0, 0.0]]),
        linkInertiasCOM=exu.Matrix3DList([np.zeros((3, 3)), hand.inertia_E]),
        linkCOMs=exu.Vector3DList([[0.0, 0.0, 0.0], hand.com_E]),
        linkMasses=[0.0, hand.mass],
        baseOffset=[0.0, 0.0, 0.0],
        gravity=list(settings.gravity),
        jointForceVector=[0.0, 0.0],
        jointPControlVector=[0.0, 0.0],
        jointDControlVector=damping,
        jointPositionOffsetVector=[0.0, 0.0],
        jointVelocityOffsetVector=[0.0, 0.0]))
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


def exudyn_simulation_settings(end_time: float, number_of_steps: int):
    """Solver settings shared by the stepped plant and a continuous reference run."""
    import exudyn as exu

    ss = exu.SimulationSettings()
    ti = ss.timeIntegration
    ti.startTime = 0.0
    ti.endTime = end_time
    ti.numberOfSteps = number_of_steps
    ti.verboseMode = 0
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
        self.hand = hand_preset(self.settings.hand_preset).scaled(self.settings.mass_scale)
        self._t_base = float(start_time)
        self._k = 0
        self._h = None
        self._handles = self._setup()

    def _setup(self) -> _ExudynHandles:
        import exudyn as exu

        sc, mbs, node, tree = build_exudyn_model(self.settings, self.hand)
        mbs.Assemble()
        ss = exudyn_simulation_settings(end_time=1.0, number_of_steps=1)
        solver = exu.MainSolverExplicit()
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
        return np.concatenate([data.GetODE2Coordinates(), data.GetODE2Coordinates_t()])

    def internal_steps(self, h: float) -> int:
        """Number of integrator steps used for a macro step ``h`` (s)."""
        return max(1, math.ceil(h / self.settings.internal_step - 1e-9))

    def make_step(self, h: float, tau_exo, tau_tremor=(0.0, 0.0), tau_user=(0.0, 0.0)) -> np.ndarray:
        """Integrate from ``time`` to ``time + h`` with the torques held (N*m, [rud, fe]).

        Forearm model: the exoskeleton, tremor and user torques all act at the wrist joints.
        Returns the new state ``[q_rud, q_fe, dq_rud, dq_fe]``.
        """
        if not (h > 0.0 and math.isfinite(h)):
            raise ValueError(f"macro step h must be a finite number > 0 s, got {h!r}")
        if h < self.settings.internal_step * (1.0 - 1e-12):
            raise ValueError(f"internal_step must be in (0, {h:g}] s (not longer than the macro "
                             f"step), got {self.settings.internal_step!r}")
        if self._h is None or h != self._h:
            self._t_base, self._k, self._h = self.time, 0, h
        torque = [float(tau_exo[i]) + float(tau_tremor[i]) + float(tau_user[i]) for i in range(2)]
        hd = self._handles
        hd.mbs.SetObjectParameter(hd.tree, "jointForceVector", torque)
        t0 = self.time
        hd.solver.it.startTime = t0
        hd.solver.it.endTime = self._t_base + (self._k + 1) * h
        n = self.internal_steps(h)
        hd.solver.it.numberOfSteps = n
        # the explicit solver takes steps of maxStepSize (clipped to endTime), so set both
        hd.solver.it.initialStepSize = hd.solver.it.maxStepSize = h / n
        hd.solver.SolveSteps(hd.mbs, hd.simulation_settings)
        self._k += 1
        return self.state

    def energy(self) -> float:
        """Mechanical energy of the hand (J): kinetic plus gravity potential."""
        x = self.state
        return self.hand.energy(x[:2], x[2:], self.settings.gravity)
