"""Unit tests of the encoder and gyroscope models against their defining formulas."""
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from exo_hardware.sensors import SensorsCore, SensorSettings

H = 0.005
QUIET = dict(encoder_noise=0.0, gyro_noise_density=0.0, gyro_bias_random_walk=0.0, gyro_bias_initial=0.0)


def test_noiseless_encoder_rounds_to_the_nearest_count():
    sensors = SensorsCore(SensorSettings(encoder_bits=10, **QUIET))
    lsb = 2 * math.pi / 1024
    for k, q in enumerate(np.linspace(-1.0, 1.0, 41)):
        reading = sensors.make_step(k * H, [q, -q], [0.0, 0.0])
        assert_allclose(reading.q / lsb, np.round(reading.q / lsb), atol=1e-9)   # whole counts
        assert np.all(np.abs(reading.q - [q, -q]) <= lsb / 2 + 1e-15)


def test_encoder_error_has_the_stated_standard_deviation():
    s = SensorSettings(encoder_bits=14, encoder_noise=5e-4, seed=3)
    sensors = SensorsCore(s)
    rng = np.random.default_rng(0)
    truth = rng.uniform(-1, 1, (4000, 2))
    errors = np.array([sensors.make_step(k * H, q, [0.0, 0.0]).q - q for k, q in enumerate(truth)])
    # sample std of 8000 draws: within 5 % of sqrt(noise^2 + LSB^2 / 12) (about 6 sigma)
    assert abs(errors.std() / s.encoder_std - 1.0) < 0.05
    assert abs(errors.mean()) < 5 * s.encoder_std / math.sqrt(errors.size)


def test_gyro_reports_the_newest_sample_older_than_its_latency():
    # a rate ramp dq = a t, sampled at 300 Hz (not a divisor of 200 Hz), 7 ms latency
    s = SensorSettings(gyro_rate=300.0, gyro_latency=0.007, **QUIET)
    sensors = SensorsCore(s)
    a = np.array([2.0, -1.0])
    for k in range(80):
        t = k * H
        reading = sensors.make_step(t, [0.0, 0.0], a * t)
        arrived = np.arange(0, 1000) / 300.0
        arrived = arrived[arrived + 0.007 <= t + 1e-12]
        expected = a * arrived[-1] if arrived.size else np.zeros(2)
        assert_allclose(reading.dq, expected, atol=1e-12, err_msg=f"t = {t}")


def test_gyro_white_noise_follows_its_density_and_rate():
    s = SensorSettings(gyro_noise_density=3e-4, gyro_rate=200.0, gyro_latency=0.0,
                       gyro_bias_random_walk=0.0, gyro_bias_initial=0.0, seed=5)
    sensors = SensorsCore(s)
    readings = np.array([sensors.make_step(k * H, [0, 0], [0.1, 0.2]).dq for k in range(5000)])
    assert abs((readings - [0.1, 0.2]).std() / (3e-4 * math.sqrt(200.0)) - 1.0) < 0.05


def test_gyro_bias_is_a_random_walk_of_the_stated_intensity():
    s = SensorSettings(gyro_bias_random_walk=1e-3, gyro_rate=200.0, gyro_latency=0.0,
                       gyro_noise_density=0.0, gyro_bias_initial=0.0, encoder_noise=0.0, seed=11)
    sensors = SensorsCore(s)
    readings = [sensors.make_step(k * H, [0, 0], [0, 0]) for k in range(20001)]
    bias = np.array([r.gyro_bias for r in readings])
    assert_allclose(bias, [r.dq for r in readings], atol=0)          # zero true rate: the reading is the bias
    increments = bias[20::20] - bias[:-20:20]                         # over 0.1 s
    assert abs(increments.var() / (1e-6 * 0.1) - 1.0) < 0.1          # 2000 increments: about 3 sigma


def test_same_seed_same_readings_and_streams_are_independent():
    def run(**kw):
        sensors = SensorsCore(SensorSettings(**kw))
        return np.array([np.r_[r.q, r.dq] for r in (sensors.make_step(k * H, [0.1, 0.2], [0.3, 0.4])
                                                    for k in range(50))])
    assert_allclose(run(seed=4), run(seed=4), atol=0)
    assert not np.allclose(run(seed=4), run(seed=5))
    # no gyroscope noise: the encoder readings do not change
    assert_allclose(run(seed=4, gyro_noise_density=0.0)[:, :2], run(seed=4)[:, :2], atol=0)


def test_bad_settings_name_every_field():
    problems = SensorSettings(encoder_bits=2, gyro_rate=0.0, gyro_latency=-1.0).validate()
    assert [p.split()[0] for p in problems] == ["encoder_bits", "gyro_rate", "gyro_latency"]
    with pytest.raises(SettingsError):
        SensorsCore(SensorSettings(encoder_noise=float("nan")))
