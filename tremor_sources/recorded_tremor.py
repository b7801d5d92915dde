"""Tremor torque replayed from a subject recording (``tremor_data``'s loader).

The record is loaded and preprocessed by ``tremor_data`` (thesis section 2.2: sEMG RMS
envelopes, tremor angles integrated from the gyroscope and band-passed 1-20 Hz) on a
1 kHz grid. The recorded tremor angles ``theta(t)`` [RUD, FE] (rad) become a torque by
inverse dynamics of the nominal hand, linearised about the palm-down posture q = 0::

    tau(t) = M(0) theta''(t) + D theta'(t) - G theta(t),    G = d g / d q at q = 0

(M: the hand's mass matrix, D: wrist viscous damping, g: the gravity torque; the static
gravity torque g(0) is not tremor and is left to whatever holds the posture). The
neglected terms (Coriolis, the change of M and G with q) are second order in the tremor
amplitude: about 1 % of the torque at 5 deg. Rates and accelerations are central
differences on the 1 kHz grid. The thesis replays FE only (RUD tremor zero): that is
``axes='fe'``, the recorded FE motion with the RUD angle held at zero (the RUD torque is then
the small coupling torque through M(0) and G that keeps it there); ``axes='both'`` replays
the RUD angle too.

Loop time t reads the record at ``t + start`` s from its first grid sample (linear
interpolation); past the record's end ``torque`` raises ``ReplayRangeError``. The EMG
envelopes (V) are replayed on the same clock.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

REPLAY_RATE_HZ = 1000.0  # the preprocessing grid (the thesis's offline rate)
GRADIENT_STEP = 1e-6  # rad, central differences of the gravity torque


class ReplayRangeError(ValueError):
    """A time outside the replayed record was requested."""


def linearised_hand_terms(hand_preset: str, gravity=None) -> tuple[np.ndarray, np.ndarray]:
    """``(M(0), G)`` of the hand preset: the mass matrix (kg*m^2) and the gravity stiffness
    ``d g / d q`` (N*m/rad) at q = 0, gravity in the forearm frame (default palm down)."""
    from wrist_model.hand import DEFAULT_GRAVITY, hand_preset as make_hand

    hand = make_hand(hand_preset)
    gravity = DEFAULT_GRAVITY if gravity is None else gravity
    stiffness = np.empty((2, 2))
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = GRADIENT_STEP
        stiffness[:, j] = (hand.gravity_torque(dq, gravity) - hand.gravity_torque(-dq, gravity)) / (2 * GRADIENT_STEP)
    return hand.mass_matrix(np.zeros(2)), stiffness


class RecordedTremor:
    """Tremor torque [RUD, FE] (N*m) and EMG envelopes [flexor, extensor] (V) of a record.

    Args:
        path: a record ``tremor_data.load_record`` reads (CSV + sidecar or dataset .mat).
        hand_preset: the nominal hand of the inverse dynamics (``wrist_model`` preset).
        damping: wrist viscous damping (N*m*s/rad), both axes.
        axes: ``fe`` (the FE motion, RUD angle held at zero, as the thesis) or ``both``.
        start: record time (s, from its first grid sample) replayed at loop time 0.
    """

    def __init__(self, path, hand_preset: str = "cad", damping: float = 0.1, axes: str = "fe",
                 start: float = 0.0):
        from tremor_data.formats import load_record
        from tremor_data.preprocessing import PreprocessSettings, preprocess

        self.path = Path(path)
        signals = preprocess(load_record(self.path), PreprocessSettings(rate_hz=REPLAY_RATE_HZ))
        self.time = signals.t - signals.t[0] - start
        if self.time[-1] <= 0.0:
            raise ReplayRangeError(f"tremor record {self.path}: replay_start = {start:g} s is past the record's "
                                   f"end ({signals.t[-1] - signals.t[0]:.6g} s after its first sample)")
        angles = np.column_stack([signals.channels["angle_rud"], signals.channels["angle_fe"]])
        if axes == "fe":
            angles[:, 0] = 0.0
        h = 1.0 / REPLAY_RATE_HZ
        rates = np.gradient(angles, h, axis=0)
        accelerations = np.gradient(rates, h, axis=0)
        mass, stiffness = linearised_hand_terms(hand_preset)
        self.angles = angles
        self.torques = accelerations @ mass.T + damping * rates - angles @ stiffness.T
        self.emg = np.column_stack([signals.channels["emg_flexor"], signals.channels["emg_extensor"]])

    @property
    def duration(self) -> float:
        """Loop time (s) up to which the record can be replayed."""
        return float(self.time[-1])

    def _interpolate(self, table: np.ndarray, t) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if np.any(t < self.time[0] - 1e-12) or np.any(t > self.time[-1] + 1e-12):
            raise ReplayRangeError(f"tremor record {self.path} covers loop times {max(self.time[0], 0.0):g} to "
                                   f"{self.duration:.6g} s (after replay_start), asked for t = "
                                   f"{float(np.max(t)) if np.any(t > self.time[-1]) else float(np.min(t)):.6g} s")
        # linear interpolation of every column at once from one search: np.interp per column
        # copied each (strided) column of the whole record on every call, 0.4-0.7 ms per step
        flat = t.reshape(-1)
        i = np.clip(np.searchsorted(self.time, flat, side="right") - 1, 0, self.time.size - 2)
        weight = ((flat - self.time[i]) / (self.time[i + 1] - self.time[i]))[:, None]
        values = table[i] * (1.0 - weight) + table[i + 1] * weight
        return values.reshape(t.shape + (table.shape[1],))

    def torque(self, t) -> np.ndarray:
        """Tremor torque at loop times ``t`` (s): shape ``t.shape + (2,)`` (N*m)."""
        return self._interpolate(self.torques, t)

    def envelopes(self, t) -> np.ndarray:
        """EMG envelopes [flexor, extensor] at loop times ``t`` (s), V."""
        return self._interpolate(self.emg, t)


TORQUE_CHANNELS = ("tau_tremor_rud", "tau_tremor_fe")


def with_tremor_torque(path, preprocess_settings, hand_preset: str = "cad", damping: float = 0.1,
                       axes: str = "fe"):
    """The record's processed signals (``tremor_data.preprocess``) plus its tremor torque as
    the replay sees it (this module's inverse dynamics) in channels ``tau_tremor_rud`` and
    ``tau_tremor_fe`` (N*m): what an in-loop network is trained on."""
    from dataclasses import replace

    from tremor_data.formats import load_record
    from tremor_data.preprocessing import preprocess

    signals = preprocess(load_record(Path(path)), preprocess_settings)
    tremor = RecordedTremor(path, hand_preset, damping, axes)
    torque = tremor.torque(np.clip(signals.t - signals.t[0], tremor.time[0], tremor.duration))
    return replace(signals, channels={**signals.channels, TORQUE_CHANNELS[0]: torque[:, 0],
                                      TORQUE_CHANNELS[1]: torque[:, 1]})
