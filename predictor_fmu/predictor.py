"""Tremor predictor core: a history of the observed tremor and a swappable forecasting backend.

The predictor keeps the last ``history_length`` observed tremor samples [RUD, FE] (N*m,
thesis assumption A5) in a ring buffer; at each step t a backend turns that history into
a forecast for t + h .. t + N h (N = ``PREVIEW_STEPS``) of the loop's clock. The samples
come from a sensor (TremorSource ``tau_tremor_obs_*``) that delivers them ``tremor_delay`` s
late: the newest one was measured at t - tremor_delay, and the first
``ceil(tremor_delay / h)`` inputs precede the first measurement (the source reports 0
then), so no backend uses them. The predictor's ``tremor_delay`` must equal the source's
(both default to ``cosim_common.contract.TREMOR_DELAY``; the scenario loader reports a
mismatch).
Backends:

* ``none``: forecasts zero (the MPC without a tremor model);
* ``hold``: the newest observed sample over the whole horizon (the trivial baseline);
* ``bmflc``: ``predictor_fmu.bmflc`` (thesis eq. 3.16-3.26), forecasting tremor_delay + k h
  past its newest sample; zero until ``bmflc_window`` measured samples have been observed
  (``ready`` is False until then), as the thesis's loop waits for enough history;
* ``oracle``: the true future tremor, read from the tremor source's preview
  (``tau_tremor_future_*[k]``): an upper bound that only simulations have, for tables
  that show how much room a predictor has;
* ``nn``: a trained network (``tremor_networks.forecaster.NetworkForecast``, thesis 3.3)
  from the checkpoint ``model_file``; with a sensor delay of d samples it needs a
  checkpoint trained for at least N + d samples ahead, of which it uses d+1 .. d+N; run by
  one compiled C kernel for the whole network (``nn_engine`` ``compiled``, the default:
  the fastest in ``benchmarks/nn_inference.py``, equal to torch within
  ``tremor_networks.compiled.FLOAT32_TOLERANCE``; ONNX Runtime with a warning when no C
  compiler works, or for the Y networks), ONNX Runtime or frozen TorchScript, one thread in
  every case; with
  ``nn_adapt`` its head is fine-tuned online on the observed tremor
  (``tremor_networks.forecaster``), ``nn_adapt_rate`` per step, never more than
  ``nn_adapt_budget`` s of learning per step.

Every backend has the same contract, ``ready(history)`` and ``forecast(history) -> (N, 2)``,
and the same outputs; the oracle is handed the true future before each forecast
(``set_future``), since no history holds it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from cosim_common.contract import AXES, PREVIEW_STEPS, SAMPLE_TIME, TREMOR_DELAY
from cosim_common.settings import ProblemList, setting
from predictor_fmu.bmflc import BmflcPredictor, BmflcSettings
from predictor_fmu.forecast_guard import ForecastGuard
from tremor_networks.inference import DEFAULT_ENGINE as NN_DEFAULT_ENGINE   # torch-free at import
from tremor_networks.inference import ENGINES as NN_ENGINES
from tremor_networks.inference import WEIGHT_FORMATS as NN_WEIGHT_FORMATS
from tremor_networks.inference import weight_problems

AVAILABLE_BACKENDS = ("none", "hold", "bmflc", "oracle", "nn")
UPPER_BOUND_BACKENDS = ("oracle",)  # read the true future: only simulations have them
MAX_DELAY = 1.0  # s
NN_AXES = ("fe", "both")
BMFLC_PREFIX = "bmflc_"


@dataclass
class PredictorSettings:
    """Options common to every backend (the BMFLC ones are ``BmflcSettings``)."""

    backend: str = setting("bmflc", "", "forecasting backend: none, hold (newest sample over the horizon), "
                           "bmflc, oracle (the true future: an upper bound only simulations have), nn")
    sample_time: float = setting(SAMPLE_TIME, "s", "spacing of the observed samples = communication step, (0, 1]")
    history_length: int = setting(400, "", "samples of observed tremor kept for the backends, [1, 100000]")
    tremor_delay: float = setting(TREMOR_DELAY, "s", "age of the observed tremor at the input, the "
                                  "TremorSource's tremor_delay (the same default): forecasts are for t + k h "
                                  "from samples this old (0: k h after the newest sample); [0, 1]")
    model_file: str = setting("", "", "nn: a tremor_networks checkpoint: a path, or the name of one shipped in "
                              "tremor_networks/models (e.g. inloop_S4); trained at 1 / sample_time for at least "
                              "20 + tremor_delay / sample_time samples ahead")
    nn_axes: str = setting("fe", "", "nn: fe (RUD tremor forecast as zero, as the thesis) or both")
    nn_engine: str = setting(NN_DEFAULT_ENGINE, "", "nn: inference engine, compiled (default; one C kernel for the "
                             "whole network, built at first use and cached; onnxruntime with a warning when no C "
                             "compiler works, or for the Y networks), onnxruntime (the network exported to ONNX "
                             "at initialisation) or torchscript")
    nn_weights: str = setting("float32", "", "nn: float32 (exact), int8 (large Dense weights quantised; onnxruntime "
                              "or compiled), float16 (large Dense weights in half precision; compiled) or "
                              "rank32/rank16/rank8 (large Dense layers by their truncated SVD): faster, slightly "
                              "less accurate")
    nn_adapt: bool = setting(False, "", "nn: fine-tune the network's head online on the observed tremor "
                             "(window-scaled checkpoints; tremor_networks.forecaster)")
    nn_adapt_rate: float = setting(0.05, "1", "nn: normalised-LMS step of the online fine-tuning, (0, 1]")
    nn_adapt_budget: float = setting(0.001, "s", "nn: the most time the online fine-tuning spends learning per "
                                     "step, (0, sample_time]: lessons it has no time for wait (the oldest dropped "
                                     "past the horizon), so adaptation cannot break the step's deadline")
    guard_frequency: float = setting(0.0, "Hz", "forecast guard (predictor_fmu.forecast_guard; 0: none): cut-off "
                                     "of its high-pass, above the tremor band; 0 or (0, 1 / (2 sample_time))")
    guard_share: float = setting(0.15, "1", "forecast guard: an axis's forecast falls back to the hold for the "
                                 "rest of the run once the observed tremor's RMS above guard_frequency exceeds "
                                 "this share of its RMS (the loop through the forecast rings), (0, 1)")
    guard_floor: float = setting(0.05, "N.m", "forecast guard: and once that RMS exceeds this too (above the "
                                 "estimate's noise, so that an axis without tremor does not trip), [0, 100]")
    guard_window: float = setting(0.25, "s", "forecast guard: time constant of its running mean squares, (0, 10]")

    @property
    def unmeasured_samples(self) -> int:
        """Inputs before the sensor's first measurement: ceil(tremor_delay / h)."""
        return math.ceil(self.tremor_delay / self.sample_time - 1e-9)

    def validate(self, bmflc: BmflcSettings | None = None) -> list[str]:
        """Every problem of these settings and of ``bmflc`` (named with the ``bmflc_`` prefix)."""
        p = ProblemList()
        sample_time_ok = isinstance(self.sample_time, (int, float)) and 0 < self.sample_time <= 1
        p.check_choice("backend", self.backend, AVAILABLE_BACKENDS)
        p.check_choice("nn_axes", self.nn_axes, NN_AXES)
        p.check_choice("nn_engine", self.nn_engine, NN_ENGINES)
        p.check_choice("nn_weights", self.nn_weights, NN_WEIGHT_FORMATS)
        if self.nn_engine in NN_ENGINES and self.nn_weights in NN_WEIGHT_FORMATS:
            p.extend(f"nn_{problem}" for problem in weight_problems(self.nn_engine, self.nn_weights))
        if not isinstance(self.nn_adapt, bool):
            p.append(f"nn_adapt must be true or false, got {self.nn_adapt!r}")
        p.check_range("nn_adapt_rate", self.nn_adapt_rate, 0.0, 1.0, "(-)", low_open=True)
        if sample_time_ok:
            p.check_range("nn_adapt_budget", self.nn_adapt_budget, 0.0, self.sample_time, "s", low_open=True)
        p.check_range("guard_share", self.guard_share, 0.0, 1.0, "(-)", low_open=True, high_open=True)
        p.check_range("guard_floor", self.guard_floor, 0.0, 100.0, "N*m")
        p.check_range("guard_window", self.guard_window, 0.0, 10.0, "s", low_open=True)
        if p.check_finite("guard_frequency", self.guard_frequency, "Hz") and self.guard_frequency != 0 and \
                sample_time_ok and not 0 < self.guard_frequency < 0.5 / self.sample_time:
            p.append(f"guard_frequency must be 0 (no guard) or within (0, {0.5 / self.sample_time:g}) Hz (below "
                     f"the Nyquist frequency), got {self.guard_frequency!r}")
        if self.backend == "nn" and not self.model_file:
            p.append("model_file must name a tremor_networks checkpoint when backend is 'nn', got ''")
        p.check_range("sample_time", self.sample_time, 0.0, 1.0, "s", low_open=True)
        history_ok = p.check_integer("history_length", self.history_length, 1, 100_000, "samples")
        p.check_range("tremor_delay", self.tremor_delay, 0.0, MAX_DELAY, "s")
        if bmflc is not None and sample_time_ok:
            problems = bmflc.validate(self.sample_time, prefix=BMFLC_PREFIX)
            p.extend(problems)
            if history_ok and not problems and bmflc.window > self.history_length:
                p.append(f"{BMFLC_PREFIX}window must be <= history_length ({self.history_length} "
                         f"samples, the history buffer), got {bmflc.window}")
        return p


def bmflc_settings_from(values: dict) -> BmflcSettings:
    """``BmflcSettings`` from a mapping with ``bmflc_``-prefixed names (the FMU parameters)."""
    return BmflcSettings(**{f.name: values[BMFLC_PREFIX + f.name] for f in fields(BmflcSettings)})


class TremorHistory:
    """Ring buffer of the last ``length`` samples (axes columns), readable as one contiguous
    array oldest-first: every sample is written twice, ``length`` apart."""

    def __init__(self, length: int, axes: int = 2):
        self.length = length
        self._buffer = np.zeros((2 * length, axes))
        self._next = 0
        self.samples_seen = 0

    def push(self, sample) -> None:
        i = self._next
        self._buffer[i] = sample
        self._buffer[i + self.length] = sample
        self._next = i + 1 if i + 1 < self.length else 0
        self.samples_seen += 1

    def replace_newest(self, sample) -> None:
        """Overwrite the newest sample (its time's input changed)."""
        i = self._next - 1 if self._next > 0 else self.length - 1
        self._buffer[i] = sample
        self._buffer[i + self.length] = sample

    def last(self, count: int) -> np.ndarray:
        """The newest ``count`` samples (count, axes), oldest first (a view: copy to keep)."""
        end = self._next + self.length
        return self._buffer[end - count:end]


class ZeroForecast:
    """Backend ``none``: no tremor model."""

    def __init__(self, horizon: int, axes: int = 2):
        self._zeros = np.zeros((horizon, axes))

    def ready(self, history: TremorHistory) -> bool:
        return True

    def forecast(self, history: TremorHistory) -> np.ndarray:
        return self._zeros


class HoldForecast:
    """Backend ``hold``: the newest measured sample over the whole horizon (zero before
    the first measurement)."""

    def __init__(self, horizon: int, unmeasured: int, axes: int = 2):
        self._preview = np.zeros((horizon, axes))
        self.unmeasured = unmeasured

    def ready(self, history: TremorHistory) -> bool:
        return history.samples_seen > self.unmeasured

    def forecast(self, history: TremorHistory) -> np.ndarray:
        if self.ready(history):
            self._preview[:] = history.last(1)
        return self._preview


class BmflcForecast:
    """Backend ``bmflc``: zero until a full window of measured samples has been observed."""

    def __init__(self, settings: BmflcSettings, sample_time: float, horizon: int, lead: float, unmeasured: int,
                 axes: int = 2):
        self.model = BmflcPredictor(settings, sample_time, horizon, lead)
        self.needed = self.model.span + unmeasured
        self._zeros = np.zeros((horizon, axes))

    def ready(self, history: TremorHistory) -> bool:
        return history.samples_seen >= self.needed

    def forecast(self, history: TremorHistory) -> np.ndarray:
        if history.samples_seen < self.needed:
            return self._zeros
        return self.model.forecast(history.last(self.model.span))


class OracleForecast:
    """Backend ``oracle``: the true future tremor as given (an upper bound only
    simulations have: no sensor sees the future)."""

    def __init__(self, horizon: int, axes: int = 2, lead_samples: int = 0):
        self.shape = (horizon, axes)
        self.lead = lead_samples
        self._future = None

    def set_future(self, future) -> None:
        """The true tremor at t + h .. t + N h, (N, 2) (N*m), for the next forecast."""
        if future is None:
            raise ValueError("backend 'oracle' needs the true future tremor (connect the TremorSource's "
                             "tau_tremor_future_* with oracle_preview = true)")
        future = np.asarray(future, dtype=float)
        if future.shape != self.shape:
            raise ValueError(f"the true future tremor must have shape {self.shape}, got {future.shape}")
        if self.lead:  # t + (1 + lead) h ..: the samples past t + N h are not given, hold the last
            future = np.vstack([future[self.lead:], np.repeat(future[-1:], self.lead, axis=0)])
        self._future = future

    def ready(self, history: TremorHistory) -> bool:
        return True

    def forecast(self, history: TremorHistory) -> np.ndarray:
        return self._future


class DelayedNetworkForecast:
    """The network backend on the loop's clock: with the newest input d samples old, the
    checkpoint's forecasts d+1 .. d+N past it are t + h .. t + N h, so a checkpoint with a
    horizon of at least N + d serves (one long-horizon model serves several delays)."""

    def __init__(self, settings: PredictorSettings, delay_samples: int, lead_samples: int = 0):
        from tremor_networks.checkpoint import load_checkpoint
        from tremor_networks.forecaster import NetworkForecast
        from tremor_networks.models import resolve_model

        path = resolve_model(settings.model_file)
        checkpoint = load_checkpoint(path)
        needed = PREVIEW_STEPS + delay_samples + lead_samples
        if checkpoint.horizon < needed:
            lead = f" and {lead_samples} sample(s) ahead (output_timing next_step)" if lead_samples else ""
            raise ValueError(f"model_file {path.name} forecasts {checkpoint.horizon} samples, but "
                             f"{PREVIEW_STEPS} samples behind a tremor_delay of {delay_samples} samples{lead} "
                             f"need at least {needed}")
        self.network = NetworkForecast(checkpoint, settings.sample_time, checkpoint.horizon, settings.nn_axes,
                                       settings.nn_engine, settings.nn_adapt, settings.nn_adapt_rate,
                                       weights=settings.nn_weights, adapt_budget=settings.nn_adapt_budget)
        if self.network.input_samples > settings.history_length:
            raise ValueError(f"history_length must be >= {self.network.input_samples} samples (the "
                             f"network's input window), got {settings.history_length}")
        self.rows = slice(delay_samples + lead_samples, needed)

    def ready(self, history) -> bool:
        return self.network.ready(history)

    def forecast(self, history) -> np.ndarray:
        return self.network.forecast(history)[self.rows]


class TremorPredictorCore:
    """History plus backend. Setup at construction; ``make_step(t, tremor, future)`` per sample.

    Args:
        settings: common options (validated here, with ``bmflc``).
        bmflc: BMFLC options (used by backend ``bmflc``; validated whatever the backend,
            so a bad value is never silently carried along).
        lead_samples: forecast ``lead_samples`` samples further: rows for
            t + (1 + lead) h .. t + (N + lead) h (1: the preview of the step being entered,
            published one step early for a master without feedthrough).
        start_time: the time of the first sample (s); None: whatever the first step says.
    """

    def __init__(self, settings: PredictorSettings, bmflc: BmflcSettings | None = None,
                 lead_samples: int = 0, start_time: float | None = None):
        bmflc = BmflcSettings() if bmflc is None else bmflc
        ProblemList(settings.validate(bmflc)).raise_if_any("predictor settings")
        self.settings = settings
        self.history = TremorHistory(settings.history_length, len(AXES))
        unmeasured = settings.unmeasured_samples
        if settings.backend == "bmflc":
            self.backend = BmflcForecast(bmflc, settings.sample_time, PREVIEW_STEPS,
                                         settings.tremor_delay + lead_samples * settings.sample_time, unmeasured)
        elif settings.backend == "hold":
            self.backend = HoldForecast(PREVIEW_STEPS, unmeasured)
        elif settings.backend == "oracle":
            self.backend = OracleForecast(PREVIEW_STEPS, lead_samples=lead_samples)
        elif settings.backend == "nn":
            self.backend = DelayedNetworkForecast(settings, unmeasured, lead_samples)
        else:
            self.backend = ZeroForecast(PREVIEW_STEPS)
        self.guard = (ForecastGuard(settings.guard_frequency, settings.guard_share, settings.guard_floor,
                                    settings.guard_window, settings.sample_time, len(AXES))
                      if settings.guard_frequency else None)
        self._next_time = start_time

    @property
    def needs_future(self) -> bool:
        """True when the backend reads the true future tremor (an upper bound)."""
        return self.settings.backend in UPPER_BOUND_BACKENDS

    @property
    def ready(self) -> bool:
        """True once the backend forecasts from data (False: it outputs zeros)."""
        return self.backend.ready(self.history)

    def make_step(self, t: float, tremor, future=None, replace: bool = False) -> np.ndarray:
        """Take the observed tremor sample available at ``t`` (s), [RUD, FE] (N*m), and for
        the oracle the true tremor at t + h .. t + N h, (N, 2); return the forecast for
        t + h .. t + N h, shape (N, 2) (N*m; a view valid until the next step). Samples
        come one ``sample_time`` apart: a jump in ``t`` raises ValueError. ``replace``: the
        sample replaces the newest one (the same time's input changed)."""
        h = self.settings.sample_time
        if self._next_time is not None:
            expected = self._next_time - h if replace else self._next_time
            if abs(t - expected) > 1e-9 * max(1.0, abs(t)):
                raise ValueError(f"t must be {expected:.9g} s (one sample after the last, no jumps), "
                                 f"got {t:.9g} s")
        if replace:
            self.history.replace_newest(tremor)
        else:
            self._next_time = t + h
            self.history.push(tremor)
        if self.needs_future:
            self.backend.set_future(future)
        forecast = self.backend.forecast(self.history)
        if self.guard is None:
            return forecast
        ready = self.backend.ready(self.history)
        self.guard.update(tremor, armed=ready, replace=replace)
        return self.guard.apply(forecast, tremor)

    @property
    def guard_tripped(self) -> np.ndarray:
        """Per axis, whether the forecast guard has handed the controller the hold (always
        False without a guard)."""
        return np.zeros(len(AXES), dtype=bool) if self.guard is None else self.guard.tripped.copy()
