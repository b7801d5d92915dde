"""What ``tremorsim data info`` and ``tremorsim data spectrogram`` show: a record's rates,
duration and dominant tremor frequencies, and the spectrograms of thesis Fig. 2.2."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tremor_data.analysis import TREMOR_BAND_HZ, dominant_frequency
from tremor_data.preprocessing import ProcessedRecord
from tremor_data.record import TremorRecord

CHANNEL_LABELS = {"emg_extensor": "extensor (ECRL) sEMG envelope",
                  "emg_flexor": "flexor (FCU) sEMG envelope",
                  "angle_fe": "wrist flexion-extension angle",
                  "angle_rud": "wrist radial-ulnar deviation angle"}


def record_summary(record: TremorRecord, processed: ProcessedRecord, truth=None) -> dict:
    """Rates (declared and from the timestamps, Hz), duration (s), sample counts, and per
    processed channel the dominant frequency in the tremor band (Hz) and its amplitude
    (sqrt(2) x RMS; V or rad); with a synthetic subject's ``truth``, its key numbers."""
    summary = {
        "record": str(record.source), "subject": record.subject, "condition": record.condition,
        "duration_s": record.duration,
        "emg": {"declared_rate_hz": record.emg_rate_hz, "samples": int(record.t_emg.size),
                "measured_rate_hz": (record.t_emg.size - 1) / record.duration},
        "imu": {"declared_rate_hz": record.imu_rate_hz, "samples": int(record.t_imu.size),
                "measured_rate_hz": (record.t_imu.size - 1) / float(record.t_imu[-1] - record.t_imu[0]),
                "axes": dict(record.imu_axes), "accelerometer": record.acc is not None},
        "processed_rate_hz": processed.rate_hz,
        "channels": {name: {"dominant_frequency_hz": dominant_frequency(x, processed.rate_hz),
                            "amplitude": math.sqrt(2) * float(np.std(x)),
                            "unit": processed.units[name]}
                     for name, x in processed.channels.items()},
    }
    if truth is not None:
        s = truth.settings
        summary["truth"] = {"tremor_frequency_hz": s.tremor_frequency_hz,
                            "electromechanical_delay_s": s.electromechanical_delay_s,
                            "twitch_time_s": s.twitch_time_s,
                            "activation_to_torque_lag_s": truth.activation_to_torque_lag_s,
                            "fe_amplitude_rad": truth.fe_amplitude_rad,
                            "rud_amplitude_rad": truth.rud_amplitude_rad,
                            "hand_preset": s.hand_preset, "seed": s.seed}
    return summary


def format_summary(summary: dict) -> str:
    emg, imu = summary["emg"], summary["imu"]
    lines = [
        f"record    {summary['record']}",
        f"subject   {summary['subject']} ({summary['condition']})",
        f"duration  {summary['duration_s']:.3f} s",
        f"sEMG      {emg['declared_rate_hz']:g} Hz declared, {emg['measured_rate_hz']:.6g} Hz from the "
        f"timestamps, {emg['samples']} samples (flexor, extensor)",
        f"IMU       {imu['declared_rate_hz']:g} Hz declared, {imu['measured_rate_hz']:.6g} Hz from the "
        f"timestamps, {imu['samples']} samples (gyroscope{', accelerometer' if imu['accelerometer'] else ''}); "
        f"FE = {imu['axes']['fe']}, RUD = {imu['axes']['rud']}",
        f"dominant tremor frequency ({TREMOR_BAND_HZ[0]:g}-{TREMOR_BAND_HZ[1]:g} Hz) after the "
        f"section-2.2 preprocessing at {summary['processed_rate_hz']:g} Hz:",
    ]
    for name, c in summary["channels"].items():
        amplitude = (f"{math.degrees(c['amplitude']):.2f} deg" if c["unit"] == "rad"
                     else f"{c['amplitude'] * 1e6:.1f} uV")
        lines.append(f"  {name:<13} {c['dominant_frequency_hz']:6.2f} Hz   amplitude {amplitude:>10}   "
                     f"({CHANNEL_LABELS[name]})")
    if "truth" in summary:
        t = summary["truth"]
        lines.append(f"ground truth (synthetic, seed {t['seed']}, hand {t['hand_preset']}): "
                     f"{t['tremor_frequency_hz']:g} Hz, FE {math.degrees(t['fe_amplitude_rad']):.2f} deg, "
                     f"RUD {math.degrees(t['rud_amplitude_rad']):.2f} deg, electromechanical delay "
                     f"{t['electromechanical_delay_s'] * 1e3:.0f} ms + twitch {t['twitch_time_s'] * 1e3:.0f} ms "
                     f"-> activation-to-torque lag {t['activation_to_torque_lag_s'] * 1e3:.1f} ms")
    return "\n".join(lines)


def plot_spectrograms(processed: ProcessedRecord, path: Path, max_frequency_hz: float = 15.0,
                      segment_s: float = 2.0) -> Path:
    """Spectrograms (short-time Fourier, Kaiser segments of ``segment_s`` s, 90 % overlap) of
    the extensor and flexor envelopes and the FE angle, as thesis Fig. 2.2, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import spectrogram

    fs = processed.rate_hz
    nperseg = int(round(segment_s * fs))
    names = ("emg_extensor", "emg_flexor", "angle_fe")
    fig, axes = plt.subplots(len(names), 1, figsize=(10, 8.5), sharex=True, constrained_layout=True)
    for ax, letter, name in zip(axes, "abc", names):
        x = processed.channels[name]
        # Kaiser (beta 7): side lobes near -50 dB, below the colour scale, so a clean tremor
        # line shows as one ridge rather than a comb of Hann side lobes
        f, t, power = spectrogram(x, fs=fs, window=("kaiser", 7.0), nperseg=nperseg,
                                  noverlap=int(0.9 * nperseg), nfft=4 * nperseg, detrend="constant",
                                  scaling="density")
        keep = f <= max_frequency_hz
        db = 10 * np.log10(np.maximum(power[keep], power[keep].max() * 1e-12) / power[keep].max())
        mesh = ax.pcolormesh(t + processed.t[0], f[keep], db, shading="auto", cmap="viridis",
                             vmin=-40, vmax=0)
        peak = dominant_frequency(x, fs)
        ax.axhline(peak, color="w", lw=0.8, ls="--")
        ax.set_title(f"({letter}) {CHANNEL_LABELS[name]}: dominant {peak:.2f} Hz", loc="left", fontsize=10)
        ax.set_ylabel("frequency (Hz)")
        fig.colorbar(mesh, ax=ax, label="power (dB re max)")
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{processed.subject} ({processed.condition}): spectrograms after the section-2.2 "
                 f"preprocessing, {segment_s:g} s windows")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
