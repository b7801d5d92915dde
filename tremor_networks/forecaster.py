"""The network inside the loop (thesis section 3.3): a backend with the predictor's
``forecast(history) -> (N, 2)`` contract that forecasts the tremor torque from a
checkpoint of a one-channel network (its input and target are the same signal, e.g. the
FE tremor torque at 200 Hz, 1 s in, 20 samples out).

The checkpoint must match what the caller runs: its sampling rate must be ``1 /
sample_time`` and its horizon ``horizon``, or construction fails naming both values. The
history is scaled with the checkpoint's min-max constants, the forecast scaled back to
the signal's unit. Axes ``fe`` (the thesis: RUD tremor taken as zero, forecast 0) or
``both`` (the same network on each axis, one batch of two).
"""
from __future__ import annotations

import numpy as np

from cosim_common.settings import SettingsError
from tremor_networks.checkpoint import Checkpoint, load_checkpoint

AXES_CHOICES = {"fe": (1,), "both": (0, 1)}   # columns of the predictor's [RUD, FE] history
RATE_TOLERANCE = 1e-6  # relative: 1 / 0.005 s is 200 Hz up to rounding


class NetworkForecast:
    """Forecasts with a trained network on the CPU, one thread (``tremor_networks.inference``).

    Args:
        checkpoint: path of a ``tremor_networks`` checkpoint (or a loaded ``Checkpoint``).
        sample_time: spacing of the observed samples in s (0.005 s = 200 Hz in the loop).
        horizon: samples to forecast, N (20 in the loop).
        axes: ``fe`` or ``both``.
        engine: ``onnxruntime`` (default, the faster) or ``torchscript`` (``inference.ENGINES``).

    ``input_samples`` is the history it needs (samples); ``ready(history)`` is False, and
    the forecast zero, until that many samples have been observed.
    """

    def __init__(self, checkpoint, sample_time: float, horizon: int, axes: str = "fe",
                 engine: str = "onnxruntime"):
        from tremor_networks.inference import ENGINES, batch_runner

        ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
        problems = []
        if axes not in AXES_CHOICES:
            problems.append(f"axes must be one of {', '.join(map(repr, AXES_CHOICES))}, got {axes!r}")
        if engine not in ENGINES:
            problems.append(f"engine must be one of {', '.join(map(repr, ENGINES))}, got {engine!r}")
        if not (isinstance(sample_time, (int, float)) and sample_time > 0):
            problems.append(f"sample_time must be > 0 s, got {sample_time!r}")
        elif abs(ckpt.rate_hz * sample_time - 1.0) > RATE_TOLERANCE:
            problems.append(f"the checkpoint was trained at {ckpt.rate_hz:g} Hz, but the predictor samples at "
                            f"{1.0 / sample_time:g} Hz (sample_time {sample_time:g} s)")
        if ckpt.horizon != horizon:
            problems.append(f"the checkpoint forecasts {ckpt.horizon} samples, but the predictor needs a horizon "
                            f"of {horizon} samples")
        if len(ckpt.inputs) != 1 or tuple(ckpt.inputs) != tuple(ckpt.targets):
            problems.append(f"the forecaster needs a one-channel network whose input is its target; the "
                            f"checkpoint maps {list(ckpt.inputs)} to {list(ckpt.targets)}")
        if problems:
            raise SettingsError(problems, "network checkpoint for the predictor")
        self.checkpoint = ckpt
        self.engine = engine
        self.channel = ckpt.inputs[0]
        self.input_samples = ckpt.input_samples
        self.horizon = horizon
        self._columns = AXES_CHOICES[axes]
        low, high = ckpt.scaler["low"][self.channel], ckpt.scaler["high"][self.channel]
        self._low, self._span = low, high - low
        self._runner = batch_runner(ckpt.build_model(), self.input_samples, 1, len(self._columns), engine)
        self._x_values = self._runner.input   # (batch, input_samples, 1), filled every step
        self._forecast = np.zeros((horizon, 2))

    def ready(self, history) -> bool:
        return history.samples_seen >= self.input_samples

    def forecast(self, history) -> np.ndarray:
        """The forecast for t + h .. t + N h, (N, 2) [RUD, FE] in the signal's unit (a view
        valid until the next call); zero until ``input_samples`` have been observed."""
        if history.samples_seen < self.input_samples:
            self._forecast[:] = 0.0
            return self._forecast
        if history.length < self.input_samples:
            raise ValueError(f"the history keeps {history.length} samples; the network needs {self.input_samples}")
        window = history.last(self.input_samples)
        for row, column in enumerate(self._columns):
            self._x_values[row, :, 0] = (window[:, column] - self._low) / self._span
        y = self._runner.run()
        for row, column in enumerate(self._columns):
            self._forecast[:, column] = y[row] * self._span + self._low
        return self._forecast
