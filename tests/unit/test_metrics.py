"""Unit tests of the run metrics on synthetic recorded signals."""
import math
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremorsim.metrics import add_suppression, band_rms, compute_metrics, format_table, summary_lines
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
    in_window = np.count_nonzero(t >= 1.0)  # every metric skips the first second
    assert metrics.samples_outside_torque_limits == in_window  # 11.5 N*m > the radial limit
    assert metrics.samples_outside_rom == 0
    assert metrics.fallbacks == np.count_nonzero(t > 9.0)
    assert_allclose(metrics.step_time["master"], (1e-4, 1e-4, 1e-4))
    assert_allclose(metrics.real_time_factor, 50.0)
    baseline = compute_metrics(run_of({**signals, "plant.q_rud": reference + 2 * tremor,
                                       "plant.q_fe": reference + 2 * tremor}))
    add_suppression(metrics, baseline, "double")
    assert_allclose(metrics.suppression_vs["double"], [0.5, 0.25], rtol=2e-2)
    assert "ratio vs double" in format_table([metrics])


def test_torque_splits_into_its_static_and_tremor_band_parts_over_one_window():
    t = H * np.arange(3000)
    static, tremor = np.array([0.15, 0.5]), np.array([0.02, 0.08])
    torques = [s + a * np.sin(2 * np.pi * 5.0 * t) for s, a in zip(static, tremor)]
    torques[1][0] = 4.0  # a start-up spike inside the settling second: outside the window
    signals = {"plant.q_rud": np.zeros_like(t), "plant.q_fe": 0.01 * np.sin(2 * np.pi * 5.0 * t),
               "controller.tau_exo_rud": torques[0], "controller.tau_exo_fe": torques[1]}
    m = compute_metrics(run_of(signals))
    assert m.window == (1.0, 15.0)
    # a constant's RMS is itself; a sine's RMS is its amplitude over sqrt(2)
    assert_allclose(m.torque_static_rms, static, rtol=2e-3)
    assert_allclose(m.torque_tremor_rms, tremor / math.sqrt(2), rtol=2e-2)
    assert_allclose(m.torque_peak, static + tremor, rtol=1e-3)  # the spike at t = 0 is not counted
    assert any("counter-tremor" in line for line in summary_lines(m))


def recorded_tremor_run(rud_share: float, replay_axes: str | None = None):
    t = H * np.arange(1000)
    tremor = 0.1 * np.sin(2 * np.pi * 5.0 * t)
    parameters = {} if replay_axes is None else {"mode": "replay", "replay_axes": replay_axes}
    run = run_of({"plant.q_rud": 0.01 * rud_share * tremor, "plant.q_fe": 0.01 * tremor,
                  "tremor.tau_tremor_rud": rud_share * tremor, "tremor.tau_tremor_fe": tremor})
    run.metadata["fmus"] = {"tremor": {"parameters": parameters}}
    return run


@pytest.mark.parametrize("rud_share,replay_axes,driven", [
    (1.0, None, (True, True)),       # the synthetic tremor drives both axes
    (0.02, None, (False, True)),     # RUD only the coupling of an FE tremor
    (1.0, "fe", (False, True)),      # a record replayed on FE only, whatever RUD carries
    (1.0, "both", (True, True)),
])
def test_axes_without_tremor_get_no_ratio(rud_share, replay_axes, driven):
    m = compute_metrics(recorded_tremor_run(rud_share, replay_axes))
    assert m.tremor_axes == driven
    base = compute_metrics(recorded_tremor_run(rud_share, replay_axes))
    add_suppression(m, base, "itself")
    ratios = m.suppression_vs["itself"]
    assert [not math.isnan(r) for r in ratios] == list(driven)
    assert_allclose([r for r in ratios if not math.isnan(r)], 1.0)
    if not driven[0]:
        assert "RUD: no tremor" in " ".join(summary_lines(m))
