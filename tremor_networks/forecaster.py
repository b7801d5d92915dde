"""The network inside the loop (thesis section 3.3): a backend with the predictor's
``forecast(history) -> (N, 2)`` contract that forecasts the tremor torque from a
checkpoint of a one-channel network (its input and target are the same signal, e.g. the
FE tremor torque at 200 Hz, 1 s in, 20 samples out).

The checkpoint must match what the caller runs: its sampling rate must be ``1 /
sample_time`` and its horizon ``horizon``, or construction fails naming both values. The
history is scaled with the checkpoint's min-max constants, the forecast scaled back to
the signal's unit. Axes ``fe`` (the thesis: RUD tremor taken as zero, forecast 0) or
``both`` (the same network on each axis, one batch of two).

Online fine-tuning (``adapt``; window-scaled checkpoints, ``scaling='window'``): the base
model adapts to the person wearing the device by retraining its final Dense layer (the
head) on the observed tremor, all else frozen. The engine then returns the head's input
``h`` with the window's mean ``m``, scale ``s`` and the linear predictor's share ``base``
(``architectures.ScaledParts``); the head ``W h + b`` and ``m + s (base + W h + b)`` are
computed here. Each step, the forecast made ``horizon`` samples ago meets its truth (the
newest ``horizon`` observed samples, kept in the predictor's ring buffer) and the head takes
one normalised-LMS step on the scaled error ``e``:
``W += rate e h^T / (|h|^2 + 1)`` (likewise ``b``), then a leak ``W -= leak (W - W0)``
back towards the base weights ``W0``. Normalised LMS is stable for ``0 < rate < 2`` whatever
the input's size when the error is fresh; here it arrives ``horizon`` steps late (delayed
LMS), which wants smaller steps, hence ``0 < rate <= 1`` (0.05 by default: slow, quiet
learning; 0.2 learns a new rhythm within seconds). The scaled error is clipped to +-``ERROR_CLIP``; a window whose RMS is
below ``adapt_min_rms`` (a silent sensor) is not learnt from; a non-finite head resets to the
base. Cost: one (horizon x features) outer product per step, no gradient through the network.

The learning never takes more than ``adapt_budget`` seconds of a step: each forecast whose
truth arrives joins a queue (at most ``horizon`` long; the oldest is dropped when full), and
the step learns from the queue, oldest first, only while the time it has spent learning plus
the expected cost of one more update (a running mean of the updates' measured times, seeded by
one update timed at construction) stays within the budget. Within the budget every update
runs in the step its truth arrives, and the forecasts are those of an unbounded adapter; on a
slow or busy machine learning lags, then drops its oldest lessons, and the step keeps its time.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np

from cosim_common.settings import SettingsError
from tremor_networks.checkpoint import Checkpoint, load_checkpoint
from tremor_networks.inference import DEFAULT_ENGINE   # torch-free at import

AXES_CHOICES = {"fe": (1,), "both": (0, 1)}   # columns of the predictor's [RUD, FE] history
RATE_TOLERANCE = 1e-6  # relative: 1 / 0.005 s is 200 Hz up to rounding
ERROR_CLIP = 5.0       # scaled units: a larger one-step surprise is an outlier, not a lesson
COST_SMOOTHING = 0.1   # weight of the newest update's time in the running mean of update times


class HeadAdapter:
    """The online fine-tuning of the head (module docstring): normalised-LMS steps on the
    forecasts whose truth has arrived, within ``budget`` seconds of learning per step (None:
    unbounded). ``weight (rows, horizon, features)``, ``bias (rows, horizon)``, one head per
    forecast axis, all starting at the base head; ``clock`` returns seconds (a test's fake)."""

    def __init__(self, weight: np.ndarray, bias: np.ndarray, rows: int, rate: float, leak: float,
                 min_rms: float, budget: float | None = None, clock=time.perf_counter):
        self.base_weight, self.base_bias = weight.astype(np.float64), bias.astype(np.float64)
        self.weight = np.repeat(self.base_weight[None], rows, axis=0)
        self.bias = np.repeat(self.base_bias[None], rows, axis=0)
        self.rate, self.leak, self.min_rms = rate, leak, min_rms
        self.budget, self._clock = budget, clock
        horizon, features = weight.shape
        # the parts of the last ``horizon`` forecasts, oldest first once full (a ring)
        self._m = np.zeros((horizon, rows))
        self._s = np.zeros((horizon, rows))
        self._base = np.zeros((horizon, rows, horizon))
        self._h = np.zeros((horizon, rows, features))
        self._next = 0
        self._stored = 0
        self.pending: deque = deque(maxlen=horizon)   # (m, s, base, h, truth) not yet learnt from
        self.updates = 0
        self.resets = 0
        self.dropped = 0          # lessons dropped from a full queue
        self.last_step_s = 0.0    # time spent learning in the last step
        self.cost_s = self._timed_update_cost(rows, horizon, features)

    def _timed_update_cost(self, rows: int, horizon: int, features: int) -> float:
        """One update's time on a silent lesson, which changes nothing (s below any floor)."""
        started = self._clock()
        self._update((np.zeros(rows), np.full(rows, -1.0), np.zeros((rows, horizon)), np.zeros((rows, features)),
                      np.zeros((horizon, rows))))
        return self._clock() - started

    def head(self, row: int, h: np.ndarray) -> np.ndarray:
        return self.weight[row] @ h + self.bias[row]

    def remember(self, m, s, base, h) -> None:
        """The parts of this step's forecast, per row."""
        i = self._next
        self._m[i], self._s[i], self._base[i], self._h[i] = m, s, base, h
        self._next = (i + 1) % self._m.shape[0]
        self._stored += 1

    def learn(self, truth: np.ndarray) -> None:
        """``truth (horizon, rows)``: the observed samples the oldest remembered forecast
        predicted (call before ``remember`` of this step, once ``horizon`` steps are stored):
        queued with that forecast's parts, then the queue learnt from within the budget."""
        if self._stored < self._m.shape[0]:
            return
        i = self._next   # the oldest entry: made horizon steps ago
        if len(self.pending) == self.pending.maxlen:
            self.dropped += 1
        self.pending.append((self._m[i].copy(), self._s[i].copy(), self._base[i].copy(), self._h[i].copy(),
                             np.array(truth, dtype=np.float64)))
        started = self._clock()
        spent = 0.0
        while self.pending and (self.budget is None or spent + self.cost_s <= self.budget):
            before = self._clock()
            self._update(self.pending.popleft())
            after = self._clock()
            self.cost_s += COST_SMOOTHING * ((after - before) - self.cost_s)
            spent = after - started
        self.last_step_s = spent

    def _update(self, lesson) -> None:
        m, s, base, h, truth = lesson
        for row in range(self.weight.shape[0]):
            if s[row] < self.min_rms:
                continue
            error = (truth[:, row] - m[row]) / s[row] - (base[row] + self.head(row, h[row]))
            np.clip(error, -ERROR_CLIP, ERROR_CLIP, out=error)
            gain = self.rate / (h[row] @ h[row] + 1.0)
            self.weight[row] += gain * np.outer(error, h[row])
            self.bias[row] += gain * error
            if self.leak:
                self.weight[row] -= self.leak * (self.weight[row] - self.base_weight)
                self.bias[row] -= self.leak * (self.bias[row] - self.base_bias)
            if not (np.isfinite(self.weight[row]).all() and np.isfinite(self.bias[row]).all()):
                self.weight[row], self.bias[row] = self.base_weight, self.base_bias
                self.resets += 1
            self.updates += 1


class NetworkForecast:
    """Forecasts with a trained network on the CPU, one thread (``tremor_networks.inference``).

    Args:
        checkpoint: path of a ``tremor_networks`` checkpoint (or a loaded ``Checkpoint``).
        sample_time: spacing of the observed samples in s (0.005 s = 200 Hz in the loop).
        horizon: samples to forecast, N (20 in the loop).
        axes: ``fe`` or ``both``.
        engine: ``compiled`` (the default, ``inference.DEFAULT_ENGINE``, the fastest: one C
            kernel for the whole network; ONNX Runtime with a warning when no C compiler
            works, or for the Y networks), ``onnxruntime`` or ``torchscript``
            (``inference.ENGINES``).
        adapt, adapt_rate, adapt_leak, adapt_min_rms, adapt_budget: online fine-tuning of the
            head (module docstring): on/off, normalised-LMS step (0, 1], leak towards the base
            head per step [0, 1), the window RMS (signal unit) below which nothing is learnt,
            the most time spent learning per step (s, (0, sample_time]; None: unbounded).
        weights: ``float32`` (exact), ``int8`` or ``float16`` (compiled only) weights of the large
            Dense layers, or ``rank32/16/8`` low-rank large Dense layers (``inference.WEIGHT_FORMATS``).

    ``input_samples`` is the history it needs (samples); ``ready(history)`` is False, and
    the forecast zero, until that many samples have been observed.
    """

    def __init__(self, checkpoint, sample_time: float, horizon: int, axes: str = "fe",
                 engine: str = DEFAULT_ENGINE, adapt: bool = False, adapt_rate: float = 0.05,
                 adapt_leak: float = 1e-4, adapt_min_rms: float = 1e-3, weights: str = "float32",
                 adapt_budget: float | None = None):
        from tremor_networks.inference import batch_runner, weight_problems

        ckpt = checkpoint if isinstance(checkpoint, Checkpoint) else load_checkpoint(checkpoint)
        problems = []
        if axes not in AXES_CHOICES:
            problems.append(f"axes must be one of {', '.join(map(repr, AXES_CHOICES))}, got {axes!r}")
        problems += weight_problems(engine, weights)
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
        if adapt and ckpt.network.scaling != "window":
            problems.append(f"online adaptation retrains the head of a window-scaled network (scaling 'window'); "
                            f"the checkpoint's scaling is {ckpt.network.scaling!r}")
        if adapt and not (isinstance(adapt_rate, (int, float)) and 0 < adapt_rate <= 1):
            problems.append(f"adapt_rate must be in (0, 1] (delayed normalised LMS is stable there), "
                            f"got {adapt_rate!r}")
        if adapt and not (isinstance(adapt_leak, (int, float)) and 0 <= adapt_leak < 1):
            problems.append(f"adapt_leak must be in [0, 1), got {adapt_leak!r}")
        if adapt and not (isinstance(adapt_min_rms, (int, float)) and adapt_min_rms >= 0):
            problems.append(f"adapt_min_rms must be >= 0 N.m, got {adapt_min_rms!r}")
        if adapt and adapt_budget is not None and not (
                isinstance(adapt_budget, (int, float)) and isinstance(sample_time, (int, float))
                and 0 < adapt_budget <= sample_time):
            problems.append(f"adapt_budget must be in (0, {sample_time!r}] s (the sample time) or None, "
                            f"got {adapt_budget!r}")
        if problems:
            raise SettingsError(problems, "network checkpoint for the predictor")
        self.checkpoint = ckpt
        self.engine = engine
        self.channel = ckpt.inputs[0]
        self.input_samples = ckpt.input_samples
        self.horizon = horizon
        self._columns = AXES_CHOICES[axes]
        self._axis_slice = slice(self._columns[0], self._columns[-1] + 1)   # the same columns (adjacent)
        low, high = ckpt.scaler["low"][self.channel], ckpt.scaler["high"][self.channel]
        self._low, self._span = low, high - low
        model = ckpt.build_model()
        self.adapter = None
        if adapt:
            from tremor_networks.architectures import ScaledParts

            head = model.body.out
            self.adapter = HeadAdapter(head.weight.detach().numpy(), head.bias.detach().numpy(),
                                       len(self._columns), adapt_rate, adapt_leak, adapt_min_rms, adapt_budget)
            model = ScaledParts(model)
        self._runner = batch_runner(model, self.input_samples, 1, len(self._columns), engine, weights)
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
        # every forecast axis in one numpy call each way (the same arithmetic per element)
        self._x_values[:, :, 0] = (window.T[self._axis_slice] - self._low) / self._span
        y = self._runner.run()
        if self.adapter is not None:
            return self._adapted_forecast(history, y)
        self._forecast[:, self._axis_slice] = (y * self._span + self._low).T
        return self._forecast

    def _adapted_forecast(self, history, parts: np.ndarray) -> np.ndarray:
        """Learn from the forecast whose truth just arrived, then forecast with the adapted
        head; ``parts`` rows ``[m, s, base (horizon), h]`` (the window-scaled model's unit
        is the signal's: its scaler is the identity)."""
        n = self.checkpoint.horizon
        adapter = self.adapter
        if history.samples_seen >= self.input_samples + n:
            adapter.learn(history.last(n)[:, self._columns])
        m, s, base, h = parts[:, 0], parts[:, 1], parts[:, 2:2 + n], parts[:, 2 + n:]
        adapter.remember(m, s, base, h)
        for row, column in enumerate(self._columns):
            self._forecast[:, column] = m[row] + s[row] * (base[row] + adapter.head(row, h[row]))
        return self._forecast
