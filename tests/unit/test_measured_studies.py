"""The measured-loop studies' measures, on signals with known answers."""
import math
from pathlib import Path

import numpy as np
import pytest

from tremorsim.measured_studies import estimation_quality, survival
from orchestrator.recorder import RunData

H = 0.005


def test_survival_is_the_share_of_the_ideal_suppression_kept():
    assert survival(0.2, 0.6) == pytest.approx(0.5)     # ideal removes 80 %, measured 40 %
    assert survival(0.2, 0.2) == pytest.approx(1.0)
    assert math.isnan(survival(1.0, 0.5))               # nothing to keep


def test_estimation_quality_finds_the_lag_and_the_errors():
    t = H * np.arange(2000)
    tremor = np.vstack([0.1 * np.sin(2 * np.pi * 5 * t), 0.05 * np.sin(2 * np.pi * 4 * t + 1)])
    late = np.roll(tremor, 3, axis=1)                   # the estimate 3 steps (15 ms) late
    signals = {"time": t, "estimator.nis": np.full_like(t, 4.0)}
    for i, axis in enumerate(("rud", "fe")):
        signals[f"plant.q_{axis}"] = np.zeros_like(t)
        signals[f"plant.dq_{axis}"] = np.zeros_like(t)
        signals[f"estimator.q_est_{axis}"] = np.full_like(t, 1e-4 * (i + 1))
        signals[f"estimator.dq_est_{axis}"] = np.full_like(t, -2e-3)
        signals[f"tremor.tau_tremor_{axis}"] = tremor[i]
        signals[f"estimator.tau_tremor_est_{axis}"] = late[i]
    q = estimation_quality(RunData(Path("."), signals, {}, True))
    assert q.angle_rms == pytest.approx((1e-4, 2e-4)) and q.rate_rms == pytest.approx((2e-3, 2e-3))
    assert q.tremor_lag == pytest.approx((0.015, 0.015)) and min(q.tremor_r2) > 0.999
    assert max(q.tremor_r2_at_zero_lag) < 0.9 and q.nis_mean == 4.0


@pytest.mark.parametrize("group", ["posture", "tracking", "robustness", "intent", "tawe"])
def test_every_row_has_an_ideal_and_a_measured_scenario_and_a_baseline_that_take_its_overrides(group):
    from tremorsim.measured_studies import ROW_GROUPS
    from tremorsim.run import load_scenario

    def instances(scenario):
        return {i.name: i.parameters for i in scenario.instances}

    for label, row in ROW_GROUPS[group].items():
        ideal = instances(load_scenario(row.scenario, row.overrides))
        measured = instances(load_scenario(f"measured_{row.scenario}", row.overrides))
        assert "estimator" in measured and "estimator" not in ideal, label
        base = instances(load_scenario(*row.baseline))
        # the unsuppressed run keeps the row's tremor and hand, and its controller adds gravity compensation only
        controller = base["controller"]
        assert controller["mode"] == "pd" and not any(controller[f"pd_k{g}_{a}"] for g in "pd" for a in ("rud", "fe"))
        assert base["plant"].get("hand_preset") == ideal["plant"].get("hand_preset") == \
            measured["plant"].get("hand_preset"), label
        assert "tremor" in base and "tremor" in ideal, label
