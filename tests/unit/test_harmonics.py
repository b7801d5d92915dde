"""Unit tests of the harmonic generator shared by references and synthetic tremor."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremor_sources.harmonics import HarmonicSignal, quasi_periodic_reference


def test_rate_is_the_time_derivative():
    signal = quasi_periodic_reference(seed=4)
    t = np.linspace(0.0, 20.0, 2001)
    eps = 1e-6
    numeric = (signal.value(t + eps) - signal.value(t - eps)) / (2 * eps)
    assert_allclose(signal.rate(t), numeric, atol=1e-8)


def test_reference_has_the_authors_shape_and_is_seeded():
    signal = quasi_periodic_reference(seed=11)
    assert_allclose(signal.frequencies, np.linspace(0.2, 0.4, 10))
    assert np.all(np.abs(signal.sin_amplitudes[0]) <= 0.1) and np.all(np.abs(signal.sin_amplitudes[1]) <= 0.2)
    assert np.abs(signal.sin_amplitudes[1]).max() > 0.1  # FE is not scaled
    assert_allclose(quasi_periodic_reference(seed=11).value(3.7), signal.value(3.7), rtol=0, atol=0)
    assert not np.allclose(quasi_periodic_reference(seed=12).value(3.7), signal.value(3.7))


def test_single_component_is_a_sinusoid():
    signal = HarmonicSignal(np.array([2.0]), np.array([[0.3]]), np.array([[0.0]]))
    t = np.array([0.0, 0.125, 0.25])
    assert_allclose(signal.value(t)[:, 0], [0.0, 0.3, 0.0], atol=1e-15)


def test_reference_stays_inside_the_range_of_motion_over_its_period():
    """Seed 1's free draw reaches 0.457 rad radial deviation (beyond 0.44); fitted, RUD peaks
    RANGE_MARGIN inside the bound over the whole 45 s period, its shape kept (a common
    factor), and FE, which stays inside, is untouched."""
    from tremor_sources.harmonics import RANGE_MARGIN

    free = HarmonicSignal.random(np.linspace(0.2, 0.4, 10), 0.2, 1, axis_scales=(0.5, 1.0))
    fitted = quasi_periodic_reference(seed=1)
    t = np.arange(0.0, 45.0, 1e-4)
    assert free.value(t)[:, 0].max() > 0.45
    rud = fitted.value(t)[:, 0]
    assert rud.max() == pytest.approx(0.44 - RANGE_MARGIN, abs=1e-6) and rud.min() > -0.79 + RANGE_MARGIN
    factor = fitted.sin_amplitudes[0] / free.sin_amplitudes[0]
    assert_allclose(factor, factor[0]) and factor[0] < 1.0
    assert_allclose(fitted.cos_amplitudes[1], free.cos_amplitudes[1], rtol=0, atol=0)
    # the signal repeats after 1 / spacing: the fit holds beyond that period too
    assert_allclose(fitted.value(t[:1000] + 45.0), fitted.value(t[:1000]), atol=1e-12)
