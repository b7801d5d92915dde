"""Scores of section 2.3.1 on windowed forecasts (numpy only): RMSE (eq. 2.5), Pearson's r
(eq. 2.6) and R^2 (eq. 2.7, about the mean of the true values), over every test window and
horizon step together (the thesis's tables) and per horizon step.

``predictor_fmu.evaluation.score_forecasts`` scores a predictor stepped through a torque
record (two axes, warm-up flags); these are windows of one scaled channel, hence this
small module rather than a reuse.
"""
from __future__ import annotations

import numpy as np


def _scores(truth: np.ndarray, guess: np.ndarray, axis) -> tuple:
    residual = truth - guess
    rmse = np.sqrt(np.mean(residual**2, axis=axis))
    spread_truth = truth - truth.mean(axis=axis, keepdims=True)
    spread_guess = guess - guess.mean(axis=axis, keepdims=True)
    ss_tot = np.sum(spread_truth**2, axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        r2 = 1.0 - np.sum(residual**2, axis=axis) / ss_tot
        pearson = np.sum(spread_truth * spread_guess, axis=axis) / np.sqrt(ss_tot * np.sum(spread_guess**2, axis=axis))
    return rmse, r2, pearson


def forecast_metrics(truth, guess) -> dict:
    """``truth``/``guess`` (n_windows, horizon): ``rmse``, ``r2``, ``pearson`` over all
    values, and ``rmse_per_step``, ``r2_per_step``, ``pearson_per_step`` (horizon,) lists.
    R^2 and r are NaN where the truth (or, for r, the forecast) does not vary."""
    truth, guess = np.asarray(truth, dtype=float), np.asarray(guess, dtype=float)
    if truth.shape != guess.shape or truth.ndim != 2 or truth.shape[0] < 2:
        raise ValueError(f"forecast_metrics needs two (n_windows >= 2, horizon) arrays of one shape, "
                         f"got {truth.shape} and {guess.shape}")
    rmse, r2, pearson = _scores(truth.ravel(), guess.ravel(), None)
    steps = _scores(truth, guess, 0)
    return {"rmse": float(rmse), "r2": float(r2), "pearson": float(pearson), "windows": int(truth.shape[0]),
            "rmse_per_step": steps[0].tolist(), "r2_per_step": steps[1].tolist(),
            "pearson_per_step": steps[2].tolist()}
