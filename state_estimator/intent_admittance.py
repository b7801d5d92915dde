"""An intent reference that assists the user: an admittance driven by the user's estimated
torque, as an admittance-controlled rehabilitation device yields to its wearer.

The controller tracks the admittance's motion; the admittance is a virtual mass-spring-damper
per axis [RUD, FE] driven by the user's interaction torque ``tau_u`` (N*m)::

    inertia * x'' + damping * x' + stiffness * (x - x0) = tau_u

``x0`` is the posture where it starts (the first reading). So the user feels ``inertia``,
``damping`` and ``stiffness`` instead of the hand, the wrist's damping and gravity, which the
stiff inner loop (the MPC on the nominal model) carries; the tremor reaches neither the
admittance (below) nor, through the tracking, the wrist.

Where ``tau_u`` comes from: nothing measures it. The estimator's slow disturbance torque
``tau_bias_est`` (``state_estimator.estimator``) is every torque at the wrist that the
nominal model and the command do not explain, slower than the tremor band (the tremor goes
to the resonator bank). It holds three parts:

* gravity: none of it as long as the nominal model is right (gravity is in the model, which
  the MPC and the estimator share);
* the model's error: a hand heavier or lighter than the model by a factor ``s`` adds
  ``(s - 1) g(q)`` (``g``: the nominal model's gravity torque at the joints), a misplaced
  attachment an offset; both depend on the posture, not on what the user wants. A device
  identifies them in a passive calibration (the user relaxed while the device holds a few
  postures): ``identify_model_error`` fits ``offset + gravity_share * g(q)`` per axis to
  the bias, and the admittance subtracts that map (0 and 0 for a right model);
* the user's voluntary torque: what is left.

What is left goes through a second-order Butterworth low-pass at ``torque_cutoff`` (below the tremor
band) into the admittance. The admittance's own response falls off above
``damping / inertia`` (rad/s; with ``stiffness`` its natural frequency), so the
exoskeleton yields to slow torque and stays stiff inside the tremor band.

Stability (see the tests): the user's own impedance closes a loop through the admittance:
with a PD user ``tau_u = kp (r - x) + kd (r' - x')`` the pair is
``inertia s^2 + (damping + kd) s + stiffness + kp``, stable for any positive parameters, but
the estimate of ``tau_u`` lags (the estimator's bias and the low-pass), and the loop's
crossover ``kd / inertia`` (rad/s) must stay well below the inverse of that lag: the
inertia sets how fast the user may move the device.

The preview over the MPC horizon is the admittance's own forecast with the torque held.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from cosim_common.settings import ProblemList, setting

AXES_COUNT = 2


@dataclass
class AdmittanceSettings:
    """The admittance (virtual mass-spring-damper per axis) and the model-error map removed
    from the estimated disturbance before it drives the admittance (SI units)."""

    inertia: float = setting(0.02, "N.m.s2/rad", "virtual inertia of the admittance (kg*m^2 per rad), (0, 10]")
    damping: float = setting(0.01, "N.m.s/rad", "virtual damping of the admittance, [0, 100]")
    stiffness: float = setting(0.0, "N.m/rad", "virtual stiffness about the posture where the admittance "
                               "starts, [0, 1000]")
    torque_cutoff: float = setting(1.5, "Hz", "cut-off of the second-order Butterworth low-pass on the user-torque "
                                   "estimate (below the tremor band), (0, 1 / (2 sample_time))")
    offset_rud: float = setting(0.0, "N.m", "model error: constant part of the disturbance about RUD "
                                "(identified with the user relaxed), [-10, 10]")
    offset_fe: float = setting(0.0, "N.m", "model error: constant part of the disturbance about FE, [-10, 10]")
    gravity_share_rud: float = setting(0.0, "1", "model error: the disturbance's share of the nominal "
                                       "gravity torque about RUD (s - 1 for a hand s times the model's "
                                       "mass), [-1, 10]")
    gravity_share_fe: float = setting(0.0, "1", "model error: the same about FE, [-1, 10]")

    def validate(self, sample_time: float | None = None) -> list[str]:
        """Every problem; ``sample_time`` (s), where known, bounds ``torque_cutoff`` by Nyquist."""
        p = ProblemList()
        p.check_range("inertia", self.inertia, 0.0, 10.0, "N*m*s^2/rad", low_open=True)
        p.check_range("damping", self.damping, 0.0, 100.0, "N*m*s/rad")
        p.check_range("stiffness", self.stiffness, 0.0, 1000.0, "N*m/rad")
        nyquist = 0.5 / sample_time if isinstance(sample_time, (int, float)) and sample_time > 0 else None
        p.check_range("torque_cutoff", self.torque_cutoff, 0.0, nyquist, "Hz", low_open=True, high_open=True)
        p.check_ranges(self, ("offset_rud", "offset_fe"), -10.0, 10.0, "N*m")
        p.check_ranges(self, ("gravity_share_rud", "gravity_share_fe"), -1.0, 10.0, "(-)")
        return p

    @property
    def offset(self) -> np.ndarray:
        return np.array([self.offset_rud, self.offset_fe], dtype=float)

    @property
    def gravity_share(self) -> np.ndarray:
        return np.array([self.gravity_share_rud, self.gravity_share_fe], dtype=float)

    def continuous(self) -> tuple[np.ndarray, np.ndarray]:
        """``(A, B)`` of one axis, state ``[x - x0, x']`` (rad, rad/s), input ``tau_u`` (N*m)."""
        m = self.inertia
        return np.array([[0.0, 1.0], [-self.stiffness / m, -self.damping / m]]), np.array([0.0, 1.0 / m])


# an estimator's fields for these settings are named with this prefix (``prefixed_setting``)
PREFIX = "intent_"


def prefixed_setting(name: str):
    """A field for ``PREFIX + name`` in another settings class (the estimator's), with the
    default, unit and description of ``AdmittanceSettings.name``: one source for both."""
    source = next(f for f in fields(AdmittanceSettings) if f.name == name)
    return setting(source.default, source.metadata["unit"], "intent admittance: " + source.metadata["description"])


def admittance_settings(owner) -> AdmittanceSettings:
    """The ``AdmittanceSettings`` in the ``PREFIX``-named fields of ``owner``."""
    return AdmittanceSettings(**{f.name: getattr(owner, PREFIX + f.name) for f in fields(AdmittanceSettings)})


def identify_model_error(gravity, bias) -> tuple[np.ndarray, np.ndarray]:
    """``(offset, gravity_share)`` per axis (N*m, 1): the least-squares fit of
    ``bias = offset + gravity_share * gravity`` over a passive calibration's samples
    (``gravity``, ``bias``: (n, 2), the nominal gravity torque at the estimated posture and
    the estimated slow disturbance, N*m, the user relaxed). Raises ValueError when the
    postures do not vary the gravity torque on an axis (the share is then unidentifiable)."""
    gravity, bias = np.atleast_2d(np.asarray(gravity, dtype=float)), np.atleast_2d(np.asarray(bias, dtype=float))
    if gravity.shape != bias.shape or gravity.shape[1] != AXES_COUNT:
        raise ValueError(f"gravity and bias must both be (n, 2), got {gravity.shape} and {bias.shape}")
    offset, share = np.zeros(AXES_COUNT), np.zeros(AXES_COUNT)
    for axis in range(AXES_COUNT):
        spread = np.ptp(gravity[:, axis])
        if not spread > 1e-9 * max(1.0, np.abs(gravity[:, axis]).max()):
            raise ValueError(f"axis {axis}: the calibration's postures must vary the gravity torque "
                             f"(its spread is {spread:.3g} N*m)")
        design = np.column_stack([np.ones(len(gravity)), gravity[:, axis]])
        (offset[axis], share[axis]), *_ = np.linalg.lstsq(design, bias[:, axis], rcond=None)
    return offset, share


@dataclass(frozen=True)
class IntentReference:
    """One step's admittance per axis [RUD, FE]: the reference angle (rad) and rate (rad/s),
    and the user torque (N*m, low-passed) that drove it."""

    q: np.ndarray
    dq: np.ndarray
    tau_user: np.ndarray


class IntentAdmittance:
    """``make_step(q, tau_bias, gravity)`` per sample, then ``preview(steps)``.

    Args:
        settings: ``AdmittanceSettings``.
        sample_time: s between samples; the admittance is discretised exactly over it with
            the torque held (zero-order hold).
    """

    def __init__(self, settings: AdmittanceSettings, sample_time: float):
        ProblemList(settings.validate(sample_time)).raise_if_any("admittance settings")
        from scipy.linalg import expm

        self.settings = settings
        h = self.sample_time = float(sample_time)
        A, B = settings.continuous()
        block = np.zeros((3, 3))
        block[:2, :2], block[:2, 2] = A, B
        phi = expm(block * h)
        self.Ad, self.Bd = phi[:2, :2], phi[:2, 2]
        from scipy.signal import butter

        self.lowpass = butter(2, settings.torque_cutoff, fs=1.0 / h)
        self._lowpass_state = np.zeros((2, AXES_COUNT))   # transposed direct form II, per axis
        self.origin: np.ndarray | None = None      # x0 per axis
        self.state = np.zeros((2, AXES_COUNT))     # [x - x0, x'] (rows) per axis (columns)
        self.tau_user = np.zeros(AXES_COUNT)
        self._preview_cache: tuple[int, np.ndarray, np.ndarray] | None = None

    def user_torque(self, tau_bias, gravity) -> np.ndarray:
        """The user's torque in the disturbance ``tau_bias`` (N*m) at a posture of nominal
        gravity torque ``gravity`` (N*m): the bias less the model-error map."""
        s = self.settings
        return np.asarray(tau_bias, dtype=float) - s.offset - s.gravity_share * np.asarray(gravity, dtype=float)

    def make_step(self, q, tau_bias, gravity=(0.0, 0.0)) -> IntentReference:
        """The reference at this sample: the first call starts the admittance at rest at
        ``q`` (rad); each later one moves it over a sample under the torque of the last
        call, then low-passes this sample's ``user_torque(tau_bias, gravity)``."""
        torque = self.user_torque(tau_bias, gravity)
        b, a = self.lowpass
        w = self._lowpass_state
        if self.origin is None:
            self.origin = np.asarray(q, dtype=float).copy()
            # the filter at rest at the first torque
            w[1] = (b[2] - a[2]) * torque
            w[0] = (b[1] - a[1]) * torque + w[1]
        else:
            self.state = self.Ad @ self.state + np.outer(self.Bd, self.tau_user)
        self.tau_user = b[0] * torque + w[0]
        w[0] = b[1] * torque - a[1] * self.tau_user + w[1]
        w[1] = b[2] * torque - a[2] * self.tau_user
        return IntentReference(self.origin + self.state[0], self.state[1].copy(), self.tau_user.copy())

    def _preview_matrices(self, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """``Ad^k`` and ``sum_{j<k} Ad^j Bd`` for k = 1..steps, (steps, 2, 2) and (steps, 2)."""
        if self._preview_cache is None or self._preview_cache[0] != steps:
            powers, forced = np.zeros((steps, 2, 2)), np.zeros((steps, 2))
            power, total = np.eye(2), np.zeros(2)
            for k in range(steps):
                total = total + power @ self.Bd
                power = self.Ad @ power
                powers[k], forced[k] = power, total
            self._preview_cache = (steps, powers, forced)
        return self._preview_cache[1:]

    def preview(self, steps: int) -> np.ndarray:
        """(steps, 4) rows ``[q_rud, q_fe, dq_rud, dq_fe]`` of the admittance at t + k h,
        k = 1..steps, with the present torque held (zeros before the first step)."""
        if self.origin is None:
            return np.zeros((steps, 4))
        powers, forced = self._preview_matrices(steps)
        motion = powers @ self.state + forced[:, :, None] * self.tau_user[None, None, :]   # (steps, 2, axes)
        return np.hstack([self.origin + motion[:, 0, :], motion[:, 1, :]])
