"""The controller's nominal actuator: a dead time and a first-order lag per axis between the
command and the torque at the joint (controller setting ``actuator_model = "lag"``).

Per axis, the command ``u_k`` set at t_k is held over the step [t_k, t_k + h); it reaches the
lag after the dead time d (0 <= d <= h), so over [t_k, t_k + d) the lag is still driven by
the previous command ``p_k = u_{k-1}``. The lag (time constant T = 1 / (2 pi bandwidth))
has the torque ``a_k`` at t_k. Integrating it exactly over both parts of the step gives

    a_{k+1} = alpha a_k + beta_p p_k + beta_u u_k,
    v_k     = c_a a_k + c_p p_k + c_u u_k,

with ``v_k`` the lag's mean over the step. The wrist is driven by ``v_k`` held over the step:
that is what the Actuator FMU hands on (its output is the mean over the coming step, so a plant
that holds its input integrates the same impulse), and the wrist's discretisation (Euler or
zero-order hold) applies to it unchanged. With e = exp(-d / T), f = exp(-(h - d) / T):

    alpha = e f,  beta_p = f (1 - e),  beta_u = 1 - f,
    c_a = T (1 - e f) / h,  c_p = (d - T (1 - e) f) / h,  c_u = (h - d - T (1 - f)) / h,

both rows summing to 1 (a held command is reached without offset). The augmented state
``[x (4), a (2), p (2)]`` has a linear model (``augment``); condensed over the horizon, the
mean torques are ``v = M u + v_free`` with M lower-triangular Toeplitz per axis (its first
column ``impulse_response``) and ``v_free`` the response to the present ``a_0`` and ``p_0``
(``free_response``), which is how the DAQP backend takes the actuator in without extra
states.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from controller_fmu.model import N_INPUTS, N_STATES

ACTUATOR_MODELS = ("ideal", "lag")
# the states the lag adds to the wrist's: the torque a_k and the previous command p_k, per axis
N_ACTUATOR_STATES = 2 * N_INPUTS


@dataclass(frozen=True)
class ActuatorLag:
    """The six coefficients of the module docstring (dimensionless), the same on both axes."""

    decay: float          # alpha
    from_previous: float  # beta_p
    from_command: float   # beta_u
    mean_torque: float    # c_a
    mean_previous: float  # c_p
    mean_command: float   # c_u

    @classmethod
    def from_data(cls, bandwidth: float, dead_time: float, sample_time: float) -> "ActuatorLag":
        """The lag of ``bandwidth`` (Hz, -3 dB) after ``dead_time`` (s, in [0, sample_time])
        with the command held over ``sample_time`` (s)."""
        h = float(sample_time)
        if not (math.isfinite(bandwidth) and bandwidth > 0):
            raise ValueError(f"actuator bandwidth must be a positive number of Hz, got {bandwidth!r}")
        if not (h > 0 and 0.0 <= dead_time <= h):
            raise ValueError(f"actuator dead time must be in [0, sample_time = {h!r}] s, got {dead_time!r}")
        T = 1.0 / (2.0 * math.pi * bandwidth)
        e, f = math.exp(-dead_time / T), math.exp(-(h - dead_time) / T)
        return cls(e * f, f * (1.0 - e), 1.0 - f,
                   T * (1.0 - e * f) / h, (dead_time - T * (1.0 - e) * f) / h, (h - dead_time - T * (1.0 - f)) / h)

    @classmethod
    def from_settings(cls, settings) -> "ActuatorLag | None":
        """The lag of a ``ControllerSettings`` (None for ``actuator_model = "ideal"``)."""
        if settings.actuator_model != "lag":
            return None
        return cls.from_data(settings.actuator_bandwidth, settings.actuator_dead_time, settings.sample_time)

    def step(self, torque, previous, command) -> tuple[np.ndarray, np.ndarray]:
        """(a_{k+1}, v_k) from a_k = ``torque``, p_k = ``previous`` and u_k = ``command`` (N*m, per axis)."""
        torque, previous, command = (np.asarray(v, dtype=float) for v in (torque, previous, command))
        return (self.decay * torque + self.from_previous * previous + self.from_command * command,
                self.mean_torque * torque + self.mean_previous * previous + self.mean_command * command)

    def impulse_response(self, horizon: int) -> np.ndarray:
        """The mean torques v_0..v_{N-1} after a unit command at stage 0 from rest (N,): the first
        column of the Toeplitz map M of the commands onto the mean torques."""
        response = np.empty(horizon)
        torque, previous, command = 0.0, 0.0, 1.0
        for k in range(horizon):
            response[k] = self.mean_torque * torque + self.mean_previous * previous + self.mean_command * command
            torque = self.decay * torque + self.from_previous * previous + self.from_command * command
            previous, command = command, 0.0
        return response

    def command_map(self, horizon: int) -> np.ndarray:
        """M (N, N): the mean torques of stages 0..N-1 per unit command of each stage (one axis)."""
        m = self.impulse_response(horizon)
        k = np.arange(horizon)
        lag = k[:, None] - k[None, :]
        return np.where(lag >= 0, m[np.maximum(lag, 0)], 0.0)

    def free_response(self, torque, previous, horizon: int) -> np.ndarray:
        """The mean torques (N, 2) of stages 0..N-1 with every command from stage 0 on zero, from
        a_0 = ``torque`` and p_0 = ``previous`` (N*m, per axis)."""
        torque = np.array(torque, dtype=float)
        previous = np.array(previous, dtype=float)
        out = np.empty((horizon, N_INPUTS))
        for k in range(horizon):
            out[k] = self.mean_torque * torque + self.mean_previous * previous
            torque = self.decay * torque + self.from_previous * previous
            previous = np.zeros(N_INPUTS)
        return out

    def augment(self, A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The discrete model of the wrist ``x_{k+1} = A x_k + B v_k (+ e_k)`` driven through the
        lag: (A_aug (8, 8), B_aug (8, 2)) on ``[x, a, p]`` and the command u_k."""
        n, m = N_STATES, N_INPUTS
        eye = np.eye(m)
        A_aug = np.zeros((n + 2 * m, n + 2 * m))
        A_aug[:n, :n] = A
        A_aug[:n, n:n + m] = self.mean_torque * B
        A_aug[:n, n + m:] = self.mean_previous * B
        A_aug[n:n + m, n:n + m] = self.decay * eye
        A_aug[n:n + m, n + m:] = self.from_previous * eye
        B_aug = np.vstack([self.mean_command * B, self.from_command * eye, eye])
        return A_aug, B_aug
