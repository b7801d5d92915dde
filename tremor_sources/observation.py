"""What a sensor reports of a continuous-time signal: the value some time ago, plus noise.

In the co-simulation the plant holds its tremor input over each step, so a predictor
that read the very sample the plant integrates would cancel it perfectly.
A sensor instead reports the signal ``delay`` seconds late::

    observed(t) = signal(t - delay) + noise(t),    noise ~ N(0, noise_std^2) per axis

A delay that is not a whole number of communication steps is **interpolated, not
rejected**: the sources' signals are functions of continuous time (the synthetic tremor
is analytic; a replayed record is linearly interpolated on its 1 kHz grid, as for the
true output), so the delayed value is the signal at ``t - delay`` exactly as a sensor with
that transport delay would sample it. Before the first measurement has arrived
(``t - delay < start_time``) the sensor reports 0 without noise: nothing has been measured
yet, and inventing a past the plant never had would be worse.

Noise is white: one draw per ``read`` (one per communication point), from its own seeded
stream, so the noise does not change the signal and the same seed reproduces it.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

# s: tolerance on "has the first measurement arrived", so t - delay = start_time that is
# off by rounding (t accumulated as k h) still counts as measured
ARRIVAL_TOLERANCE = 1e-12


class DelayedSensor:
    """Reads ``signal(t)`` (shape (width,)) ``delay`` s late with white noise.

    Args:
        signal: the true signal as a function of time (s).
        width: number of channels.
        delay: transport delay (s), >= 0.
        start_time: time of the first possible measurement (the simulation start, s).
        noise_std: standard deviation of the white noise, in the signal's unit (0: none).
        rng: the noise stream (``numpy.random.Generator``); needed when ``noise_std > 0``.
    """

    def __init__(self, signal: Callable, width: int, delay: float, start_time: float,
                 noise_std: float = 0.0, rng: np.random.Generator | None = None):
        if noise_std > 0 and rng is None:
            raise ValueError("a noisy sensor needs its random stream (rng)")
        self.signal = signal
        self.delay = float(delay)
        self.start_time = float(start_time)
        self.noise_std = float(noise_std)
        self.rng = rng
        self._nothing_yet = np.zeros(width)

    def measured_time(self, t: float) -> float:
        """The time (s) whose signal the reading at ``t`` shows (once a measurement arrived)."""
        return max(t - self.delay, self.start_time)

    def read(self, t: float, value=None) -> np.ndarray:
        """The reading at time ``t`` (s); call it once per communication point, in order
        (each call draws the next noise sample). ``value``: the signal at
        ``measured_time(t)``, when the caller has evaluated it already (default: evaluated here)."""
        noise = self.rng.normal(0.0, self.noise_std, self._nothing_yet.shape) if self.noise_std > 0 else 0.0
        if t - self.delay < self.start_time - ARRIVAL_TOLERANCE:
            return self._nothing_yet
        return (self.signal(self.measured_time(t)) if value is None else value) + noise
