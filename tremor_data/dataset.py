"""Training data for the tremor predictors: chronological splits, min-max scaling fitted on
the training part only, and windows of past input / future output (thesis section 2.2).

``TremorDataset(processed, WindowSettings())`` splits one preprocessed record
in time: the first 80 % is the training data (of which the last 20 % is held out for
validation), the last 20 % the test data. The min-max scaler is fitted on the training
part alone (never on validation or test, whose scaled values may leave 0..1) and kept in the
dataset with the sampling rate, so a model can be served with exactly the same scaling.
Windows never cross a split boundary: each is ``input_s`` of the input channels followed by
``output_s`` of the target channels, as read-only views into the scaled arrays (no copies,
so 1 ms strides over a minute cost no memory).

Shapes: ``inputs (n_windows, input_samples, n_inputs)``, ``targets (n_windows,
output_samples, n_targets)``, float32.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim_common.settings import ProblemList, setting, settings_from_mapping
from tremor_data.preprocessing import PROCESSED_CHANNELS, ProcessedRecord

# channels a record gains from elsewhere: the tremor torque of the replay's inverse dynamics
# (tremor_sources.recorded_tremor.with_tremor_torque), the input of in-loop networks
DERIVED_CHANNELS = ("tau_tremor_rud", "tau_tremor_fe")

SPLITS = ("train", "validation", "test")


@dataclass
class WindowSettings:
    """Windowing and splitting of a processed record."""

    input_s: float = setting(1.0, "s", "input history per window, (0, 10]")
    output_s: float = setting(0.1, "s", "prediction horizon per window, (0, 2]")
    stride: int = setting(1, "", "samples between consecutive window starts, >= 1")
    test_fraction: float = setting(0.2, "1", "last part of the record kept for testing, (0, 0.5]")
    validation_fraction: float = setting(0.2, "1", "last part of the training data for validation, [0, 0.5]")
    inputs: tuple = setting(("emg_flexor", "emg_extensor", "angle_fe"), "", "input channels")
    targets: tuple = setting(("angle_fe",), "", "predicted channels")

    @classmethod
    def from_mapping(cls, options: dict) -> "WindowSettings":
        """Build from a dict (e.g. a JSON config); unknown keys are an error."""
        return settings_from_mapping(cls, options, "window settings")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_range("input_s", self.input_s, 0.0, 10.0, "s", low_open=True)
        p.check_range("output_s", self.output_s, 0.0, 2.0, "s", low_open=True)
        p.check_integer("stride", self.stride, 1, None, "samples")
        p.check_range("test_fraction", self.test_fraction, 0.0, 0.5, "(-)", low_open=True)
        p.check_range("validation_fraction", self.validation_fraction, 0.0, 0.5, "(-)")
        for name in ("inputs", "targets"):
            value = getattr(self, name)
            if not isinstance(value, tuple) or not value:
                p.append(f"{name} must be a non-empty tuple of channel names, got {value!r}")
                continue
            for channel in value:
                if channel not in PROCESSED_CHANNELS + DERIVED_CHANNELS:
                    p.append(f"{name}: unknown channel {channel!r}; channels: "
                             f"{', '.join(PROCESSED_CHANNELS + DERIVED_CHANNELS)}")
            if len(set(value)) != len(value):
                p.append(f"{name} names a channel twice: {value!r}")
        return p


@dataclass
class MinMaxScaler:
    """Per-channel ``(x - low) / (high - low)`` with ``low``/``high`` from the training part."""

    low: dict[str, float]
    high: dict[str, float]

    @classmethod
    def fit(cls, channels: dict[str, np.ndarray]) -> "MinMaxScaler":
        low, high = {}, {}
        for name, x in channels.items():
            low[name], high[name] = float(np.min(x)), float(np.max(x))
            if not high[name] > low[name]:
                raise ValueError(f"channel '{name}' is constant ({low[name]!r}) over the training "
                                 "part: min-max scaling needs a range")
        return cls(low, high)

    def transform(self, name: str, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=float) - self.low[name]) / (self.high[name] - self.low[name])

    def inverse(self, name: str, y: np.ndarray) -> np.ndarray:
        """Back to the channel's unit (V or rad)."""
        return np.asarray(y, dtype=float) * (self.high[name] - self.low[name]) + self.low[name]

    def to_dict(self) -> dict:
        return {"low": dict(self.low), "high": dict(self.high)}

    @classmethod
    def from_dict(cls, data: dict) -> "MinMaxScaler":
        return cls(dict(data["low"]), dict(data["high"]))


@dataclass
class WindowSplit:
    """Windows of one split. ``inputs``/``targets`` are read-only views; ``t_start`` (s) is
    the time of each window's first input sample; ``t_forecast`` (s) of its first target."""

    name: str
    inputs: np.ndarray
    targets: np.ndarray
    t_start: np.ndarray
    t_forecast: np.ndarray

    def __len__(self) -> int:
        return self.inputs.shape[0]


class TremorDataset:
    """One record, split in time, scaled with training statistics, cut into windows.

    Attributes: ``subject``, ``rate_hz`` (Hz), ``settings`` (``WindowSettings``),
    ``preprocess_settings``, ``scaler`` (``MinMaxScaler``, fitted on ``train`` only),
    ``input_samples``, ``output_samples``, ``bounds`` (split -> (first, stop) sample index
    into the processed grid).
    """

    def __init__(self, processed: ProcessedRecord, settings: WindowSettings | None = None):
        settings = settings or WindowSettings()
        ProblemList(settings.validate()).raise_if_any("window settings")
        self.subject = processed.subject
        self.rate_hz = processed.rate_hz
        self.settings = settings
        self.preprocess_settings = processed.settings
        self.input_samples = int(round(settings.input_s * processed.rate_hz))
        self.output_samples = int(round(settings.output_s * processed.rate_hz))
        self.bounds = self._split_bounds(processed.t.size)
        first, stop = self.bounds["train"]
        used = dict.fromkeys((*settings.inputs, *settings.targets))
        self.scaler = MinMaxScaler.fit({c: processed.channels[c][first:stop] for c in used})
        self._t = processed.t
        self._scaled = {role: np.column_stack([self.scaler.transform(c, processed.channels[c])
                                               for c in getattr(settings, role)]).astype(np.float32)
                        for role in ("inputs", "targets")}

    @classmethod
    def from_record(cls, record, preprocess_settings=None, settings: WindowSettings | None = None):
        """Preprocess a raw ``TremorRecord`` (section 2.2) and window it."""
        from tremor_data.preprocessing import preprocess

        return cls(preprocess(record, preprocess_settings), settings)

    def _split_bounds(self, n: int) -> dict[str, tuple[int, int]]:
        s = self.settings
        n_test = int(round(s.test_fraction * n))
        n_fit = n - n_test
        n_validation = int(round(s.validation_fraction * n_fit))
        bounds = {"train": (0, n_fit - n_validation), "validation": (n_fit - n_validation, n_fit),
                  "test": (n_fit, n)}
        window = self.input_samples + self.output_samples
        problems = ProblemList()
        for name, (first, stop) in bounds.items():
            if name == "validation" and stop == first:
                continue
            if stop - first < window:
                problems.append(f"the {name} part holds {stop - first} samples ({(stop - first) / self.rate_hz:.3g} s), "
                                f"fewer than one window of {window} ({window / self.rate_hz:g} s): use a "
                                f"longer record or shorter windows")
        problems.raise_if_any(f"windows of {self.subject}")
        return bounds

    def split(self, name: str) -> WindowSplit:
        """The windows of ``train``, ``validation`` or ``test``."""
        from numpy.lib.stride_tricks import sliding_window_view

        if name not in SPLITS:
            raise ValueError(f"split must be one of {', '.join(SPLITS)}, got {name!r}")
        first, stop = self.bounds[name]
        n_in, n_out, stride = self.input_samples, self.output_samples, self.settings.stride
        inputs = self._scaled["inputs"][first:stop]
        targets = self._scaled["targets"][first:stop]
        if stop - first < n_in + n_out:
            empty = np.empty((0, n_in, inputs.shape[1]), np.float32)
            return WindowSplit(name, empty, np.empty((0, n_out, targets.shape[1]), np.float32),
                               np.empty(0), np.empty(0))
        x = sliding_window_view(inputs[: stop - first - n_out], n_in, axis=0)[::stride]
        y = sliding_window_view(targets[n_in:], n_out, axis=0)[::stride]
        starts = first + np.arange(x.shape[0]) * stride
        return WindowSplit(name, x.transpose(0, 2, 1), y.transpose(0, 2, 1),
                           self._t[starts], self._t[starts + n_in])

    def torch_dataset(self, name: str):
        """A ``torch.utils.data.Dataset`` of ``(input, target)`` float32 tensors of ``name``."""
        from tremor_data.torch_dataset import WindowTensorDataset

        return WindowTensorDataset(self.split(name))

    def describe(self) -> str:
        lines = [f"{self.subject}: {self.rate_hz:g} Hz, windows of {self.input_samples} + "
                 f"{self.output_samples} samples, stride {self.settings.stride}"]
        for name in SPLITS:
            first, stop = self.bounds[name]
            lines.append(f"  {name:<10} {self._t[first] if stop > first else 0:8.3f} s .. "
                         f"{self._t[stop - 1] if stop > first else 0:8.3f} s  {len(self.split(name)):7d} windows")
        return "\n".join(lines)
