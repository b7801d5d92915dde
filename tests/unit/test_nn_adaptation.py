"""Online fine-tuning of the network's head inside the predictor: it equals the base model
until it has learnt, learns what the base model misses, stays put on a silent input, stays
bounded on a stationary one, and is refused for checkpoints or rates it cannot serve."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from cosim_common.settings import SettingsError
from predictor_fmu.predictor import PredictorSettings, TremorHistory
from tests.nn_fixtures import make_checkpoint
from tremor_networks import NetworkSettings
from tremor_networks.architectures import build_network
from tremor_networks.checkpoint import Checkpoint
from tremor_networks.forecaster import HeadAdapter, NetworkForecast

SAMPLES, HORIZON = 40, 6


def _checkpoint(perturb=0.0):
    torch.manual_seed(2)
    settings = NetworkSettings("mlp", mlp_units=(16, 8), output_activation="linear", scaling="window",
                               residual="linear")
    model = build_network(settings, SAMPLES, 1, HORIZON)
    with torch.no_grad():
        for p in model.body.out.parameters():
            p.add_(perturb * torch.randn_like(p))
    scaler = {"low": {"tau": 0.0}, "high": {"tau": 1.0}}
    return Checkpoint(settings, SAMPLES, HORIZON, 200.0, ("tau",), ("tau",), scaler, model.state_dict())


def _run(forecaster, signal):
    """Forecasts (n, HORIZON) of the FE column and the error of each forecast k = 1..HORIZON."""
    history = TremorHistory(100, 2)
    out = np.full((len(signal), HORIZON), np.nan)
    for i, value in enumerate(signal):
        history.push([0.0, value])
        if forecaster.ready(history):
            out[i] = forecaster.forecast(history)[:, 1]
    errors = np.full(len(signal), np.nan)
    for i in range(len(signal) - HORIZON):
        errors[i] = np.sqrt(np.mean((out[i] - signal[i + 1:i + 1 + HORIZON]) ** 2))
    return out, errors


def _signal(n=2400, f=4.3):
    t = 0.005 * np.arange(n)
    return 0.1 * np.sin(2 * np.pi * f * t) + 0.03 * np.sin(2 * np.pi * 2 * f * t + 0.5)


@pytest.mark.parametrize("engine", ["onnxruntime", "torchscript"])
def test_adapted_equals_the_base_before_it_has_learnt(engine):
    ckpt = _checkpoint(perturb=0.3)
    signal = _signal(SAMPLES + HORIZON - 1)   # the last forecast before the first truth arrives
    base, _ = _run(NetworkForecast(ckpt, 0.005, HORIZON, engine=engine), signal)
    adapted, _ = _run(NetworkForecast(ckpt, 0.005, HORIZON, engine=engine, adapt=True), signal)
    np.testing.assert_allclose(adapted[SAMPLES - 1:], base[SAMPLES - 1:], atol=1e-5)


def test_adaptation_learns_what_the_base_misses():
    # the base is the bare window-scaled network with a zero head and no linear fit: it
    # forecasts the window mean; adaptation must learn the oscillation
    ckpt = _checkpoint()
    signal = _signal()
    _, base = _run(NetworkForecast(ckpt, 0.005, HORIZON), signal)
    forecaster = NetworkForecast(ckpt, 0.005, HORIZON, adapt=True, adapt_rate=0.2)
    _, adapted = _run(forecaster, signal)
    late = slice(1900, 2350)
    assert np.nanmean(adapted[late]) < 0.5 * np.nanmean(base[late])
    assert forecaster.adapter.updates > 2000 and forecaster.adapter.resets == 0


def test_silent_input_leaves_the_head_alone_and_the_forecast_at_zero():
    forecaster = NetworkForecast(_checkpoint(perturb=0.3), 0.005, HORIZON, adapt=True, adapt_rate=1.0)
    rng = np.random.default_rng(0)
    signal = np.concatenate([np.zeros(600), 1e-6 * rng.standard_normal(600)])
    out, _ = _run(forecaster, signal)
    assert np.nanmax(np.abs(out)) < 1e-4
    np.testing.assert_array_equal(forecaster.adapter.weight[0], forecaster.adapter.base_weight)
    assert forecaster.adapter.updates == 0


def test_stationary_input_stays_bounded_at_the_largest_rate():
    # the base head is off (perturbed): adaptation works on it the whole run
    forecaster = NetworkForecast(_checkpoint(perturb=0.3), 0.005, HORIZON, adapt=True, adapt_rate=1.0)
    signal = 0.2 * np.sin(2 * np.pi * 5.0 * 0.005 * np.arange(3000))
    out, errors = _run(forecaster, signal)
    assert np.isfinite(out[SAMPLES:]).all() and np.nanmax(np.abs(out)) < 1.0
    assert np.nanmean(errors[-1000:]) <= np.nanmean(errors[SAMPLES:SAMPLES + 1000]) + 1e-3


def test_adaptation_is_refused_where_it_cannot_serve():
    with pytest.raises(SettingsError, match="scaling 'window'"):
        NetworkForecast(make_checkpoint(), 0.005, 20, adapt=True)
    with pytest.raises(SettingsError, match="adapt_rate"):
        NetworkForecast(_checkpoint(), 0.005, HORIZON, adapt=True, adapt_rate=1.5)
    problems = PredictorSettings(backend="nn", model_file="x", nn_adapt=1, nn_adapt_rate=0.0).validate()
    assert any("nn_adapt must be" in p for p in problems)
    assert any("nn_adapt_rate" in p for p in problems)


class _FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


class _CostlyAdapter(HeadAdapter):
    """An adapter whose every update takes ``cost`` seconds on a fake clock."""

    def __init__(self, base: HeadAdapter, budget, cost):
        self.clock, self.cost = _FakeClock(), cost
        super().__init__(base.base_weight, base.base_bias, base.weight.shape[0], base.rate, base.leak, base.min_rms,
                         budget, self.clock)

    def _update(self, lesson):
        self.clock.now += self.cost
        super()._update(lesson)


def _budgeted_run(budget, cost, signal):
    forecaster = NetworkForecast(_checkpoint(perturb=0.3), 0.005, HORIZON, adapt=True, adapt_rate=0.5)
    forecaster.adapter = adapter = _CostlyAdapter(forecaster.adapter, budget, cost)
    history = TremorHistory(100, 2)
    out, spent = [], []
    for value in signal:
        history.push([0.0, value])
        if forecaster.ready(history):
            out.append(forecaster.forecast(history)[:, 1].copy())
            spent.append(adapter.last_step_s)
    return np.array(out), np.array(spent), adapter


def test_learning_that_fits_its_budget_is_the_unbounded_adapters_and_stays_inside():
    signal = _signal(600)
    unbounded, _, reference = _budgeted_run(None, 2e-4, signal)
    bounded, spent, adapter = _budgeted_run(5e-4, 2e-4, signal)   # 0.2 ms per update, 0.5 ms per step
    np.testing.assert_array_equal(bounded, unbounded)
    assert adapter.updates == reference.updates > 500 and adapter.dropped == 0
    assert spent.max() <= 5e-4


def test_learning_without_time_for_an_update_waits_drops_the_oldest_and_keeps_the_base():
    signal = _signal(600)
    base = _run(NetworkForecast(_checkpoint(perturb=0.3), 0.005, HORIZON), signal)[0][SAMPLES - 1:]
    bounded, spent, adapter = _budgeted_run(5e-4, 6e-4, signal)   # one update is longer than the budget
    np.testing.assert_allclose(bounded, base, atol=1e-6)
    assert adapter.updates == 0 and len(adapter.pending) == HORIZON and adapter.dropped > 500
    assert spent.max() == 0.0


def test_the_learning_budget_is_checked_against_the_sample_time():
    problems = PredictorSettings(backend="nn", model_file="x", nn_adapt=True, nn_adapt_budget=0.006).validate()
    assert problems == ["nn_adapt_budget must be in (0, 0.005] s, got 0.006"]
    with pytest.raises(SettingsError, match=r"adapt_budget must be in \(0, 0.005\] s"):
        NetworkForecast(_checkpoint(), 0.005, HORIZON, adapt=True, adapt_budget=0.0)
