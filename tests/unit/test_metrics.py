"""Unit tests of the run metrics on synthetic recorded signals."""
import math
from pathlib import Path

import numpy as np
from numpy.testing import assert_allclose

from tremorsim.metrics import add_suppression, band_rms, compute_metrics, format_table
from orchestrator.recorder import RunData

H = 0.005


def run_of(signals, name="run"):
    return RunData(Path(name), {"time": H * np.arange(len(next(iter(signals.values())))), **signals}, {}, True)


def test_band_rms_keeps_tremor_and_drops_slow_motion():
    t = H * np.arange(4000)
    tremor = 0.01 * np.sin(2 * np.pi * 5.0 * t)
    slow = 0.3 * np.sin(2 * np.pi * 0.3 * t)
    assert_allclose(band_rms(t[400:-400], (tremor + slow)[400:-400]), 0.01 / math.sqrt(2), rtol=0.02)


def test_tracking_limits_and_suppression():
    t = H * np.arange(2000)
    reference = 0.2 * np.sin(2 * np.pi * 0.3 * t)
    tremor = 0.02 * np.sin(2 * np.pi * 5.0 * t)
    signals = {"reference.ref_q_rud": reference, "reference.ref_q_fe": reference,
               "plant.q_rud": reference + tremor, "plant.q_fe": reference + 0.5 * tremor,
               "controller.tau_exo_rud": np.full_like(t, 11.5), "controller.tau_exo_fe": np.zeros_like(t),
               "controller.fallback_active": (t > 9.0).astype(float),
               "plant.dostep_time": np.full_like(t, 4e-5), "master.step_time": np.full_like(t, 1e-4)}
    metrics = compute_metrics(run_of(signals))
    assert_allclose(metrics.tracking_rms, [0.02 / math.sqrt(2), 0.01 / math.sqrt(2)], rtol=1e-3)
    assert_allclose(metrics.tracking_max, [0.02, 0.01], rtol=1e-3)
    assert metrics.samples_outside_torque_limits == len(t)  # 11.5 N*m > the radial limit
    assert metrics.samples_outside_rom == 0
    assert metrics.fallbacks == np.count_nonzero(t > 9.0)
    assert_allclose(metrics.step_time["master"], (1e-4, 1e-4, 1e-4))
    assert_allclose(metrics.real_time_factor, 50.0)
    baseline = compute_metrics(run_of({**signals, "plant.q_rud": reference + 2 * tremor,
                                       "plant.q_fe": reference + 2 * tremor}))
    add_suppression(metrics, baseline, "double")
    assert_allclose(metrics.suppression_vs["double"], [0.5, 0.25], rtol=2e-2)
    assert "ratio vs double" in format_table([metrics])
