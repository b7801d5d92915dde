"""The constraint losses of eq. 2.9-2.11 and the scores of eq. 2.5-2.7."""
from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from tremor_networks.losses import total_loss
from tremor_networks.metrics import forecast_metrics


def _equations(y, g, gamma1, gamma2):
    """Eq. 2.8-2.11 written out term by term over every window and step."""
    n, horizon = y.shape
    mse = np.mean((y - g) ** 2)
    loss1 = np.mean([((y[i, t + 1] - y[i, t]) - (g[i, t + 1] - g[i, t])) ** 2
                     for i in range(n) for t in range(horizon - 1)])
    loss2 = np.mean([((y[i, t + 2] + y[i, t] - 2 * y[i, t + 1]) - (g[i, t + 2] + g[i, t] - 2 * g[i, t + 1])) ** 2
                     for i in range(n) for t in range(horizon - 2)])
    return mse + gamma1 * loss1 + gamma2 * loss2, mse


@pytest.mark.parametrize("gamma1, gamma2", [(0.0, 0.0), (0.1, 0.0), (0.1, 0.01), (1.0, 0.1)])
def test_total_loss_matches_the_equations(gamma1, gamma2):
    rng = np.random.default_rng(3)
    y, g = rng.random((5, 12)), rng.random((5, 12))
    total, mse = total_loss(torch.tensor(g), torch.tensor(y), gamma1, gamma2)
    want_total, want_mse = _equations(y, g, gamma1, gamma2)
    assert_allclose(float(mse), want_mse, rtol=1e-12)
    assert_allclose(float(total), want_total, rtol=1e-12)


def test_difference_losses_ignore_an_offset_but_not_noise():
    y = torch.linspace(0, 1, 20).repeat(3, 1)
    offset = total_loss(y + 0.1, y, 1.0, 1.0)
    assert_allclose(float(offset[0]), float(offset[1]), rtol=1e-6)   # only the MSE sees a constant offset
    wiggle = y + 0.01 * torch.tensor([(-1.0) ** k for k in range(20)])
    assert float(total_loss(wiggle, y, 1.0, 1.0)[0]) > 10 * float(total_loss(wiggle, y)[0])


def test_metrics_against_their_definitions():
    rng = np.random.default_rng(0)
    truth = rng.random((50, 4))
    guess = 0.5 * truth + 0.2 + 0.05 * rng.standard_normal((50, 4))
    scores = forecast_metrics(truth, guess)
    y, g = truth.ravel(), guess.ravel()
    assert_allclose(scores["rmse"], np.sqrt(np.mean((y - g) ** 2)), rtol=1e-12)
    assert_allclose(scores["r2"], 1 - np.sum((y - g) ** 2) / np.sum((y - y.mean()) ** 2), rtol=1e-12)
    assert_allclose(scores["pearson"], np.corrcoef(y, g)[0, 1], rtol=1e-12)
    assert_allclose(scores["pearson_per_step"], [np.corrcoef(truth[:, k], guess[:, k])[0, 1] for k in range(4)],
                    rtol=1e-12)
    assert scores["windows"] == 50 and len(scores["rmse_per_step"]) == 4


def test_perfect_and_shifted_forecasts():
    truth = np.random.default_rng(1).random((10, 3))
    perfect = forecast_metrics(truth, truth)
    assert_allclose([perfect["rmse"], perfect["r2"], perfect["pearson"]], [0.0, 1.0, 1.0], atol=1e-12)
    shifted = forecast_metrics(truth, truth + 0.1)
    assert_allclose(shifted["rmse"], 0.1, rtol=1e-12)
    assert_allclose(shifted["pearson"], 1.0, rtol=1e-12)
    assert shifted["r2"] < 1.0
    with pytest.raises(ValueError, match="two .* arrays of one shape"):
        forecast_metrics(truth, truth[:, :2])
