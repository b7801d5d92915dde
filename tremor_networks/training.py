"""Training as section 2.4.1: Adam, the loss of eq. 2.11 (MSE by default), batches of 64,
up to 100 epochs, early stopping after 7 epochs without a lower validation loss, restoring
the best weights (Keras's ``EarlyStopping(patience=7, restore_best_weights=True)``).

One departure from the thesis, on by default (``TrainSettings.rate_fan_in``; 0 restores one
rate): a Dense layer with more inputs than ``rate_fan_in`` learns at the rate times
``rate_fan_in / inputs``. Adam moves every weight by about the learning rate per step,
whatever its gradient's size, and the inputs of the final Dense layer of a convolutional
network (15936 features at 1 kHz, after a BatchNorm: order one each, and strongly correlated
across time) add those moves up. Measured on CNN 1 at 1 kHz (subject S1, a batch of 64,
scaled targets of standard deviation 0.28): the first Adam step at 1e-3 moves the output by
6.9 on average, 0.43 with the scaling. With the listings' tanh there the output saturates and
its gradient vanishes (CNN 1, 2 and the Y networks ended worse than a constant forecast); with
a linear output the first epoch's loss is some 70 x the target's variance. Scaled, each layer's output moves by about the same amount
per step whatever its width, and every appendix-A network trains (tanh output included).

Seeded: the initial weights, the shuffling and the dropout all come from ``seed``; on the
CPU the run is deterministic (torch's deterministic algorithms are switched on for the
run and restored after). A GPU is used when present (``device="auto"``); GPU runs are
seeded but cuDNN's LSTM does not promise bit-identical repeats.
"""
from __future__ import annotations

import copy
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from cosim_common.settings import ProblemList, SettingsError
from tremor_networks.architectures import build_network, parameter_counts
from tremor_networks.checkpoint import Checkpoint
from tremor_networks.losses import total_loss
from tremor_networks.metrics import forecast_metrics
from tremor_networks.settings import NetworkSettings, TrainSettings

EVAL_BATCH = 1024  # windows per forward pass when only predicting (no gradients kept)


@dataclass
class TrainResult:
    """``model`` (best weights, evaluation mode, on the CPU), ``history`` (one dict per
    epoch: ``epoch``, ``train_loss``, ``validation_loss``, ``validation_mse``, ``seconds``),
    ``best_epoch`` (1-based), ``stopped_early``, ``device``, ``windows_per_second``
    (training windows per second of training), ``checkpoint`` (ready to save, with the
    test metrics)."""

    model: torch.nn.Module
    history: list
    best_epoch: int
    stopped_early: bool
    device: str
    windows_per_second: float
    checkpoint: Checkpoint


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise SettingsError(["device 'cuda' was asked for, but torch sees no GPU; use 'auto' or 'cpu'"],
                            "training settings")
    return torch.device(name)


def gather_batch(inputs: np.ndarray, targets: np.ndarray, index: np.ndarray, device: torch.device):
    # fancy indexing copies just this batch out of the read-only sliding-window views
    # (np.take is ~25x slower on these strided views)
    x = torch.from_numpy(inputs[index])
    y = torch.from_numpy(np.ascontiguousarray(targets[index][..., 0]))
    return x.to(device, non_blocking=True), y.to(device, non_blocking=True)


def predict(model: torch.nn.Module, inputs: np.ndarray, device: torch.device | str = "cpu") -> np.ndarray:
    """Forecasts ``(n_windows, horizon)`` (scaled units) for ``inputs (n_windows, samples,
    channels)``, in evaluation mode, ``EVAL_BATCH`` windows at a time."""
    model.eval()
    out = []
    with torch.inference_mode():
        for start in range(0, inputs.shape[0], EVAL_BATCH):
            # a copy: the windows are read-only views, which torch cannot wrap
            x = torch.from_numpy(np.array(inputs[start:start + EVAL_BATCH], dtype=np.float32)).to(device)
            out.append(model(x).float().cpu().numpy())
    return np.concatenate(out) if out else np.empty((0, 0), np.float32)


def _validation_loss(model, split, settings: TrainSettings, device) -> tuple[float, float]:
    guess = torch.from_numpy(predict(model, split.inputs, device))
    truth = torch.from_numpy(np.array(split.targets[..., 0], dtype=np.float32))
    total, mse = total_loss(guess, truth, settings.gamma1, settings.gamma2)
    return float(total), float(mse)


def adam_groups(model: torch.nn.Module, learning_rate: float, rate_fan_in: int) -> list[dict]:
    """Adam's parameter groups: the trainable parameters at ``learning_rate``, those of each
    Dense layer with more than ``rate_fan_in`` inputs at ``learning_rate x rate_fan_in /
    inputs`` (module docstring; ``rate_fan_in = 0``: one group at ``learning_rate``)."""
    wide = [m for m in model.modules()
            if isinstance(m, torch.nn.Linear) and rate_fan_in and m.in_features > rate_fan_in]
    in_wide = {id(p) for m in wide for p in m.parameters()}
    groups = [{"params": [p for p in model.parameters() if p.requires_grad and id(p) not in in_wide],
               "lr": learning_rate}]
    groups += [{"params": [p for p in m.parameters() if p.requires_grad],
                "lr": learning_rate * rate_fan_in / m.in_features} for m in wide]
    return groups


def check_trainable(dataset, settings: TrainSettings) -> None:
    """Every reason ``dataset`` cannot be trained on with ``settings``, at once."""
    p = ProblemList(settings.validate())
    if len(dataset.settings.targets) != 1:
        p.append(f"the networks predict one channel; the dataset's targets are {dataset.settings.targets!r}")
    if dataset.output_samples < 3 and (settings.gamma1 or settings.gamma2):
        p.append(f"gamma1/gamma2 need a horizon of >= 3 samples (eq. 2.9, 2.10), got {dataset.output_samples}")
    for name in ("train", "validation", "test"):
        if len(dataset.split(name)) < 2:
            p.append(f"the {name} part of {dataset.subject} holds {len(dataset.split(name))} window(s); "
                     "training needs at least 2 in each (a longer record, a smaller stride, or "
                     "validation_fraction > 0)")
    p.raise_if_any("training")


def _train_epoch(model, optimiser, train, order: np.ndarray, settings: TrainSettings, device, bar) -> float:
    """One pass over ``train`` in ``order``; the mean training loss per window."""
    model.train()
    running = torch.zeros((), device=device)  # summed on the device: no sync per batch
    for b in bar:
        x, y = gather_batch(train.inputs, train.targets, order[b * settings.batch_size:(b + 1) * settings.batch_size],
                            device)
        loss, _ = total_loss(model(x), y, settings.gamma1, settings.gamma2)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        optimiser.step()
        running += loss.detach() * x.shape[0]
        if not bar.disable and b % 20 == 0:
            bar.set_postfix(loss=f"{loss.item():.3g}")
    return running.item() / len(train)


def train_network(dataset, network: NetworkSettings | None = None, settings: TrainSettings | None = None,
                  progress: bool = True) -> TrainResult:
    """Train ``network`` on ``dataset`` (``tremor_data.TremorDataset``, one target channel)."""
    from tqdm import tqdm

    network = network or NetworkSettings()
    settings = settings or TrainSettings()
    ProblemList(network.validate()).raise_if_any("network settings")
    check_trainable(dataset, settings)
    device = resolve_device(settings.device)
    train, validation = dataset.split("train"), dataset.split("validation")

    deterministic_before = (torch.are_deterministic_algorithms_enabled(),
                            torch.is_deterministic_algorithms_warn_only_enabled())
    if device.type == "cpu":
        torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        torch.manual_seed(settings.seed)
        model = build_network(network, dataset.input_samples, train.inputs.shape[2], dataset.output_samples)
        model.to(device)
        optimiser = torch.optim.Adam(adam_groups(model, settings.learning_rate, settings.rate_fan_in))
        shuffle = np.random.default_rng(settings.seed)
        batches = (len(train) + settings.batch_size - 1) // settings.batch_size
        history, best_loss, best_state, best_epoch, waited = [], float("inf"), None, 0, 0
        stopped_early, train_seconds = False, 0.0
        epochs = tqdm(range(1, settings.max_epochs + 1), desc=f"train {network.architecture}", unit="epoch",
                      disable=not progress, dynamic_ncols=True)
        for epoch in epochs:
            started = time.perf_counter()
            bar = tqdm(range(batches), desc=f"epoch {epoch}", unit="batch", leave=False, disable=not progress,
                       dynamic_ncols=True)
            train_loss = _train_epoch(model, optimiser, train, shuffle.permutation(len(train)), settings, device, bar)
            train_seconds += time.perf_counter() - started
            validation_loss, validation_mse = _validation_loss(model, validation, settings, device)
            if not (np.isfinite(train_loss) and np.isfinite(validation_loss)):
                raise ValueError(f"training diverged in epoch {epoch}: training loss {train_loss}, validation loss "
                                 f"{validation_loss} (learning rate {settings.learning_rate:g}); try a lower one")
            history.append({"epoch": epoch, "train_loss": train_loss, "validation_loss": validation_loss,
                            "validation_mse": validation_mse, "seconds": time.perf_counter() - started})
            if validation_loss < best_loss:
                best_loss, best_epoch, waited = validation_loss, epoch, 0
                best_state = copy.deepcopy(model.state_dict())
            else:
                waited += 1
            epochs.set_postfix(train=f"{train_loss:.4g}", val=f"{validation_loss:.4g}", best=best_epoch)
            if waited >= settings.patience:
                stopped_early = True
                break
        epochs.close()
    finally:
        torch.use_deterministic_algorithms(deterministic_before[0], warn_only=deterministic_before[1])
    model.load_state_dict(best_state)
    model.to("cpu").eval()
    test = dataset.split("test")
    metrics = forecast_metrics(test.targets[..., 0], predict(model, test.inputs))
    checkpoint = Checkpoint(
        network=network, input_samples=dataset.input_samples, horizon=dataset.output_samples,
        rate_hz=float(dataset.rate_hz), inputs=tuple(dataset.settings.inputs), targets=tuple(dataset.settings.targets),
        scaler=dataset.scaler.to_dict(), state_dict=model.state_dict(),
        window={k: list(v) if isinstance(v, tuple) else v for k, v in asdict(dataset.settings).items()},
        preprocess=asdict(dataset.preprocess_settings) if dataset.preprocess_settings is not None else {},
        training={**settings.to_dict(), "device_used": device.type, "best_epoch": best_epoch,
                  "epochs_run": len(history), "history": history, "parameters": parameter_counts(model)},
        metrics={"test": metrics}, subject=dataset.subject)
    return TrainResult(model, history, best_epoch, stopped_early, device.type,
                       len(train) * len(history) / train_seconds if train_seconds > 0 else float("nan"), checkpoint)
