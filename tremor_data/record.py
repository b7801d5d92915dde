"""One tremor acquisition as loaded from disk: raw sEMG and IMU on their own time bases.

``TremorRecord`` holds the signals in SI units (V, m/s^2, rad/s, s) exactly as sampled:
sEMG at its rate (1925.93 Hz in the Pinheiro et al. dataset), the IMU at its own rate
(148.148 Hz) with its own timestamps. IMU axes are the sensor's x/y/z; which axis (and
sign) is wrist flexion-extension and which radial-ulnar deviation is part of the record
(``imu_axes``), so ``gyro_fe``/``gyro_rud`` follow the wrist conventions of
``wrist_model.hand`` (positive = extension, positive = radial deviation) whenever the
mapping is right.

``check_record`` enforces what every later step relies on (strictly increasing time,
declared rates that agree with the timestamps, finite samples) and raises ``RecordError``
naming the file, the channel and the problem.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# Pinheiro et al. dataset (reference document section 5)
PINHEIRO_EMG_RATE_HZ = 1925.93
PINHEIRO_IMU_RATE_HZ = 148.148
CONDITIONS = ("parkinson", "essential", "unknown")
AXES = ("x", "y", "z")
#: Relative disagreement allowed between a declared rate and the one the timestamps give.
RATE_TOLERANCE = 0.005


class RecordError(ValueError):
    """A record cannot be used; the message names the file, the channel and the problem."""

    def __init__(self, path, channel: str | None, problem: str):
        self.path = Path(path) if path is not None else None
        self.channel = channel
        self.problem = problem
        where = f"{self.path}" if self.path is not None else "record"
        if channel:
            where += f", channel '{channel}'"
        super().__init__(f"{where}: {problem}")


def parse_axis(spec: str, path=None, key: str = "imu_axes") -> tuple[int, float]:
    """``'+y'`` -> ``(1, +1.0)``: index of the sensor axis and the sign that maps it to the
    wrist's positive direction."""
    if not (isinstance(spec, str) and len(spec) == 2 and spec[0] in "+-" and spec[1] in AXES):
        raise RecordError(path, key, f"an axis must be written as +x, -x, +y, -y, +z or -z, got {spec!r}")
    return AXES.index(spec[1]), (1.0 if spec[0] == "+" else -1.0)


@dataclass
class TremorRecord:
    """Raw signals of one acquisition (SI units).

    Attributes:
        source: the file it came from (or where it will be written).
        subject: subject label, e.g. ``S1``.
        condition: ``parkinson``, ``essential`` or ``unknown``.
        emg_rate_hz, imu_rate_hz: declared sampling rates (Hz).
        t_emg: sEMG sample times (s), strictly increasing.
        emg_flexor, emg_extensor: raw sEMG of the flexor (FCU) and extensor (ECRL) (V).
        t_imu: IMU sample times (s), strictly increasing.
        gyro: angular velocity in sensor axes, shape (n_imu, 3) (rad/s).
        acc: specific force in sensor axes, shape (n_imu, 3) (m/s^2), or None.
        imu_axes: sensor axis of wrist FE and RUD with sign, e.g. ``{"fe": "+y", "rud": "+z"}``.
        notes: free text kept with the record (origin, units assumed, ...).
    """

    source: Path
    subject: str
    condition: str
    emg_rate_hz: float
    imu_rate_hz: float
    t_emg: np.ndarray
    emg_flexor: np.ndarray
    emg_extensor: np.ndarray
    t_imu: np.ndarray
    gyro: np.ndarray
    acc: np.ndarray | None = None
    imu_axes: dict = field(default_factory=lambda: {"fe": "+y", "rud": "+z"})
    notes: str = ""

    @property
    def duration(self) -> float:
        """Length of the sEMG recording (s)."""
        return float(self.t_emg[-1] - self.t_emg[0])

    def _gyro_axis(self, joint: str) -> np.ndarray:
        index, sign = parse_axis(self.imu_axes[joint], self.source)
        return sign * self.gyro[:, index]

    @property
    def gyro_fe(self) -> np.ndarray:
        """Wrist flexion-extension rate (rad/s, positive = extension) at ``t_imu``."""
        return self._gyro_axis("fe")

    @property
    def gyro_rud(self) -> np.ndarray:
        """Wrist radial-ulnar deviation rate (rad/s, positive = radial) at ``t_imu``."""
        return self._gyro_axis("rud")


def check_time(path, channel: str, t: np.ndarray, declared_rate_hz: float,
               tolerance: float = RATE_TOLERANCE, min_samples: int = 2) -> None:
    """Raise ``RecordError`` unless ``t`` is finite, strictly increasing and spaced at
    ``declared_rate_hz`` (Hz) within the relative ``tolerance`` on average."""
    if t.size < min_samples:
        raise RecordError(path, channel, f"has {t.size} sample(s), at least {min_samples} needed")
    if not np.all(np.isfinite(t)):
        row = int(np.flatnonzero(~np.isfinite(t))[0])
        raise RecordError(path, channel, f"time is not finite at sample {row} ({t[row]!r})")
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.flatnonzero(steps <= 0.0)[0])
        raise RecordError(path, channel, f"time is not strictly increasing: sample {k + 1} is at "
                          f"{t[k + 1]:.6f} s after {t[k]:.6f} s at sample {k}")
    measured = (t.size - 1) / (t[-1] - t[0])
    if abs(measured / declared_rate_hz - 1.0) > tolerance:
        raise RecordError(path, channel, f"declared rate {declared_rate_hz:g} Hz disagrees with the "
                          f"timestamps, which give {measured:.6g} Hz (allowed: within "
                          f"{tolerance:.1%})")


def check_record(record: TremorRecord, tolerance: float = RATE_TOLERANCE) -> TremorRecord:
    """Check shapes, time bases, rates and finiteness; return the record unchanged."""
    path = record.source
    if record.condition not in CONDITIONS:
        raise RecordError(path, "condition", f"must be one of {', '.join(CONDITIONS)}, "
                          f"got {record.condition!r}")
    for name in ("emg_rate_hz", "imu_rate_hz"):
        rate = getattr(record, name)
        if not (isinstance(rate, (int, float)) and np.isfinite(rate) and rate > 0):
            raise RecordError(path, name, f"must be a finite rate > 0 Hz, got {rate!r}")
    for joint in ("fe", "rud"):
        if joint not in record.imu_axes:
            raise RecordError(path, "imu_axes", f"names no sensor axis for '{joint}'")
        parse_axis(record.imu_axes[joint], path)
    # a few periods of the slowest tremor at least: shorter records are almost surely cut off
    check_time(path, "time", record.t_emg, record.emg_rate_hz, tolerance,
               min_samples=int(record.emg_rate_hz))
    for name in ("emg_flexor", "emg_extensor"):
        _check_samples(path, name, getattr(record, name), record.t_emg.size)
    check_time(path, "imu time", record.t_imu, record.imu_rate_hz, tolerance,
               min_samples=int(record.imu_rate_hz))
    for name in ("gyro", "acc"):
        values = getattr(record, name)
        if values is None and name == "acc":
            continue
        if values.ndim != 2 or values.shape != (record.t_imu.size, 3):
            raise RecordError(path, name, f"must have shape ({record.t_imu.size}, 3), got {values.shape}")
        for i, axis in enumerate(AXES):
            _check_samples(path, f"{name}_{axis}", values[:, i], record.t_imu.size)
    return record


def _check_samples(path, channel: str, values: np.ndarray, expected: int) -> None:
    if values.shape != (expected,):
        raise RecordError(path, channel, f"has {values.shape} samples, the time base has {expected}")
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise RecordError(path, channel, f"{int(bad.sum())} sample(s) are NaN or infinite, the "
                          f"first at sample {row}")
