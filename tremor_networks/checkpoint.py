"""Checkpoints: a trained network with everything needed to serve it, loadable without
unpickling arbitrary objects.

The file is ``torch.save`` of a dict holding only plain values: ``format``, ``version``,
``metadata`` (a JSON string: architecture and its settings, window shape, sampling rate,
horizon, channel names, the min-max scaling constants, window / preprocessing / training
settings, training history and test metrics) and ``state_dict`` (name -> tensor). It is
read with ``torch.load(weights_only=True)``, which refuses anything else.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from tremor_networks.settings import NetworkSettings

FORMAT = "tremor-networks-checkpoint"
VERSION = 1


class CheckpointError(ValueError):
    """A file that is not a usable tremor-networks checkpoint (the message says why)."""


@dataclass
class Checkpoint:
    """A network and its serving contract. ``scaler``: ``{"low": {channel: value}, "high":
    {...}}`` in the channels' units (V, rad, N*m); ``rate_hz`` (Hz) of the windows;
    ``input_samples`` x ``inputs`` in, ``horizon`` samples of ``targets[0]`` out."""

    network: NetworkSettings
    input_samples: int
    horizon: int
    rate_hz: float
    inputs: tuple
    targets: tuple
    scaler: dict
    state_dict: dict
    window: dict = field(default_factory=dict)
    preprocess: dict = field(default_factory=dict)
    training: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    subject: str = ""

    def metadata(self) -> dict:
        return {"architecture": self.network.architecture, "network": self.network.to_dict(),
                "input_samples": self.input_samples, "horizon": self.horizon, "rate_hz": self.rate_hz,
                "inputs": list(self.inputs), "targets": list(self.targets), "scaler": self.scaler,
                "window": self.window, "preprocess": self.preprocess, "training": self.training,
                "metrics": self.metrics, "subject": self.subject}

    def build_model(self):
        """The network with these weights, on the CPU, in evaluation mode."""
        from tremor_networks.architectures import build_network

        model = build_network(self.network, self.input_samples, len(self.inputs), self.horizon)
        try:
            model.load_state_dict(self.state_dict, strict=True)
        except RuntimeError as exc:
            raise CheckpointError(f"the weights do not fit a {self.network.architecture} network of "
                                  f"{self.input_samples} x {len(self.inputs)} -> {self.horizon}: {exc}") from None
        return model.eval()

    def scale(self, channel: str, x):
        low, high = self.scaler["low"][channel], self.scaler["high"][channel]
        return (x - low) / (high - low)

    def unscale(self, channel: str, y):
        low, high = self.scaler["low"][channel], self.scaler["high"][channel]
        return y * (high - low) + low


def save_checkpoint(path, checkpoint: Checkpoint) -> Path:
    import torch

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().to("cpu").contiguous() for k, v in checkpoint.state_dict.items()}
    torch.save({"format": FORMAT, "version": VERSION, "metadata": json.dumps(checkpoint.metadata()),
                "state_dict": state}, path)
    return path


def load_checkpoint(path) -> Checkpoint:
    """Read a checkpoint (tensors and plain values only; ``CheckpointError`` otherwise)."""
    import pickle

    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no such checkpoint: {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError) as exc:
        raise CheckpointError(f"{path} is not a tremor-networks checkpoint (or holds objects other than "
                              f"tensors and plain values): {str(exc).splitlines()[0]}") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a tremor-networks checkpoint (no format {FORMAT!r})")
    if data.get("version") != VERSION:
        raise CheckpointError(f"{path} is checkpoint version {data.get('version')!r}; this code reads {VERSION}")
    meta = json.loads(data["metadata"])
    return Checkpoint(network=NetworkSettings.from_mapping(meta["network"]), input_samples=meta["input_samples"],
                      horizon=meta["horizon"], rate_hz=meta["rate_hz"], inputs=tuple(meta["inputs"]),
                      targets=tuple(meta["targets"]), scaler=meta["scaler"], state_dict=data["state_dict"],
                      window=meta["window"], preprocess=meta["preprocess"], training=meta["training"],
                      metrics=meta["metrics"], subject=meta["subject"])
