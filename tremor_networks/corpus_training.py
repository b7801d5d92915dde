"""Training of the in-loop forecaster on a corpus (``tremor_networks.corpus``): windows of
observed tremor torque in, the clean torque right after them out, in N*m.

Design (``tremor_networks.architectures``): ``scaling='window'`` (each window by its own
mean and RMS, inside the network: the forecast scales with the input, so no amplitude is
memorised) and ``residual='linear'`` (the network corrects a linear predictor fitted by
least squares on the training windows before the first epoch). The loss is the MSE in
scaled units, ``((forecast - truth) / s)^2`` with ``s`` the window's RMS, so every window
weighs the same whatever its amplitude; ``gamma1``/``gamma2`` add eq. 2.11's difference terms on
that scaled error (``tremor_networks.losses``), and ``rate_fan_in`` slows wide Dense layers as
``tremor_networks.training`` does (both off by default, as the shipped forecasters were trained).

Augmentation, drawn per window and epoch: a time stretch by ``stretch`` (x0.85..x1.15:
resampling the series shifts every frequency by that factor, filling the gaps between the
drawn subjects), a sign flip (the torque's sign is a convention of the axis), and extra
white noise up to ``extra_noise`` of the window's RMS on the input.

Each epoch draws ``windows_per_epoch`` training windows; early stopping watches the loss on
the validation subjects (fixed windows, no augmentation), keeping the best weights; a
wall-time budget ``max_minutes`` ends training early too (said in the history). Seeded.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass

import numpy as np

from cosim_common.settings import ProblemList, setting
from tremor_networks.settings import NetworkSettings

CHANNEL = "tau_tremor_fe"


@dataclass
class CorpusTrainSettings:
    """Training on a corpus (the network settings are ``NetworkSettings``)."""

    input_samples: int = setting(200, "", "input window, samples at the corpus rate, [8, 10000]")
    horizon: int = setting(28, "", "samples forecast past the newest input, [1, 1000] (the loop's 20 behind "
                           "up to 8 samples of sensor delay)")
    learning_rate: float = setting(1e-3, "1", "Adam learning rate of the network, (0, 1]")
    linear_learning_rate: float = setting(1e-4, "1", "Adam learning rate of the linear predictor, [0, 1]")
    batch_size: int = setting(128, "", "windows per batch, [1, 65536]")
    windows_per_epoch: int = setting(16384, "", "training windows drawn per epoch, [64, 10**8]")
    max_epochs: int = setting(60, "", "most epochs, [1, 100000]")
    patience: int = setting(6, "", "epochs without a lower validation loss before stopping, [1, 1000]")
    rate_fan_in: int = setting(0, "", "a Dense layer with more inputs than this learns at learning_rate x "
                               "rate_fan_in / inputs (tremor_networks.training.adam_groups); 0: one rate, as the "
                               "shipped forecasters were trained, [0, 10**7]")
    gamma1: float = setting(0.0, "1", "weight of the first-difference loss (eq. 2.9) in scaled units, [0, 1000]")
    gamma2: float = setting(0.0, "1", "weight of the second-difference loss (eq. 2.10) in scaled units, [0, 1000]")
    max_minutes: float = setting(20.0, "min", "wall-time budget of the epochs, (0, 10000]")
    validation_stride: int = setting(7, "", "samples between validation windows, [1, 1000]")
    stretch: float = setting(0.15, "1", "largest relative time stretch of the augmentation, [0, 0.5]")
    extra_noise: float = setting(0.03, "1", "largest extra input noise per window RMS, [0, 1]")
    ridge: float = setting(1e-3, "1", "ridge of the linear predictor's least squares (x mean diagonal), [0, 1]")
    seed: int = setting(0, "", "seed of the weights, draws and augmentation, [0, 2**32)")

    def to_dict(self) -> dict:
        return asdict(self)

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_integers(self, (("input_samples", 8, 10_000), ("horizon", 1, 1000), ("batch_size", 1, 65_536),
                                ("windows_per_epoch", 64, 10**8), ("max_epochs", 1, 100_000),
                                ("patience", 1, 1000), ("validation_stride", 1, 1000), ("seed", 0, 2**32 - 1),
                                ("rate_fan_in", 0, 10**7)))
        p.check_range("gamma1", self.gamma1, 0.0, 1000.0, "(-)")
        p.check_range("gamma2", self.gamma2, 0.0, 1000.0, "(-)")
        if (self.gamma1 or self.gamma2) and isinstance(self.horizon, int) and self.horizon < 3:
            p.append(f"gamma1/gamma2 need a horizon of >= 3 samples (eq. 2.9, 2.10), got {self.horizon}")
        p.check_range("learning_rate", self.learning_rate, 0.0, 1.0, "(-)", low_open=True)
        p.check_range("linear_learning_rate", self.linear_learning_rate, 0.0, 1.0, "(-)")
        p.check_range("max_minutes", self.max_minutes, 0.0, 10_000.0, "min", low_open=True)
        p.check_range("stretch", self.stretch, 0.0, 0.5, "(-)")
        p.check_range("extra_noise", self.extra_noise, 0.0, 1.0, "(-)")
        p.check_range("ridge", self.ridge, 0.0, 1.0, "(-)")
        return p


@dataclass
class CorpusTrainResult:
    model: object
    history: list
    best_epoch: int
    stopped: str          # "patience", "max_epochs" or "max_minutes"
    linear_fit_mse: float
    checkpoint: object


class WindowSampler:
    """Windows of a list of series, optionally time-stretched (linear interpolation)."""

    def __init__(self, series: list, span: int, stretch: float = 0.0, stride: int = 1):
        from tremor_networks.corpus import window_starts

        self.span = span
        self.stretch = stretch
        reach = int(math.ceil(span * (1.0 + stretch))) + 1
        self.observed, self.clean, self.starts = window_starts(series, reach, stride)
        if self.starts.size == 0:
            raise ValueError(f"no series holds a window of {reach} samples")

    def gather(self, starts: np.ndarray, factors: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Observed and clean windows ``(n, span)`` from ``starts``, each sampled every
        ``factors[i]`` samples (1: as recorded)."""
        steps = np.arange(self.span, dtype=np.float64)
        if factors is None:
            index = starts[:, None] + steps.astype(np.int64)[None, :]
            return self.observed[index], self.clean[index]
        position = starts[:, None] + factors[:, None] * steps[None, :]
        low = np.floor(position).astype(np.int64)
        frac = (position - low).astype(np.float32)
        pick = lambda a: a[low] * (1.0 - frac) + a[low + 1] * frac   # noqa: E731
        return pick(self.observed), pick(self.clean)


def window_scale(x: np.ndarray) -> np.ndarray:
    """Each window's RMS about its mean with the model's floor, ``(n, 1)``."""
    from tremor_networks.architectures import SCALE_FLOOR

    m = x.mean(axis=1, keepdims=True)
    return np.sqrt(((x - m) ** 2).mean(axis=1, keepdims=True) + SCALE_FLOOR**2)


def scaled_loss(model, x, y, s, gamma1: float = 0.0, gamma2: float = 0.0):
    """The loss of eq. 2.11 (MSE, plus the difference terms when weighted) in scaled units of
    ``model(x)`` against ``y`` (tensors; ``s`` (n, 1))."""
    from tremor_networks.losses import error_loss

    return error_loss((model(x[:, :, None]) - y) / s, gamma1, gamma2)[0]


def scaled_validation_loss(model, x: np.ndarray, y: np.ndarray, batch: int = 2048, gamma1: float = 0.0,
                           gamma2: float = 0.0) -> float:
    import torch

    model.eval()
    total = 0.0
    with torch.inference_mode():
        for start in range(0, x.shape[0], batch):
            xb, yb = torch.from_numpy(x[start:start + batch]), torch.from_numpy(y[start:start + batch])
            sb = torch.from_numpy(window_scale(x[start:start + batch]))
            total += float(scaled_loss(model, xb, yb, sb, gamma1, gamma2)) * xb.shape[0]
    return total / x.shape[0]


def train_on_corpus(corpus, network: NetworkSettings, settings: CorpusTrainSettings | None = None,
                    progress: bool = True, log=print) -> CorpusTrainResult:
    """Train ``network`` (``scaling='window'``) on ``corpus``'s train split, stopping early
    on its validation split; the result's checkpoint serves in the predictor as is."""
    import torch

    from tremor_networks.architectures import build_network, fit_linear_predictor, parameter_counts
    from tremor_networks.checkpoint import Checkpoint
    from tremor_networks.inference import set_one_thread
    from tremor_networks.training import adam_groups

    settings = settings or CorpusTrainSettings()
    problems = ProblemList([*network.validate(), *settings.validate()])
    if network.scaling != "window":
        problems.append(f"a corpus mixes amplitudes: the network needs scaling 'window', got {network.scaling!r}")
    problems.raise_if_any("corpus training")
    set_one_thread()
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    span = settings.input_samples + settings.horizon
    n_in = settings.input_samples
    train = WindowSampler(corpus.of("train"), span, settings.stretch)
    validation = WindowSampler(corpus.of("validation"), span, 0.0, settings.validation_stride)
    vx, vy = validation.gather(validation.starts)
    vx, vy = vx[:, :n_in], vy[:, n_in:]

    model = build_network(network, n_in, 1, settings.horizon)
    linear_mse = float("nan")
    if model.linear is not None:
        picks = rng.choice(train.starts, size=min(train.starts.size, 200_000), replace=False)
        fx, fy = train.gather(picks)
        linear_mse = fit_linear_predictor(model, fx[:, :n_in], fy[:, n_in:], settings.ridge)
        log(f"linear predictor fitted on {picks.size} windows: scaled MSE {linear_mse:.4g}")
    groups = adam_groups(model.body, settings.learning_rate, settings.rate_fan_in)   # the network, not the linear
    if model.linear is not None and settings.linear_learning_rate > 0:
        groups.append({"params": list(model.linear.parameters()), "lr": settings.linear_learning_rate})
    elif model.linear is not None:
        model.linear.requires_grad_(False)
    optimiser = torch.optim.Adam(groups)

    gammas = (settings.gamma1, settings.gamma2)
    best = scaled_validation_loss(model, vx, vy, 2048, *gammas)
    log(f"epoch 0: validation loss {best:.4g} (the linear predictor alone)")
    history = [{"epoch": 0, "train_loss": float("nan"), "validation_loss": best, "seconds": 0.0}]
    best_state, best_epoch, waited, stopped = copy.deepcopy(model.state_dict()), 0, 0, "max_epochs"
    started = time.perf_counter()
    batches = max(1, settings.windows_per_epoch // settings.batch_size)
    for epoch in range(1, settings.max_epochs + 1):
        epoch_start = time.perf_counter()
        model.train()
        running = 0.0
        for _ in range(batches):
            starts = rng.choice(train.starts, size=settings.batch_size)
            factors = np.exp(rng.uniform(math.log(1 - settings.stretch), math.log(1 + settings.stretch),
                                         settings.batch_size)) if settings.stretch > 0 else None
            x, y = train.gather(starts, factors)
            sign = rng.choice(np.array([-1.0, 1.0], np.float32), size=(settings.batch_size, 1))
            x, y = x * sign, y * sign
            s = window_scale(x[:, :n_in])
            noise = rng.uniform(0.0, settings.extra_noise, (settings.batch_size, 1)).astype(np.float32)
            xin = x[:, :n_in] + noise * s.astype(np.float32) * rng.standard_normal((settings.batch_size, n_in),
                                                                                    dtype=np.float32)
            xt, yt = torch.from_numpy(np.ascontiguousarray(xin, np.float32)), torch.from_numpy(
                np.ascontiguousarray(y[:, n_in:], np.float32))
            loss = scaled_loss(model, xt, yt, torch.from_numpy(window_scale(xin).astype(np.float32)), *gammas)
            optimiser.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            optimiser.step()
            running += float(loss.detach())
        validation_loss = scaled_validation_loss(model, vx, vy, 2048, *gammas)
        if not np.isfinite(validation_loss):
            raise ValueError(f"training diverged in epoch {epoch} (validation loss {validation_loss}); "
                             f"try a learning rate below {settings.learning_rate:g}")
        history.append({"epoch": epoch, "train_loss": running / batches, "validation_loss": validation_loss,
                        "seconds": time.perf_counter() - epoch_start})
        if validation_loss < best:
            best, best_epoch, waited = validation_loss, epoch, 0
            best_state = copy.deepcopy(model.state_dict())
        else:
            waited += 1
        if progress:
            log(f"epoch {epoch}: train {running / batches:.4g}, validation {validation_loss:.4g} "
                f"(best {best:.4g} at {best_epoch}), {time.perf_counter() - epoch_start:.0f} s")
        if waited >= settings.patience:
            stopped = "patience"
            break
        if time.perf_counter() - started > 60.0 * settings.max_minutes:
            stopped = "max_minutes"
            break
    model.load_state_dict(best_state)
    model.eval()
    rate = corpus.settings.rate_hz
    checkpoint = Checkpoint(
        network=network, input_samples=n_in, horizon=settings.horizon, rate_hz=float(rate),
        inputs=(CHANNEL,), targets=(CHANNEL,),
        # the window scaling is inside the network: the predictor's min-max step is the identity
        scaler={"low": {CHANNEL: 0.0}, "high": {CHANNEL: 1.0}}, state_dict=model.state_dict(),
        window={"input_s": n_in / rate, "output_s": settings.horizon / rate, "corpus": corpus.card()},
        training={**settings.to_dict(), "best_epoch": best_epoch, "epochs_run": len(history) - 1,
                  "stopped": stopped, "history": history, "linear_fit_mse": linear_mse,
                  "parameters": parameter_counts(model), "device_used": "cpu"},
        subject="corpus")
    return CorpusTrainResult(model, history, best_epoch, stopped, linear_mse, checkpoint)
