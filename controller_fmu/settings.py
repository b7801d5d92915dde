"""Settings of the wrist controller (SI units; every problem reported at once).

Signs follow ``wrist_model.hand``: RUD + = radial deviation, FE + = extension; joint torques
are positive in the positive joint directions. The thesis's limits (section 3.2.2) in that
convention:

* torque: flexion 12 N*m -> ``tau_fe_min = -12``, extension 7 N*m -> ``tau_fe_max = 7``,
  radial 11 N*m -> ``tau_rud_max = 11``, ulnar 9.5 N*m -> ``tau_rud_min = -9.5``
  (the authors' code: u_FE in [-12.2, 7.1], u_RUD in [-9.5, 11]);
* range of motion: RUD -0.79..0.44 rad (ulnar 45 deg, radial 25 deg), FE -1.31..1.31 rad;
* rates: +-3*pi/2 rad/s on both axes.

Each field carries its FMI unit and a one-line description (``setting``); the controller
FMU turns the fields into its parameters.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller_fmu.actuator_model import ACTUATOR_MODELS
from cosim_common.contract import SAMPLE_TIME, TREMOR_HOLDS, ZERO_ORDER
from cosim_common.settings import ProblemList, setting
from wrist_model.hand import DEFAULT_GRAVITY, HAND_PRESETS, RANGE_OF_MOTION
from wrist_model.wrist_kinematics import WRIST_KINEMATICS

MODES = ("mpc", "pd")
# the fields that make the nominal model (``nominal_model_from_settings``): an estimator on
# the controller's model carries the same (``state_estimator.EstimatorSettings``)
NOMINAL_MODEL_FIELDS = ("nominal_preset", "nominal_mass_scale", "nominal_wrist_kinematics", "nominal_damping_rud",
                        "nominal_damping_fe", "with_exoskeleton", "nominal_exo_damping", "gravity_x", "gravity_y",
                        "gravity_z")
SOLVERS = ("piqp", "cvxpy", "daqp")
CVXPY_SOLVERS = ("PIQP", "OSQP", "CLARABEL")
KERNELS = ("auto", "c", "numpy")
DISCRETISATIONS = ("euler", "zoh")
TREMOR_MODELS = ("none", "bmflc_naive")
MAX_HORIZON = 200
RATE_LIMIT = 1.5 * math.pi  # rad/s, thesis 3.2.2
# A state sample beyond the soft state bounds by more than these is a sensor fault, not a
# wrist (the fastest voluntary wrist motions stay under about 17 rad/s); inside this box the
# soft-bounded QP is solved by both solvers well within its iteration limit
PLAUSIBLE_ANGLE_MARGIN = 0.5  # rad beyond the range of motion
PLAUSIBLE_RATE_FACTOR = 4.0   # times the rate bound


@dataclass
class ControllerSettings:
    """Options of the MPC (thesis eq. 3.12-3.15) and PD + gravity controllers.

    Weights: Q on the stages x_1..x_{N-1}, P on x_N, R on every u_k (diagonal, on
    [RUD, FE, dRUD, dFE] and [u_RUD, u_FE]); the cost is dimensionless, so a weight's unit
    is the inverse square of its variable's (written ``1`` for the FMU).
    """

    mode: str = setting("mpc", "", "control law: mpc (thesis 3.2.1) or pd (PD + gravity feed-forward, 3.2.3)")
    solver: str = setting("daqp", "", "QP path: daqp (DAQP on the condensed form, the fastest), piqp "
                                      "(PIQP's own sparse API) or cvxpy (DPP reference path)")
    cvxpy_solver: str = setting("PIQP", "", "solver behind the cvxpy path: PIQP, OSQP or CLARABEL")
    kernels: str = setting("auto", "", "the tabulated models' terms and the daqp path's condensing: c "
                           "(compiled at first use with the system's C compiler, cached), numpy (the "
                           "reference implementation) or auto (c where a compiler is found, else numpy)")
    discretisation: str = setting("euler", "", "euler (thesis eq. 3.9b) or zoh (exact zero-order hold)")
    sample_time: float = setting(SAMPLE_TIME, "s", "controller sample time = communication step, (0, 0.1]")
    horizon: int = setting(20, "", f"prediction horizon N (samples), [1, {MAX_HORIZON}]; "
                                   "at most 20 in the FMU (its preview length)")
    nominal_preset: str = setting("cad", "", "hand preset of the nominal model: " + ", ".join(HAND_PRESETS))
    nominal_mass_scale: float = setting(1.0, "1", "factor on the nominal preset's mass and inertia, (0, 10]")
    nominal_wrist_kinematics: str = setting("split", "", "wrist of the nominal model: split (the authors': "
                                            "Euler angles of the hand's rotation, body torques) or serial")
    nominal_damping_rud: float = setting(0.1, "N.m.s/rad", "nominal wrist viscous damping about RUD, [0, 10]")
    nominal_damping_fe: float = setting(0.1, "N.m.s/rad", "nominal wrist viscous damping about FE, [0, 10]")
    nominal_damping_sup: float = setting(0.1, "N.m.s/rad", "split wrist: nominal viscous damping of the "
                                         "induced supination rate, [0, 10]")
    with_exoskeleton: bool = setting(False, "", "nominal model with the TAWE closed chain (its reduced "
                                     "model); the commands and torque limits are then the actuator "
                                     "torques at w1 (tau_exo_rud), w2 (tau_exo_fe)")
    nominal_exo_damping: float = setting(0.05, "N.m.s/rad", "with_exoskeleton: nominal viscous damping "
                                         "of each TAWE joint, [0, 10]")
    gravity_x: float = setting(DEFAULT_GRAVITY[0], "m/s2", "nominal gravity along forearm x (across), [-100, 100]")
    gravity_y: float = setting(DEFAULT_GRAVITY[1], "m/s2", "nominal gravity along forearm y (distal), [-100, 100]")
    gravity_z: float = setting(DEFAULT_GRAVITY[2], "m/s2", "nominal gravity along forearm z (up), [-100, 100]")
    q_weight_rud: float = setting(200.0, "1", "Q: weight on the RUD angle error, (0, 1e9]")
    q_weight_fe: float = setting(1000.0, "1", "Q: weight on the FE angle error, (0, 1e9]")
    dq_weight_rud: float = setting(0.1, "1", "Q: weight on the RUD rate error, (0, 1e9]")
    dq_weight_fe: float = setting(0.1, "1", "Q: weight on the FE rate error, (0, 1e9]")
    terminal_q_weight_rud: float = setting(200.0, "1", "P: terminal weight on the RUD angle error, (0, 1e9]")
    terminal_q_weight_fe: float = setting(1000.0, "1", "P: terminal weight on the FE angle error, (0, 1e9]")
    terminal_dq_weight_rud: float = setting(0.1, "1", "P: terminal weight on the RUD rate error, (0, 1e9]")
    terminal_dq_weight_fe: float = setting(0.1, "1", "P: terminal weight on the FE rate error, (0, 1e9]")
    r_weight_rud: float = setting(0.4, "1", "R: weight on the RUD torque, (0, 1e9]")
    r_weight_fe: float = setting(0.4, "1", "R: weight on the FE torque, (0, 1e9]")
    rate_weight_rud: float = setting(0.0, "1", "R_d: weight on the RUD torque's change per step (the "
                                     "thesis: none), [0, 1e9]")
    rate_weight_fe: float = setting(0.0, "1", "R_d: weight on the FE torque's change per step (the "
                                    "thesis: none), [0, 1e9]")
    tau_rud_min: float = setting(-9.5, "N.m", "torque limit, ulnar (negative RUD), < tau_rud_max")
    tau_rud_max: float = setting(11.0, "N.m", "torque limit, radial (positive RUD)")
    tau_fe_min: float = setting(-12.0, "N.m", "torque limit, flexion (negative FE), < tau_fe_max")
    tau_fe_max: float = setting(7.0, "N.m", "torque limit, extension (positive FE)")
    q_rud_min: float = setting(RANGE_OF_MOTION["rud"][0], "rad", "range of motion, ulnar (soft bound), < q_rud_max")
    q_rud_max: float = setting(RANGE_OF_MOTION["rud"][1], "rad", "range of motion, radial (soft bound)")
    q_fe_min: float = setting(RANGE_OF_MOTION["fe"][0], "rad", "range of motion, flexion (soft bound), < q_fe_max")
    q_fe_max: float = setting(RANGE_OF_MOTION["fe"][1], "rad", "range of motion, extension (soft bound)")
    dq_rud_min: float = setting(-RATE_LIMIT, "rad/s", "RUD rate bound (soft), < dq_rud_max")
    dq_rud_max: float = setting(RATE_LIMIT, "rad/s", "RUD rate bound (soft)")
    dq_fe_min: float = setting(-RATE_LIMIT, "rad/s", "FE rate bound (soft), < dq_fe_max")
    dq_fe_max: float = setting(RATE_LIMIT, "rad/s", "FE rate bound (soft)")
    slack_penalty_linear: float = setting(1e4, "1", "exact (l1) penalty on state-bound slacks, (0, 1e9]")
    slack_penalty_quadratic: float = setting(1.0, "1", "quadratic penalty on state-bound slacks, (0, 1e9]")
    tremor_model: str = setting("none", "", "none, or bmflc_naive: BMFLC amplitudes as extra decision "
                                "variables with the phi'S phi penalty (thesis 3.2.4, eq. 3.20-3.21)")
    bmflc_components: int = setting(16, "", "bmflc_naive: frequency components per axis, [1, 64]")
    bmflc_f_low: float = setting(2.0, "Hz", "bmflc_naive: lowest component frequency, (0, bmflc_f_high)")
    bmflc_f_high: float = setting(7.0, "Hz", "bmflc_naive: highest component frequency, < 1 / (2 sample_time)")
    bmflc_reg: float = setting(50.0, "1", "bmflc_naive: S = bmflc_reg * I on the amplitudes (1/(N*m)^2), (0, 1e9]")
    tremor_hold: str = setting(ZERO_ORDER, "", "how the plant holds the tremor torque over a step: "
                               "zero_order (its start value) or first_order (ramped to the next sample); "
                               "set it as the plant's tremor_hold")
    disturbance_compensation: bool = setting(False, "", "offset-free control: the estimated slow "
                                             "disturbance torque (input tau_bias_est_*) enters the "
                                             "prediction model as a constant over the horizon (MPC) or is "
                                             "subtracted from the command (PD); off: that input is unused")
    actuator_model: str = setting("ideal", "", "the actuator in the MPC's prediction model: ideal (the command "
                                  "is the joint torque) or lag (a dead time and a first-order lag per axis, "
                                  "actuator_bandwidth and actuator_dead_time; controller_fmu.actuator_model)")
    actuator_bandwidth: float = setting(50.0, "Hz", "actuator_model lag: the assumed torque bandwidth (-3 dB), "
                                        "(0, 1e5]")
    actuator_dead_time: float = setting(0.001, "s", "actuator_model lag: the assumed dead time from command to "
                                        "torque, [0, sample_time]")
    time_budget: float = setting(0.005, "s", "QP wall-time budget; a later solution is replaced by "
                                             "the shifted plan, (0, 10]")
    max_iterations: int = setting(250, "", "QP iteration limit (PIQP's default; for daqp, active-set "
                                           "changes), [1, 10000]")
    pd_kp_rud: float = setting(0.1, "N.m/rad", "PD mode: proportional gain about RUD, [0, 1e4]")
    pd_kp_fe: float = setting(0.1, "N.m/rad", "PD mode: proportional gain about FE, [0, 1e4]")
    pd_kd_rud: float = setting(0.1, "N.m.s/rad", "PD mode: derivative gain about RUD, [0, 1e3]")
    pd_kd_fe: float = setting(0.1, "N.m.s/rad", "PD mode: derivative gain about FE, [0, 1e3]")
    pd_gravity_feedforward: bool = setting(True, "", "PD mode: add the nominal model's gravity compensation")

    # --- derived arrays (SI units) ---------------------------------------------------
    @property
    def gravity(self) -> tuple[float, float, float]:
        """Nominal gravity vector in the forearm frame (m/s^2)."""
        return (self.gravity_x, self.gravity_y, self.gravity_z)

    @property
    def damping(self) -> tuple[float, float]:
        """Nominal wrist viscous damping [RUD, FE] (N*m*s/rad)."""
        return (self.nominal_damping_rud, self.nominal_damping_fe)

    @property
    def wrist_damping(self) -> tuple[float, float, float]:
        """Nominal viscous damping of the RUD, FE and induced supination rates (N*m*s/rad)."""
        return (self.nominal_damping_rud, self.nominal_damping_fe, self.nominal_damping_sup)

    @property
    def state_weights(self) -> np.ndarray:
        """Diagonal of Q on [q_rud, q_fe, dq_rud, dq_fe]."""
        return np.array([self.q_weight_rud, self.q_weight_fe, self.dq_weight_rud, self.dq_weight_fe])

    @property
    def terminal_weights(self) -> np.ndarray:
        """Diagonal of P on [q_rud, q_fe, dq_rud, dq_fe]."""
        return np.array([self.terminal_q_weight_rud, self.terminal_q_weight_fe,
                         self.terminal_dq_weight_rud, self.terminal_dq_weight_fe])

    @property
    def input_weights(self) -> np.ndarray:
        """Diagonal of R on [u_rud, u_fe]."""
        return np.array([self.r_weight_rud, self.r_weight_fe])

    @property
    def input_rate_weights(self) -> np.ndarray:
        """Diagonal of R_d on the changes of [u_rud, u_fe] from one step to the next."""
        return np.array([self.rate_weight_rud, self.rate_weight_fe])

    @property
    def torque_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) joint torque limits [RUD, FE] (N*m)."""
        return (np.array([self.tau_rud_min, self.tau_fe_min]),
                np.array([self.tau_rud_max, self.tau_fe_max]))

    @property
    def plausible_state_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) on [q_rud, q_fe, dq_rud, dq_fe] (rad, rad/s) of the states a wrist
        can be in: the range of motion widened by ``PLAUSIBLE_ANGLE_MARGIN`` and the rate
        bounds scaled by ``PLAUSIBLE_RATE_FACTOR``; a sample outside is a sensor fault."""
        lower, upper = self.state_bounds
        centre, half = 0.5 * (lower[2:] + upper[2:]), 0.5 * (upper[2:] - lower[2:])
        return (np.r_[lower[:2] - PLAUSIBLE_ANGLE_MARGIN, centre - PLAUSIBLE_RATE_FACTOR * half],
                np.r_[upper[:2] + PLAUSIBLE_ANGLE_MARGIN, centre + PLAUSIBLE_RATE_FACTOR * half])

    @property
    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) soft state bounds on [q_rud, q_fe, dq_rud, dq_fe] (rad, rad/s)."""
        return (np.array([self.q_rud_min, self.q_fe_min, self.dq_rud_min, self.dq_fe_min]),
                np.array([self.q_rud_max, self.q_fe_max, self.dq_rud_max, self.dq_fe_max]))

    def bmflc_regressors(self) -> np.ndarray | None:
        """``J_phi^T`` of eq. 3.17-3.18 at the stage times k h, k = 0..N-1: shape
        (N, 2, 4 n), torque [RUD, FE] (N*m) per unit amplitude; None without a tremor model.

        Times are relative to the current sample: phi is a fresh decision variable at every
        step and S is a multiple of I, so shifting the time origin only rotates each
        (sin, cos) pair and leaves the optimum unchanged."""
        if self.tremor_model != "bmflc_naive":
            return None
        n = self.bmflc_components
        omega = 2.0 * np.pi * np.linspace(self.bmflc_f_low, self.bmflc_f_high, n)
        phase = np.outer(self.sample_time * np.arange(self.horizon), omega)
        basis = np.hstack([np.sin(phase), np.cos(phase)])           # (N, 2n)
        regressors = np.zeros((self.horizon, 2, 4 * n))
        regressors[:, 0, :2 * n] = basis                            # RUD amplitudes first
        regressors[:, 1, 2 * n:] = basis
        return regressors

    @property
    def pd_gains(self) -> tuple[np.ndarray, np.ndarray]:
        """(kp, kd) of PD mode, [RUD, FE] (N*m/rad, N*m*s/rad)."""
        return (np.array([self.pd_kp_rud, self.pd_kp_fe]), np.array([self.pd_kd_rud, self.pd_kd_fe]))

    # --- validation ------------------------------------------------------------------
    def validate(self) -> list[str]:
        """Return every problem found (empty when the settings are valid)."""
        p = ProblemList()
        p.check_choice("mode", self.mode, MODES)
        p.check_choice("solver", self.solver, SOLVERS)
        p.check_choice("cvxpy_solver", self.cvxpy_solver, CVXPY_SOLVERS)
        p.check_choice("kernels", self.kernels, KERNELS)
        p.check_choice("discretisation", self.discretisation, DISCRETISATIONS)
        p.check_choice("tremor_model", self.tremor_model, TREMOR_MODELS)
        p.check_choice("tremor_hold", self.tremor_hold, TREMOR_HOLDS)
        p.check_integer("bmflc_components", self.bmflc_components, 1, 64, "per axis")
        p.check_range("bmflc_reg", self.bmflc_reg, 0.0, 1e9, "(-)", low_open=True)
        if p.check_finite("sample_time", self.sample_time, "s") and self.sample_time > 0:
            nyquist = 0.5 / self.sample_time
            p.check_range("bmflc_f_high", self.bmflc_f_high, 0.0, nyquist, "Hz (below the Nyquist "
                          "frequency of sample_time)", low_open=True, high_open=True)
            if p.check_finite("bmflc_f_low", self.bmflc_f_low, "Hz") and \
                    isinstance(self.bmflc_f_high, (int, float)) and not 0.0 < self.bmflc_f_low < self.bmflc_f_high:
                p.append(f"bmflc_f_low must be in (0, bmflc_f_high = {self.bmflc_f_high!r}) Hz, "
                         f"got {self.bmflc_f_low!r}")
        p.check_choice("nominal_preset", self.nominal_preset, HAND_PRESETS)
        p.check_range("sample_time", self.sample_time, 0.0, 0.1, "s", low_open=True)
        p.check_integers(self, (("horizon", 1, MAX_HORIZON, "samples"), ("max_iterations", 1, 10000, "iterations")))
        p.check_range("nominal_mass_scale", self.nominal_mass_scale, 0.0, 10.0, "(-)", low_open=True)
        p.check_ranges(self, ("nominal_damping_rud", "nominal_damping_fe", "nominal_damping_sup"), 0.0, 10.0,
                       "N*m*s/rad")
        p.check_choice("nominal_wrist_kinematics", self.nominal_wrist_kinematics, WRIST_KINEMATICS)
        p.check_bool("with_exoskeleton", self.with_exoskeleton)
        p.check_range("nominal_exo_damping", self.nominal_exo_damping, 0.0, 10.0, "N*m*s/rad")
        if self.with_exoskeleton is True and self.tremor_model == "bmflc_naive":
            p.append("tremor_model = 'bmflc_naive' needs with_exoskeleton = false: its amplitudes "
                     "enter through the command map, which with the TAWE is not the wrist's")
        p.check_ranges(self, ("gravity_x", "gravity_y", "gravity_z"), -100.0, 100.0, "m/s^2")
        p.check_ranges(self, ("q_weight_rud", "q_weight_fe", "dq_weight_rud", "dq_weight_fe",
                              "terminal_q_weight_rud", "terminal_q_weight_fe", "terminal_dq_weight_rud",
                              "terminal_dq_weight_fe", "r_weight_rud", "r_weight_fe",
                              "slack_penalty_linear", "slack_penalty_quadratic"), 0.0, 1e9, "(-)", low_open=True)
        p.check_ranges(self, ("rate_weight_rud", "rate_weight_fe"), 0.0, 1e9, "(-)")
        for prefix, unit in (("tau_rud", "N*m"), ("tau_fe", "N*m"), ("q_rud", "rad"),
                             ("q_fe", "rad"), ("dq_rud", "rad/s"), ("dq_fe", "rad/s")):
            _check_interval(p, prefix, getattr(self, f"{prefix}_min"), getattr(self, f"{prefix}_max"), unit)
        p.check_range("time_budget", self.time_budget, 0.0, 10.0, "s", low_open=True)
        p.check_ranges(self, ("pd_kp_rud", "pd_kp_fe"), 0.0, 1e4, "N*m/rad")
        p.check_ranges(self, ("pd_kd_rud", "pd_kd_fe"), 0.0, 1e3, "N*m*s/rad")
        p.check_bool("pd_gravity_feedforward", self.pd_gravity_feedforward)
        p.check_bool("disturbance_compensation", self.disturbance_compensation)
        self._check_actuator_model(p)
        return p

    def _check_actuator_model(self, p: ProblemList) -> None:
        p.check_choice("actuator_model", self.actuator_model, ACTUATOR_MODELS)
        p.check_range("actuator_bandwidth", self.actuator_bandwidth, 0.0, 1e5, "Hz", low_open=True)
        if isinstance(self.sample_time, (int, float)) and self.sample_time > 0:
            p.check_range("actuator_dead_time", self.actuator_dead_time, 0.0, self.sample_time,
                          "s (at most one sample: the model holds one previous command)")
        if self.actuator_model == "lag" and self.mode != "mpc":
            p.append(f"actuator_model = 'lag' needs mode = 'mpc' (only the MPC predicts), got mode = {self.mode!r}")
        if self.actuator_model == "ideal":
            defaults = ControllerSettings()
            for name in ("actuator_bandwidth", "actuator_dead_time"):
                if getattr(self, name) != getattr(defaults, name):
                    p.append(f"{name} is set to {getattr(self, name)!r} but actuator_model = 'ideal' does not "
                             f"use it; set actuator_model = 'lag' or leave it at {getattr(defaults, name)!r}")

    def validate_or_raise(self) -> None:
        ProblemList(self.validate()).raise_if_any("controller settings")


def _check_interval(p: ProblemList, prefix: str, lower, upper, unit: str) -> None:
    """Both bounds finite and ``lower < upper`` (an empty or single-point box is rejected:
    the QP would have no interior)."""
    finite_lower = p.check_finite(f"{prefix}_min", lower, unit)
    finite_upper = p.check_finite(f"{prefix}_max", upper, unit)
    if finite_lower and finite_upper and not lower < upper:
        p.append(f"{prefix}_min must be < {prefix}_max ({unit}): the bounds make the problem "
                 f"empty, got {prefix}_min = {lower!r} and {prefix}_max = {upper!r}")
