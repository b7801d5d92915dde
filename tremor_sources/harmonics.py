"""Sums of harmonics with random sine and cosine amplitudes (the authors' generator).

The TAWE authors build both their tracking references and their synthetic tremor the same
way: per axis, components at given frequencies, each with a sine and a cosine amplitude
drawn uniformly in ``[-half_range, half_range]``:

    x(t) = sum_i a_i sin(2 pi f_i t) + b_i cos(2 pi f_i t)

Tracking reference (thesis 3.2.2): 10 components at 0.2..0.4 Hz, +-0.2 rad, RUD scaled by
0.5. Parkinsonian tremor (thesis 3.2.3): 7 components at 3, 3.5, .., 6 Hz, +-0.1 N*m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class HarmonicSignal:
    """``x_j(t) = sum_i sin_amplitudes[j, i] sin(w_i t) + cos_amplitudes[j, i] cos(w_i t)``.

    Attributes:
        frequencies: component frequencies (Hz), shape (n,).
        sin_amplitudes, cos_amplitudes: per axis and component, shape (axes, n), in the
            signal's unit (rad for references, N*m for tremor torques).
    """

    frequencies: np.ndarray
    sin_amplitudes: np.ndarray
    cos_amplitudes: np.ndarray

    @classmethod
    def random(cls, frequencies, half_range: float, seed: int, axis_scales=(1.0, 1.0)) -> "HarmonicSignal":
        """Amplitudes uniform in ``[-half_range, half_range]`` times each axis's scale,
        drawn from ``numpy.random.default_rng(seed)`` (sine block first, then cosine)."""
        frequencies = np.asarray(frequencies, dtype=float)
        rng = np.random.default_rng(seed)
        scales = np.asarray(axis_scales, dtype=float)[:, None]
        shape = (len(scales), len(frequencies))
        sin_amplitudes = rng.uniform(-half_range, half_range, size=shape) * scales
        cos_amplitudes = rng.uniform(-half_range, half_range, size=shape) * scales
        return cls(frequencies, sin_amplitudes, cos_amplitudes)

    def _phases(self, t) -> np.ndarray:
        return 2.0 * np.pi * np.multiply.outer(np.asarray(t, dtype=float), self.frequencies)

    def value(self, t) -> np.ndarray:
        """Signal at times ``t`` (s): shape ``t.shape + (axes,)``."""
        phase = self._phases(t)
        return np.sin(phase) @ self.sin_amplitudes.T + np.cos(phase) @ self.cos_amplitudes.T

    def rate(self, t) -> np.ndarray:
        """Time derivative at ``t`` (signal unit per s)."""
        phase = self._phases(t)
        omega = 2.0 * np.pi * self.frequencies
        return (np.cos(phase) * omega) @ self.sin_amplitudes.T - (np.sin(phase) * omega) @ self.cos_amplitudes.T


def quasi_periodic_reference(seed: int, n_components: int = 10, f_low: float = 0.2,
                             f_high: float = 0.4, half_range: float = 0.2,
                             rud_scale: float = 0.5) -> HarmonicSignal:
    """The authors' tracking reference [RUD, FE] (rad): ``n_components`` evenly spaced
    in ``[f_low, f_high]`` Hz, amplitudes uniform in +-``half_range`` rad, RUD scaled."""
    return HarmonicSignal.random(np.linspace(f_low, f_high, n_components), half_range, seed,
                                 axis_scales=(rud_scale, 1.0))
