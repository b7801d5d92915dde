"""Joint encoders and an IMU gyroscope: what a wrist exoskeleton measures of the motion.

Encoders (one per axis, read at every communication point, no latency)::

    q_meas = LSB * round((q + n_q) / LSB),   LSB = 2 pi / 2**encoder_bits,   n_q ~ N(0, encoder_noise^2)

Gyroscope (one rate per axis, sampled at its own rate ``gyro_rate``, each sample available
``gyro_latency`` s after it was taken; a reading at t is the newest available sample)::

    dq_meas(t_j) = dq(t_j) + b(t_j) + n_j,   n_j ~ N(0, (gyro_noise_density^2) gyro_rate),
    b(t_j+1) = b(t_j) + gyro_bias_random_walk / sqrt(gyro_rate) * w_j,   b(t_0) ~ N(0, gyro_bias_initial^2)

``dq(t_j)`` between two communication points is interpolated linearly (the true rate is
only known at those points). Before the first sample arrives the gyroscope reads 0.

Defaults (the class of sensors such a device carries; order-of-magnitude values of the
class, not one device's calibration):

* encoders: 14-bit magnetic absolute encoders on the joint axes (the AS5047P / AS5048A
  class: 14 bit per turn, LSB 0.022 deg = 3.8e-4 rad, output noise of the order of 1 LSB);
  ``encoder_noise`` 2e-4 rad RMS;
* gyroscope: a MEMS IMU of the BMI088 / ICM-20948 class: rate noise density
  0.014 deg/s/sqrt(Hz) = 2.4e-4 rad/s/sqrt(Hz) (BMI088 datasheet), output data rate
  1 kHz, about 2 ms from sampling to the controller (digital low-pass group delay plus
  the SPI/CAN transfer); bias random walk 2e-5 rad/s^2/sqrt(Hz), the order that Allan
  variance analyses report for consumer MEMS gyroscopes; turn-on bias left after a
  start-up calibration 0.5 deg/s = 8.7e-3 rad/s RMS.

The EMG envelopes are not measured here: the tremor source delays them itself
(``emg_delay``). Noise streams are seeded (``seed``): encoders, gyroscope noise and
gyroscope bias each draw from their own stream, so changing one never changes another.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from cosim_common.settings import ProblemList, setting

N_AXES = 2
MAX_LATENCY = 0.1  # s


@dataclass
class SensorSettings:
    """Encoder and gyroscope options (SI units)."""

    encoder_bits: int = setting(14, "", "encoder resolution per turn (bits), [4, 32]")
    encoder_noise: float = setting(2e-4, "rad", "encoder white noise before quantisation (RMS), [0, 0.1]")
    gyro_noise_density: float = setting(2.4e-4, "rad/s", "gyroscope rate noise density (rad/s/sqrt(Hz)), [0, 0.1]")
    gyro_bias_random_walk: float = setting(2e-5, "rad/s2", "gyroscope bias random walk (rad/s^2/sqrt(Hz)), [0, 0.1]")
    gyro_bias_initial: float = setting(8.7e-3, "rad/s", "gyroscope turn-on bias (RMS over seeds), [0, 1]")
    gyro_rate: float = setting(1000.0, "Hz", "gyroscope output data rate, [1, 100000]")
    gyro_latency: float = setting(0.002, "s", f"gyroscope sample-to-reading latency, [0, {MAX_LATENCY:g}]")
    seed: int = setting(0, "", "seed of the noise and bias streams, [0, 2**31-1]")

    @property
    def encoder_lsb(self) -> float:
        """Angle of one encoder count (rad)."""
        return 2.0 * math.pi / 2.0 ** self.encoder_bits

    @property
    def encoder_std(self) -> float:
        """Standard deviation of the encoder error, noise and quantisation together (rad)."""
        return math.sqrt(self.encoder_noise ** 2 + self.encoder_lsb ** 2 / 12.0)

    @property
    def gyro_std(self) -> float:
        """Standard deviation of one gyroscope sample's white noise (rad/s)."""
        return self.gyro_noise_density * math.sqrt(self.gyro_rate)

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_integer("encoder_bits", self.encoder_bits, 4, 32, "bits")
        p.check_range("encoder_noise", self.encoder_noise, 0.0, 0.1, "rad")
        p.check_range("gyro_noise_density", self.gyro_noise_density, 0.0, 0.1, "rad/s/sqrt(Hz)")
        p.check_range("gyro_bias_random_walk", self.gyro_bias_random_walk, 0.0, 0.1, "rad/s^2/sqrt(Hz)")
        p.check_range("gyro_bias_initial", self.gyro_bias_initial, 0.0, 1.0, "rad/s")
        p.check_range("gyro_rate", self.gyro_rate, 1.0, 1e5, "Hz")
        p.check_range("gyro_latency", self.gyro_latency, 0.0, MAX_LATENCY, "s")
        p.check_integer("seed", self.seed, 0, 2 ** 31 - 1)
        return p


@dataclass(frozen=True)
class Measurement:
    """One reading: encoder angles [RUD, FE] (rad), gyroscope rates [RUD, FE] (rad/s) and,
    for checking only, the gyroscope bias in the reported sample (rad/s)."""

    q: np.ndarray
    dq: np.ndarray
    gyro_bias: np.ndarray


class SensorsCore:
    """``make_step(t, q, dq)`` -> ``Measurement`` at t from the true state at t; call it
    once per communication point, in order of time."""

    def __init__(self, settings: SensorSettings, start_time: float = 0.0):
        ProblemList(settings.validate()).raise_if_any("sensor settings")
        self.settings = s = settings
        encoder, gyro_noise, gyro_bias = np.random.SeedSequence(s.seed).spawn(3)
        self._encoder_rng = np.random.default_rng(encoder)
        self._gyro_rng = np.random.default_rng(gyro_noise)
        self._bias_rng = np.random.default_rng(gyro_bias)
        self._bias = self._bias_rng.normal(0.0, s.gyro_bias_initial, N_AXES)
        self._period = 1.0 / s.gyro_rate
        self._bias_step = s.gyro_bias_random_walk * math.sqrt(self._period)
        self._start = float(start_time)
        self._next_sample = 0                 # index j of the next gyroscope sample, t_j = start + j / rate
        self._last_t: float | None = None
        self._last_dq = np.zeros(N_AXES)
        self._in_flight: deque = deque()      # (arrival time, rate sample, bias in it)
        self._reading = (np.zeros(N_AXES), np.zeros(N_AXES))
        self._rngs = (self._encoder_rng, self._gyro_rng, self._bias_rng)

    def checkpoint(self):
        """What ``make_step`` changes (the random streams' states included), for ``restore``:
        a step redone from it draws the same noise."""
        return (tuple(rng.bit_generator.state for rng in self._rngs), self._bias.copy(), self._next_sample,
                self._last_t, self._last_dq.copy(), tuple(self._in_flight), self._reading)

    def restore(self, checkpoint) -> None:
        states, bias, self._next_sample, self._last_t, last_dq, in_flight, self._reading = checkpoint
        for rng, state in zip(self._rngs, states):
            rng.bit_generator.state = state
        self._bias, self._last_dq, self._in_flight = bias.copy(), last_dq.copy(), deque(in_flight)

    def make_step(self, t: float, q, dq) -> Measurement:
        s = self.settings
        q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
        noise = self._encoder_rng.normal(0.0, s.encoder_noise, N_AXES) if s.encoder_noise > 0 else 0.0
        lsb = s.encoder_lsb
        q_meas = lsb * np.round((q + noise) / lsb)
        self._sample_gyro(t, dq)
        # a tolerance on arrival, so a latency of whole steps is not lost to rounding of t
        while self._in_flight and self._in_flight[0][0] <= t + 1e-9 * self._period:
            _, rate, bias = self._in_flight.popleft()
            self._reading = (rate, bias)
        return Measurement(q_meas, self._reading[0].copy(), self._reading[1].copy())

    def _sample_gyro(self, t: float, dq: np.ndarray) -> None:
        """Take every gyroscope sample due up to t (the true rate interpolated linearly
        between the previous communication point and t)."""
        s = self.settings
        while True:
            t_j = self._start + self._next_sample * self._period
            if t_j > t + 1e-9 * self._period:
                break
            if self._last_t is None or t <= self._last_t:
                rate = dq
            else:
                w = (t_j - self._last_t) / (t - self._last_t)
                rate = self._last_dq + w * (dq - self._last_dq)
            white = self._gyro_rng.normal(0.0, s.gyro_std, N_AXES) if s.gyro_std > 0 else 0.0
            self._in_flight.append((t_j + s.gyro_latency, rate + self._bias + white, self._bias.copy()))
            if self._bias_step > 0:
                self._bias = self._bias + self._bias_rng.normal(0.0, self._bias_step, N_AXES)
            self._next_sample += 1
        self._last_t, self._last_dq = t, dq.copy()
