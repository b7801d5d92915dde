"""The forecast guard: per axis, the forecast falls back to the hold (the newest observed
sample over the horizon) once the observed tremor rings above the tremor band.

Why: in the measured loop the predictor reads the estimator's tremor estimate. With a hand
whose inertia differs from the model's, that estimate carries a share of the controller's
own command (the model explains the command's effect wrongly), and the controller cancels
the forecast of it: a loop through the forecast. Inside the tremor band that loop is
harmless (with the hold or a good forecast, whose gain there is about 1, it converges,
and even corrects the cancellation for the hand's inertia), but above the band BMFLC and
the networks forecast with gains of 2 to 20, where the hold has 1, and the loop runs away
there (measured, README's measured-loop section: the heavy hand at 10-15 Hz, the hold
stable). Nothing in the tremor lies above the band, so a growing share of the observed
signal's power up there is that loop ringing: the guard measures it and, past
``guard_share``, hands the controller the hold for the rest of the run (latched: a hand
whose loop rang once keeps ringing with the forecast).

Measure, per axis and sample: the observed sample ``x`` through a fourth-order
Butterworth high-pass at ``guard_frequency`` (bilinear transform, cut-off pre-warped),
``y``; the running means (time constant ``guard_window``) of ``y^2`` and ``x^2``; the guard
trips when ``mean(y^2) > max(guard_share^2 mean(x^2), guard_floor^2)``, once the backend
forecasts from data. The floor keeps an axis without tremor, whose estimate is the
filter's noise and lies mostly above the band, from tripping, and short bursts too
(measured above 12 Hz: 0.003-0.008 N.m on the replayed subjects' RUD, which has none;
1-2 N.m in a runaway, which passes 0.05 N.m within 0.2-0.5 s of starting to grow).
The high-pass's fourth order keeps the band's own leak through it small (at half the
cut-off, 1/16 of the amplitude), so that on a matched hand the share stays near its floor
(0.04-0.09 measured, 12 Hz, the heavy hand with the hold included) and the threshold
(0.15 in the measured scenarios) keeps a margin.
"""
from __future__ import annotations

import math

import numpy as np

HIGHPASS_ORDER = 4


def highpass_sections(frequency: float, sample_time: float) -> np.ndarray:
    """Second-order sections ``[b0, b1, b2, 1, a1, a2]`` (rows) of a fourth-order Butterworth
    high-pass at ``frequency`` (Hz): each pole pair of the analogue prototype through the
    bilinear transform with the cut-off pre-warped."""
    c = 1.0 / math.tan(math.pi * frequency * sample_time)   # s -> c (1 - z^-1) / (1 + z^-1), unit cut-off
    sections = []
    for k in range(HIGHPASS_ORDER // 2):
        q2 = 2.0 * math.sin(math.pi * (2 * k + 1) / (2 * HIGHPASS_ORDER))   # s^2 + q2 s + 1 (low-pass poles)
        # high-pass section s^2 / (s^2 + q2 s + 1) with s -> 1 / s' keeps the poles: 1 / (1 + q2 s' + s'^2)
        norm = c * c + q2 * c + 1.0
        b = np.array([c * c, -2.0 * c * c, c * c]) / norm
        a = np.array([1.0, 2.0 * (1.0 - c * c) / norm, (c * c - q2 * c + 1.0) / norm])
        sections.append(np.concatenate([b, a]))
    return np.array(sections)


class ForecastGuard:
    """``update(sample, armed)`` per observed sample; ``apply(forecast, sample)`` then gives
    the forecast the controller gets. ``tripped`` (per axis): the hold is in force."""

    def __init__(self, frequency: float, share: float, floor: float, window: float, sample_time: float,
                 axes: int = 2):
        self.sections = highpass_sections(frequency, sample_time)
        self.share_squared, self.floor_squared = share * share, floor * floor
        self.weight = 1.0 - math.exp(-sample_time / window)
        self._state = np.zeros((len(self.sections), 2, axes))   # transposed direct form II, per section
        self._power = np.zeros((2, axes))                        # running means of y^2 and x^2
        self.tripped = np.zeros(axes, dtype=bool)
        self._saved = None

    def update(self, sample, armed: bool, replace: bool = False) -> None:
        """Take the observed sample (``replace``: it replaces the newest one, the same time's
        input changed: the measure restarts from before it); trip where it rings, if ``armed``."""
        if replace and self._saved is not None:
            self._state, self._power, self.tripped = (v.copy() for v in self._saved)
        else:
            self._saved = (self._state.copy(), self._power.copy(), self.tripped.copy())
        x = np.asarray(sample, dtype=float)
        y = x
        for (b0, b1, b2, _, a1, a2), w in zip(self.sections, self._state):
            out = b0 * y + w[0]
            w[0] = b1 * y - a1 * out + w[1]
            w[1] = b2 * y - a2 * out
            y = out
        self._power += self.weight * (np.stack([y * y, x * x]) - self._power)
        if armed:
            self.tripped |= self._power[0] > np.maximum(self.share_squared * self._power[1], self.floor_squared)

    @property
    def share(self) -> np.ndarray:
        """The measured share of the observed signal's RMS above the cut-off, per axis."""
        return np.sqrt(self._power[0] / np.maximum(self._power[1], 1e-300))

    def apply(self, forecast: np.ndarray, sample) -> np.ndarray:
        """``forecast`` (N, axes) with the tripped axes' columns replaced by ``sample``'s value."""
        if not self.tripped.any():
            return forecast
        guarded = np.array(forecast, dtype=float)
        guarded[:, self.tripped] = np.asarray(sample, dtype=float)[self.tripped]
        return guarded
