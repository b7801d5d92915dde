"""Tremor predictor core: a history of the observed tremor and a swappable forecasting backend.

The predictor keeps the last ``history_length`` observed tremor samples [RUD, FE] (N*m,
thesis assumption A5) in a ring buffer; at each step a backend turns that history into a
forecast for t + h .. t + N h (N = ``PREVIEW_STEPS``), t being the time of the newest
sample. Backends:

* ``none``: forecasts zero (the MPC without a tremor model);
* ``bmflc``: ``predictor_fmu.bmflc`` (thesis eq. 3.16-3.26); zero until the first
  ``bmflc_window`` samples have been observed (``ready`` is False until then), as the
  thesis's loop waits for enough history before fitting;
* ``nn``: the network backend of the [networks] issue, not available yet: rejected by
  ``PredictorSettings.validate`` with that reason.

Every backend has the same contract (``forecast(history) -> (N, 2)``), so further ones
(``hold``, ``oracle``) slot in beside these.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from cosim_common.settings import ProblemList, setting
from predictor_fmu.bmflc import BmflcPredictor, BmflcSettings

PREVIEW_STEPS = 20  # N: the MPC horizon of the contract (k = 1..N means t + k h)
AXES = ("rud", "fe")
AVAILABLE_BACKENDS = ("none", "bmflc")
PLANNED_BACKENDS = {"nn": "the network backend arrives with the [networks] issue"}
BMFLC_PREFIX = "bmflc_"


@dataclass
class PredictorSettings:
    """Options common to every backend (the BMFLC ones are ``BmflcSettings``)."""

    backend: str = setting("bmflc", "", "forecasting backend: none, bmflc (nn: later)")
    sample_time: float = setting(0.005, "s", "spacing of the observed samples = communication step, (0, 1]")
    history_length: int = setting(400, "", "samples of observed tremor kept for the backends, [1, 100000]")

    def validate(self, bmflc: BmflcSettings | None = None) -> list[str]:
        """Every problem of these settings and of ``bmflc`` (named with the ``bmflc_`` prefix)."""
        p = ProblemList()
        if self.backend in PLANNED_BACKENDS:
            p.append(f"backend {self.backend!r} is not available yet ({PLANNED_BACKENDS[self.backend]}); "
                     f"use one of {', '.join(map(repr, AVAILABLE_BACKENDS))}")
        else:
            p.check_choice("backend", self.backend, AVAILABLE_BACKENDS)
        sample_time_ok = isinstance(self.sample_time, (int, float)) and 0 < self.sample_time <= 1
        p.check_range("sample_time", self.sample_time, 0.0, 1.0, "s", low_open=True)
        history_ok = isinstance(self.history_length, int) and not isinstance(self.history_length, bool)
        if not history_ok:
            p.append(f"history_length must be an integer, got {self.history_length!r}")
        else:
            p.check_range("history_length", self.history_length, 1, 100_000, "samples")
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


class BmflcForecast:
    """Backend ``bmflc``: zero until a full window has been observed."""

    def __init__(self, settings: BmflcSettings, sample_time: float, horizon: int, axes: int = 2):
        self.model = BmflcPredictor(settings, sample_time, horizon)
        self._zeros = np.zeros((horizon, axes))

    def ready(self, history: TremorHistory) -> bool:
        return history.samples_seen >= self.model.span

    def forecast(self, history: TremorHistory) -> np.ndarray:
        if history.samples_seen < self.model.span:
            return self._zeros
        return self.model.forecast(history.last(self.model.span))


class TremorPredictorCore:
    """History plus backend. Setup at construction; ``make_step(tremor)`` per sample.

    Args:
        settings: common options (validated here, with ``bmflc``).
        bmflc: BMFLC options (used by backend ``bmflc``; validated whatever the backend,
            so a bad value is never silently carried along).
    """

    def __init__(self, settings: PredictorSettings, bmflc: BmflcSettings | None = None):
        bmflc = BmflcSettings() if bmflc is None else bmflc
        ProblemList(settings.validate(bmflc)).raise_if_any("predictor settings")
        self.settings = settings
        self.history = TremorHistory(settings.history_length, len(AXES))
        if settings.backend == "bmflc":
            self.backend = BmflcForecast(bmflc, settings.sample_time, PREVIEW_STEPS)
        else:
            self.backend = ZeroForecast(PREVIEW_STEPS)

    @property
    def ready(self) -> bool:
        """True once the backend forecasts from data (False: it outputs zeros)."""
        return self.backend.ready(self.history)

    def make_step(self, tremor) -> np.ndarray:
        """Take the observed tremor sample at t, [RUD, FE] (N*m); return the forecast for
        t + h .. t + N h, shape (N, 2) (N*m; a view valid until the next step)."""
        self.history.push(tremor)
        return self.backend.forecast(self.history)
