"""The training loss of eq. 2.11: MSE (eq. 2.8) + gamma1 * Loss_1 (eq. 2.9, first
differences along the horizon) + gamma2 * Loss_2 (eq. 2.10, second differences).

Listing A.9 sums the derivative terms over the first 10 windows of a batch only; the
equations (and this module) average them over every window of the batch.
"""
from __future__ import annotations

import torch


def total_loss(guess: torch.Tensor, truth: torch.Tensor, gamma1: float = 0.0, gamma2: float = 0.0):
    """``(total, mse)`` for ``(batch, horizon)`` tensors; the difference terms are computed
    only when their weight is non-zero (plain MSE costs nothing extra)."""
    return error_loss(guess - truth, gamma1, gamma2)


def error_loss(error: torch.Tensor, gamma1: float = 0.0, gamma2: float = 0.0):
    """``(total, mse)`` of eq. 2.11 for a ``(batch, horizon)`` forecast error (in whatever
    unit the caller scaled it to)."""
    mse = torch.mean(error**2)
    total = mse
    # differences of the error = differences of the truth minus those of the forecast
    if gamma1:
        total = total + gamma1 * torch.mean(torch.diff(error, n=1, dim=1) ** 2)
    if gamma2:
        total = total + gamma2 * torch.mean(torch.diff(error, n=2, dim=1) ** 2)
    return total, mse
