"""Sums of harmonics with random sine and cosine amplitudes (the authors' generator).

The TAWE authors build both their tracking references and their synthetic tremor the same
way: per axis, components at given frequencies, each with a sine and a cosine amplitude
drawn uniformly in ``[-half_range, half_range]``:

    x(t) = sum_i a_i sin(2 pi f_i t) + b_i cos(2 pi f_i t)

Tracking reference (thesis 3.2.2): 10 components at 0.2..0.4 Hz, +-0.2 rad, RUD scaled by
0.5, and bounded: the thesis's references stay inside the wrist's range of motion, which the
controller enforces, while a free draw can leave it (seed 1 reaches 0.457 rad radial
deviation, beyond the 0.44 rad bound), so an axis whose draw leaves it is scaled down to fit
(``HarmonicSignal.fitted_into``). Parkinsonian tremor (thesis 3.2.3): 7 components at 3, 3.5, .., 6 Hz, +-0.1 N*m.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wrist_model.hand import RANGE_OF_MOTION

# the span over which a reference's extremes are found: its period (the inverse of its
# frequency spacing), at most this long, sampled this finely
FIT_SPAN_MAX = 600.0  # s
FIT_STEP = 1e-3       # s
# how far inside the range of motion a reference stays: on the bound, the controller's soft
# state bound would be only just active at each peak, and solvers part there
RANGE_MARGIN = 0.01   # rad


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

    def fitted_into(self, bounds, span: float) -> "HarmonicSignal":
        """This signal with each axis's amplitudes scaled down (never up) so that its values
        over [0, ``span``] s stay within that axis's ``bounds[j] = (low, high)``, low <= 0 <=
        high (the extremes of a grid of ``FIT_STEP``: between its points the signal can pass a
        bound by about 1e-6 of its amplitude)."""
        t = np.arange(0.0, span, min(FIT_STEP, 0.02 / float(np.max(self.frequencies))))
        values = self.value(t)
        scales = np.ones(values.shape[1])
        for j, (low, high) in enumerate(bounds):
            top, bottom = values[:, j].max(), values[:, j].min()
            if top > high:
                scales[j] = min(scales[j], high / top)
            if bottom < low:
                scales[j] = min(scales[j], low / bottom)
        return HarmonicSignal(self.frequencies, self.sin_amplitudes * scales[:, None],
                              self.cos_amplitudes * scales[:, None])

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
                             rud_scale: float = 0.5,
                             bounds=(RANGE_OF_MOTION["rud"], RANGE_OF_MOTION["fe"])) -> HarmonicSignal:
    """The authors' tracking reference [RUD, FE] (rad): ``n_components`` evenly spaced
    in ``[f_low, f_high]`` Hz, amplitudes uniform in +-``half_range`` rad, RUD scaled; an
    axis that comes closer than ``RANGE_MARGIN`` to its ``bounds`` (rad; default the wrist's
    range of motion) over its period (``1 / spacing``, the exact period when ``f_low`` is a
    multiple of the spacing, as by default; at most ``FIT_SPAN_MAX``) is scaled down to
    stay that far inside."""
    frequencies = np.linspace(f_low, f_high, n_components)
    spacing = (f_high - f_low) / (n_components - 1) if n_components > 1 else 0.0
    span = min(1.0 / spacing if spacing > 0 else 1.0 / f_low, FIT_SPAN_MAX)
    return HarmonicSignal.random(frequencies, half_range, seed, axis_scales=(rud_scale, 1.0)).fitted_into(
        [(min(low + RANGE_MARGIN, 0.0), max(high - RANGE_MARGIN, 0.0)) for low, high in bounds], span)
