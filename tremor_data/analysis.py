"""Spectral and timing measures of tremor signals: dominant frequency, EMG-to-motion lag."""
from __future__ import annotations

import numpy as np

TREMOR_BAND_HZ = (2.0, 15.0)  # covers Parkinsonian (3-6 Hz) and essential (4-12 Hz) tremor


def _parabolic_peak(y: np.ndarray, k: int) -> float:
    """Sub-sample offset of the vertex through ``y[k-1], y[k], y[k+1]`` (in samples)."""
    if k <= 0 or k >= y.size - 1:
        return 0.0
    denominator = y[k - 1] - 2 * y[k] + y[k + 1]
    return 0.0 if denominator == 0 else 0.5 * (y[k - 1] - y[k + 1]) / denominator


def power_spectrum(x: np.ndarray, fs: float, segment_s: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """Welch power spectral density of ``x`` (mean removed per segment) with Hann segments of
    ``segment_s`` (s, shortened to the signal), zero-padded 4x; returns ``(f Hz, psd)``."""
    from scipy.signal import welch

    nperseg = int(min(x.size, round(segment_s * fs)))
    return welch(x, fs=fs, nperseg=nperseg, nfft=4 * nperseg, detrend="constant")


def dominant_frequency(x: np.ndarray, fs: float, band=TREMOR_BAND_HZ, segment_s: float = 10.0) -> float:
    """Frequency (Hz) of the largest spectral peak of ``x`` (sampled at ``fs`` Hz) inside
    ``band``, refined by a parabola through the log power around the peak."""
    f, psd = power_spectrum(np.asarray(x, dtype=float), fs, segment_s)
    inside = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    if inside.size < 3:
        raise ValueError(f"the band {band[0]:g}-{band[1]:g} Hz holds fewer than 3 spectral lines "
                         f"at {fs:g} Hz over {x.size} samples")
    k = inside[np.argmax(psd[inside])]
    log_psd = np.log(np.maximum(psd, np.finfo(float).tiny))
    return float(f[k] + _parabolic_peak(log_psd, k) * (f[1] - f[0]))


def lag_of_max_correlation(driver: np.ndarray, response: np.ndarray, fs: float,
                           max_lag_s: float, min_lag_s: float = 0.0) -> float:
    """The lag (s) in ``[min_lag_s, max_lag_s]`` at which ``response`` best matches
    ``driver`` delayed, i.e. the maximum of their normalised cross-correlation; positive
    means the response follows the driver. Both sampled together at ``fs`` (Hz)."""
    from scipy.signal import correlate, correlation_lags

    a = np.asarray(driver, dtype=float) - np.mean(driver)
    b = np.asarray(response, dtype=float) - np.mean(response)
    if a.shape != b.shape:
        raise ValueError(f"driver and response must have the same length, got {a.size} and {b.size}")
    xcorr = correlate(b, a, mode="full", method="fft") / (np.linalg.norm(a) * np.linalg.norm(b))
    lags = correlation_lags(b.size, a.size, mode="full")
    window = np.flatnonzero((lags >= round(min_lag_s * fs)) & (lags <= round(max_lag_s * fs)))
    k = window[np.argmax(xcorr[window])]
    return float((lags[k] + _parabolic_peak(xcorr, k)) / fs)
