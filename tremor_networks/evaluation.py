"""Scoring a checkpoint on a record: the record is preprocessed and windowed exactly as at
training (the checkpoint's preprocessing and window settings) and scaled with the
checkpoint's min-max constants, then the network forecasts the chosen part."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from tremor_networks.checkpoint import Checkpoint


def processed_signals(record_path, preprocess_settings, channels):
    """A record's processed signals; with the tremor torque channels (``tau_tremor_*``,
    the replay's inverse dynamics, for in-loop networks) when ``channels`` asks for them."""
    from tremor_data.formats import load_record
    from tremor_data.preprocessing import preprocess
    from tremor_sources.recorded_tremor import TORQUE_CHANNELS, with_tremor_torque

    if any(c in TORQUE_CHANNELS for c in channels):
        return with_tremor_torque(record_path, preprocess_settings)
    return preprocess(load_record(Path(record_path)), preprocess_settings)


def checkpoint_windows(checkpoint: Checkpoint, record_path, split: str = "test"):
    """``(inputs, targets)`` of ``split`` of the record at ``record_path``, in the
    checkpoint's scaling: inputs ``(n, samples, channels)``, targets ``(n, horizon)``."""
    from tremor_data.dataset import TremorDataset, WindowSettings
    from tremor_data.preprocessing import PreprocessSettings

    window = WindowSettings.from_mapping(checkpoint.window)
    processed = processed_signals(record_path, PreprocessSettings(**checkpoint.preprocess),
                                  (*window.inputs, *window.targets))
    dataset = TremorDataset(processed, window)
    windows = dataset.split(split)
    # TremorDataset scales with this record's own training part; map those values back to
    # the channel's unit and into the checkpoint's scaling (the network's input contract)
    def rescale(channels, scaled):
        return np.stack([checkpoint.scale(c, dataset.scaler.inverse(c, scaled[..., i]))
                         for i, c in enumerate(channels)], axis=-1).astype(np.float32)

    return (rescale(checkpoint.inputs, windows.inputs),
            rescale(checkpoint.targets, windows.targets)[..., 0])


def evaluate_checkpoint(checkpoint: Checkpoint, record_path, split: str = "test") -> dict:
    """RMSE (scaled and in the target's unit), R^2 and Pearson r of the checkpoint's
    forecasts on ``split`` of the record (``tremor_networks.metrics.forecast_metrics``)."""
    from tremor_networks.metrics import forecast_metrics
    from tremor_networks.training import predict

    inputs, targets = checkpoint_windows(checkpoint, record_path, split)
    scores = forecast_metrics(targets, predict(checkpoint.build_model(), inputs))
    target = checkpoint.targets[0]
    span = checkpoint.scaler["high"][target] - checkpoint.scaler["low"][target]
    scores["rmse_unit"] = scores["rmse"] * span
    return scores
