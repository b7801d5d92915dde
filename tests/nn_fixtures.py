"""Small network checkpoints and tremor histories shared by the network tests."""
from __future__ import annotations

import numpy as np
import torch

from predictor_fmu.predictor import TremorHistory
from tremor_networks import NetworkSettings
from tremor_networks.architectures import build_network
from tremor_networks.checkpoint import Checkpoint

LOW, HIGH = -0.3, 0.5   # N*m: the min-max constants of the tremor torque channel


def make_checkpoint(rate_hz=200.0, horizon=20, input_samples=200, inputs=("tau_fe",)):
    torch.manual_seed(4)
    model = build_network(NetworkSettings("seq_cnn_lstm1"), input_samples, len(inputs), horizon)
    with torch.no_grad():   # non-trivial BatchNorm statistics, as after training
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.uniform_(-0.5, 0.5)
                m.running_var.uniform_(0.5, 2.0)
    scaler = {"low": {c: LOW for c in inputs}, "high": {c: HIGH for c in inputs}}
    return Checkpoint(NetworkSettings("seq_cnn_lstm1"), input_samples, horizon, rate_hz, inputs, inputs[:1],
                      scaler, model.state_dict())


def eager_forecast(checkpoint, window):
    """The checkpoint's network run by torch itself on ``window`` (N*m, oldest first), scaled
    in and out by the fixture's min-max constants: the reference the engines must meet."""
    model = checkpoint.build_model()
    x = torch.tensor((np.asarray(window) - LOW) / (HIGH - LOW), dtype=torch.float32).reshape(1, -1, 1)
    with torch.no_grad():
        return model(x).numpy()[0] * (HIGH - LOW) + LOW


def observed_history(n, seed=0):
    history = TremorHistory(400, 2)
    rng = np.random.default_rng(seed)
    t = 0.005 * np.arange(n)
    for k in range(n):
        history.push([0.1 * np.sin(2 * np.pi * 4.0 * t[k] + 1.0), 0.2 * np.sin(2 * np.pi * 5.0 * t[k])
                      + 0.01 * rng.standard_normal()])
    return history
