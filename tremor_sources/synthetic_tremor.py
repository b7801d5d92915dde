"""Synthetic tremor torque at the wrist joints (thesis 3.2.3, the authors' generator).

Per axis [RUD, FE], ``components`` sinusoids evenly spaced in frequency, each with a sine
and a cosine amplitude uniform in ``+-amplitude`` N*m (``tremor_sources.harmonics``),
optionally multiplied by a slow amplitude envelope ``1 + depth sin(2 pi f_mod t + psi)``.
With an envelope the components are spaced over ``[f_low + f_mod, f_high - f_mod]`` so
the sidebands it creates stay inside the band: all the spectral power lies in
``[f_low, f_high]``.

Presets:

* ``parkinsonian``: 3-6 Hz, 7 components (3, 3.5, .., 6 Hz), +-0.1 N*m, steady amplitude:
  exactly the authors' tremor (RMS about 0.15 N*m per axis);
* ``essential``: 4-12 Hz, 17 components, +-0.06 N*m (a similar RMS), amplitude varying
  by +-50 % at 0.25 Hz;
* ``custom``: the band and amplitude fields of ``TremorSourceSettings``.

EMG envelopes are not synthesised: they are zero (V). ``tremor_sources.tremor_source`` holds
the settings that pick a preset.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tremor_sources.harmonics import HarmonicSignal


@dataclass(frozen=True)
class TremorPreset:
    """Band (Hz), number of components, sine/cosine half range (N*m), envelope depth (-)
    and envelope frequency (Hz)."""

    f_low: float
    f_high: float
    components: int
    amplitude: float
    modulation_depth: float
    modulation_frequency: float


TREMOR_PRESETS = {
    "parkinsonian": TremorPreset(3.0, 6.0, 7, 0.1, 0.0, 0.0),
    "essential": TremorPreset(4.0, 12.0, 17, 0.06, 0.5, 0.25),
}


class SyntheticTremor:
    """The synthetic tremor torque [RUD, FE] (N*m) as a function of time (s)."""

    def __init__(self, band: TremorPreset, seed: int):
        self.band = band
        self.seed = seed
        margin = band.modulation_frequency if band.modulation_depth > 0 else 0.0
        frequencies = np.linspace(band.f_low + margin, band.f_high - margin, band.components)
        self.harmonics = HarmonicSignal.random(frequencies, band.amplitude, seed)
        # the envelope's phase has its own stream so the amplitudes match the unmodulated case
        self.envelope_phase = float(np.random.default_rng([seed, 1]).uniform(0.0, 2 * np.pi))

    def envelope(self, t) -> np.ndarray:
        """Amplitude envelope (-) at times ``t`` (s)."""
        band = self.band
        t = np.asarray(t, dtype=float)
        return 1.0 + band.modulation_depth * np.sin(2 * np.pi * band.modulation_frequency * t
                                                     + self.envelope_phase)

    def torque(self, t) -> np.ndarray:
        """Tremor torque at times ``t`` (s): shape ``t.shape + (2,)`` (N*m)."""
        if self.band.modulation_depth == 0.0:   # a steady amplitude: the envelope is 1
            return self.harmonics.value(t)
        return self.harmonics.value(t) * self.envelope(t)[..., None]

    def envelopes(self, t) -> np.ndarray:
        """EMG envelopes [flexor, extensor] (V): not synthesised, zero."""
        return np.zeros(np.shape(t) + (2,))
