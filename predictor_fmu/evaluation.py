"""Offline evaluation of tremor predictors: forecasts on a tremor record, scored per horizon step.

A record is the true tremor torque [RUD, FE] (N*m) sampled every ``sample_time`` s:
one of the named signals (``SIGNALS``) or a CSV file with the columns
``time_s``, ``tau_tremor_rud_Nm``, ``tau_tremor_fe_Nm``. The predictor sees it as the loop's
sensor shows it (``observe``): ``tremor_delay`` of the predictor settings late (a whole
number of samples here, since a record is sampled; 0 before the first measurement), with
optional white noise. The predictor core is stepped through the record exactly as the FMU
steps it (the ``oracle`` backend reads the record's true future); every forecast made once
the backend is ready (and whose whole horizon lies inside the record) is scored against
the true record at t + k h: RMSE (N*m), R^2 = 1 - SS_res / SS_tot (about the mean of the
true values) and Pearson's r, per horizon step k = 1..N and axis, plus the 1-step-ahead
error (k = 1: what the applied command depends on most) beside the full-horizon one
(k = 1..N pooled). The oracle scores perfectly by construction: it is the upper bound
that only simulations have, and its label says so.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim_common.contract import AXES, PREVIEW_STEPS
from predictor_fmu.bmflc import BmflcSettings, model_frequencies
from predictor_fmu.predictor import UPPER_BOUND_BACKENDS, PredictorSettings, TremorPredictorCore

TREMOR_COLUMNS = ("tau_tremor_rud_Nm", "tau_tremor_fe_Nm")
SIGNALS = {
    "grid": "noise-free sum of sinusoids at the BMFLC default model frequencies (16 in 2-7 Hz)",
    "three-component": "clean tremor of three sinusoids off the model grid (4.15, 4.85, 5.5 Hz)",
    "drifting": "in-band tremor off the grid whose two frequencies and amplitudes drift",
    "parkinsonian": "the TremorSource 'parkinsonian' preset (7 sinusoids, 3-6 Hz)",
    "essential": "the TremorSource 'essential' preset (17 sinusoids, 4-12 Hz, varying amplitude)",
}


@dataclass(frozen=True)
class TorqueTrace:
    """A tremor torque trace for forecasting: ``torque`` (n, 2) [RUD, FE] (N*m) at ``time``
    (n,) s, evenly spaced (not a ``tremor_data.TremorRecord``: no EMG, no IMU)."""

    name: str
    time: np.ndarray
    torque: np.ndarray

    @property
    def sample_time(self) -> float:
        return float(self.time[1] - self.time[0])


def signal_record(name: str, duration: float = 30.0, sample_time: float = 0.005, seed: int = 0) -> TorqueTrace:
    """The named signal (``SIGNALS``) over ``duration`` s."""
    if name not in SIGNALS:
        raise ValueError(f"unknown signal {name!r}; choose one of {', '.join(SIGNALS)} or a CSV file")
    t = sample_time * np.arange(int(round(duration / sample_time)))
    rng = np.random.default_rng(seed)
    if name == "grid":
        from tremor_sources.harmonics import HarmonicSignal

        torque = HarmonicSignal.random(model_frequencies(BmflcSettings()), 0.05, seed).value(t)
    elif name == "three-component":
        frequencies, amplitudes = np.array([4.15, 4.85, 5.5]), np.array([0.1, 0.06, 0.04])
        phases = rng.uniform(0, 2 * np.pi, size=(2, 3))
        torque = np.column_stack([np.sin(2 * np.pi * np.outer(t, frequencies) + phases[j]) @ amplitudes
                                  for j in range(2)])
    elif name == "drifting":
        columns = []
        for _ in AXES:
            phase0 = rng.uniform(0, 2 * np.pi, size=2)
            # instantaneous frequencies 5.1 +- 0.5 Hz (period 20 s) and 3.8 +- 0.3 Hz (period 33 s)
            phase_a = 2 * np.pi * (5.1 * t - 0.5 * 20 / (2 * np.pi) * np.cos(2 * np.pi * t / 20)) + phase0[0]
            phase_b = 2 * np.pi * (3.8 * t - 0.3 * 33 / (2 * np.pi) * np.cos(2 * np.pi * t / 33)) + phase0[1]
            amplitude_a = 0.1 * (1 + 0.3 * np.sin(2 * np.pi * 0.13 * t))
            amplitude_b = 0.05 * (1 + 0.4 * np.sin(2 * np.pi * 0.07 * t + 1.0))
            columns.append(amplitude_a * np.sin(phase_a) + amplitude_b * np.sin(phase_b))
        torque = np.column_stack(columns)
    else:
        from tremor_sources.synthetic_tremor import TREMOR_PRESETS, SyntheticTremor

        torque = SyntheticTremor(TREMOR_PRESETS[name], seed).torque(t)
    return TorqueTrace(name, t, torque)


def read_tremor_record(path, sample_time: float = 0.005) -> TorqueTrace:
    """A tremor record from CSV (``time_s``, ``tau_tremor_rud_Nm``, ``tau_tremor_fe_Nm``); its rate
    must match ``sample_time`` (s). Errors name the file and the column."""
    from tremor_sources.csv_table import check_sample_time, read_columns

    table = read_columns(path, TREMOR_COLUMNS, kind="tremor record")
    check_sample_time(path, table["time_s"], sample_time, kind="tremor record")
    return TorqueTrace(Path(path).stem, table["time_s"], np.column_stack([table[c] for c in TREMOR_COLUMNS]))


def replayed_record(path, sample_time: float = 0.005, start: float = 1.0, axes: str = "fe") -> TorqueTrace:
    """The tremor torque a TremorSource in replay mode gives for a subject recording
    (``tremor_data`` record), sampled every ``sample_time`` s from ``start`` s into the
    record (default 1 s: past the band-pass filter's edge) to its end."""
    from tremor_sources.tremor_source import TremorSourceCore, TremorSourceSettings

    core = TremorSourceCore(TremorSourceSettings(mode="replay", record_file=str(path), replay_start=start,
                                                 replay_axes=axes))
    t = sample_time * np.arange(int(np.floor(core.signal.duration / sample_time)) + 1)
    return TorqueTrace(Path(path).stem, t, core.signal.torque(t))


def observe(record: TorqueTrace, delay: float, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    """The record as the predictor's sensor reports it (n, 2): ``delay`` s late (a whole
    number of samples; 0 before the first measurement) plus white noise of standard
    deviation ``noise`` (N*m, seeded)."""
    h = record.sample_time
    lag = int(round(delay / h))
    if delay < 0 or abs(lag * h - delay) > 1e-9 * max(h, delay):
        raise ValueError(f"tremor_delay must be a whole number of samples of the record ({h:g} s) to "
                         f"evaluate on a sampled record, got {delay!r} s")
    observed = np.zeros_like(record.torque)
    observed[lag:] = record.torque[:len(record.torque) - lag]
    if noise > 0:
        observed += np.random.default_rng(seed).normal(0.0, noise, observed.shape)
    return observed


def backend_label(settings: PredictorSettings, bmflc: BmflcSettings) -> str:
    """How tables and plots name the predictor; the oracle is named an upper bound."""
    if settings.backend == "bmflc":
        return (f"bmflc M={bmflc.window} D={bmflc.stride} n={bmflc.components} {bmflc.f_low:g}-{bmflc.f_high:g} Hz "
                f"S={bmflc.reg:g} U={bmflc.weight:g}")
    if settings.backend in UPPER_BOUND_BACKENDS:
        return f"{settings.backend} (true future: upper bound, simulation only)"
    return settings.backend


@dataclass(frozen=True)
class ForecastScores:
    """Scores per horizon step (rows k = 1..N) and axis (columns RUD, FE), and over the
    whole horizon (k = 1..N pooled, per axis)."""

    rmse: np.ndarray       # N*m
    r2: np.ndarray         # -
    pearson: np.ndarray    # -
    forecasts: int         # forecasts scored
    step_times: np.ndarray  # s, wall time of each make_step
    rmse_horizon: np.ndarray  # N*m, (2,): sqrt of the mean squared error over k = 1..N
    r2_horizon: np.ndarray    # -, (2,): 1 - sum_k SS_res,k / sum_k SS_tot,k

    @property
    def step_time_median(self) -> float:
        return float(np.median(self.step_times))

    @property
    def step_time_p99(self) -> float:
        return float(np.percentile(self.step_times, 99))


def run_forecasts(record: TorqueTrace, settings: PredictorSettings, bmflc: BmflcSettings,
                  progress: bool = False, noise: float = 0.0, seed: int = 0, sensed: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step the predictor through ``record`` as its sensor reports it (``observe`` with the
    settings' ``tremor_delay``, ``noise`` N*m; of ``sensed`` (n, 2) N*m instead of the
    record's torque when given, e.g. with the sensor noise of a corpus series): forecasts
    (n, N, 2), ready flags (n,) and the wall time of each step (n,) s."""
    core = TremorPredictorCore(settings, bmflc)
    n = len(record.time)
    forecasts = np.zeros((n, PREVIEW_STEPS, 2))
    ready = np.zeros(n, dtype=bool)
    step_times = np.empty(n)
    measured = record if sensed is None else TorqueTrace(record.name, record.time, np.asarray(sensed, float))
    samples = observe(measured, settings.tremor_delay, noise, seed)
    # the true future of step i is rows i+1 .. i+N; past the record's end (never scored) zero
    truth = np.vstack([record.torque, np.zeros((PREVIEW_STEPS, 2))]) if core.needs_future else None
    iterator = range(n)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"{settings.backend} on {record.name}", unit="step", leave=False)
    clock = time.perf_counter
    for i in iterator:
        start = clock()
        forecasts[i] = core.make_step(i * settings.sample_time, samples[i], None if truth is None else truth[i + 1:i + 1 + PREVIEW_STEPS])
        step_times[i] = clock() - start
        ready[i] = core.ready
    return forecasts, ready, step_times


def score_forecasts(record: TorqueTrace, forecasts: np.ndarray, ready: np.ndarray,
                    step_times: np.ndarray) -> ForecastScores:
    """RMSE, R^2 and Pearson r per horizon step over the forecasts made while ready whose
    horizon lies inside the record."""
    n, horizon, _ = forecasts.shape
    origins = np.flatnonzero(ready[: n - horizon])
    if origins.size < 2:
        raise ValueError(f"record {record.name!r} ({n} samples) is too short to score any forecast "
                         f"after the predictor's warm-up ({int(np.argmax(ready)) if ready.any() else n} samples)")
    rmse, r2, pearson, ss_res, ss_tot = (np.empty((horizon, 2)) for _ in range(5))
    for k in range(1, horizon + 1):
        truth = record.torque[origins + k]
        guess = forecasts[origins, k - 1]
        residual = truth - guess
        ss_res[k - 1] = np.sum(residual**2, axis=0)
        ss_tot[k - 1] = np.sum((truth - truth.mean(axis=0)) ** 2, axis=0)
        rmse[k - 1] = np.sqrt(ss_res[k - 1] / len(origins))
        r2[k - 1] = 1.0 - ss_res[k - 1] / ss_tot[k - 1]
        for j in range(2):
            spread = np.std(guess[:, j]) * np.std(truth[:, j])
            pearson[k - 1, j] = (np.mean((guess[:, j] - guess[:, j].mean()) * (truth[:, j] - truth[:, j].mean()))
                                 / spread) if spread > 0 else np.nan
    rmse_horizon = np.sqrt(ss_res.sum(axis=0) / (horizon * len(origins)))
    r2_horizon = 1.0 - ss_res.sum(axis=0) / ss_tot.sum(axis=0)
    return ForecastScores(rmse, r2, pearson, int(origins.size), step_times, rmse_horizon, r2_horizon)


def evaluate(record: TorqueTrace, settings: PredictorSettings, bmflc: BmflcSettings,
             progress: bool = False, noise: float = 0.0, seed: int = 0) -> ForecastScores:
    """Forecasts of the predictor on ``record`` (observed ``settings.tremor_delay`` late,
    with ``noise`` N*m), scored."""
    return score_forecasts(record, *run_forecasts(record, settings, bmflc, progress, noise, seed))


SUMMARY_HEADER = ("predictor", "RMSE@1 RUD", "R2@1 RUD", "RMSE@1 FE", "R2@1 FE",
                  "RMSE 1-N RUD", "R2 1-N RUD", "RMSE 1-N FE", "R2 1-N FE")


def _summary_values(s: ForecastScores) -> tuple[float, ...]:
    """The columns of ``SUMMARY_HEADER`` after the label."""
    return (s.rmse[0, 0], s.r2[0, 0], s.rmse[0, 1], s.r2[0, 1],
            s.rmse_horizon[0], s.r2_horizon[0], s.rmse_horizon[1], s.r2_horizon[1])


def format_summary(scores_by_label: dict[str, ForecastScores], sample_time: float) -> str:
    """One row per predictor: the 1-step-ahead error beside the full-horizon one (pooled
    over k = 1..N), RMSE in N*m."""
    horizon = next(iter(scores_by_label.values())).r2.shape[0]
    width = max(len(SUMMARY_HEADER[0]), *(len(label) for label in scores_by_label))
    lines = [f"1 step = {1e3 * sample_time:g} ms ahead; 1-N = k = 1..{horizon} pooled "
             f"({1e3 * sample_time:g}-{1e3 * horizon * sample_time:g} ms); RMSE in N.m",
             f"{SUMMARY_HEADER[0]:<{width}} | " + " ".join(f"{h:>12}" for h in SUMMARY_HEADER[1:])]
    for label, scores in scores_by_label.items():
        lines.append(f"{label:<{width}} | " + " ".join(f"{v:>12.4f}" for v in _summary_values(scores)))
    return "\n".join(lines)


def write_summary_csv(scores_by_label: dict[str, ForecastScores], path: Path) -> Path:
    """The table of ``format_summary`` as CSV (one row per predictor)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as handle:
        handle.write("predictor,rmse_k1_rud_Nm,r2_k1_rud,rmse_k1_fe_Nm,r2_k1_fe,"
                     "rmse_horizon_rud_Nm,r2_horizon_rud,rmse_horizon_fe_Nm,r2_horizon_fe\n")
        for label, scores in scores_by_label.items():
            handle.write(f'"{label}",' + ",".join(f"{v:.6g}" for v in _summary_values(scores)) + "\n")
    return path


def format_scores(scores: ForecastScores, sample_time: float) -> str:
    """A table: one row per horizon step, RMSE / R^2 / r for RUD and FE."""
    lines = [f"{'k':>3} {'ahead ms':>8} | {'RMSE RUD':>9} {'R2 RUD':>7} {'r RUD':>6} | "
             f"{'RMSE FE':>9} {'R2 FE':>7} {'r FE':>6}",
             f"{'':>3} {'':>8} | {'N.m':>9} {'':>7} {'':>6} | {'N.m':>9}"]
    for k in range(scores.r2.shape[0]):
        cells = []
        for j in range(2):
            r = scores.pearson[k, j]
            cells.append(f"{scores.rmse[k, j]:>9.4f} {scores.r2[k, j]:>7.3f} "
                         f"{'n/a' if np.isnan(r) else f'{r:.3f}':>6}")
        lines.append(f"{k + 1:>3} {1e3 * (k + 1) * sample_time:>8.0f} | {cells[0]} | {cells[1]}")
    return "\n".join(lines)


def plot_scores(scores_by_label: dict[str, ForecastScores], sample_time: float, title: str, path: Path) -> Path:
    """R^2 and RMSE against the forecast horizon (ms), one line per label and axis."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_r2, ax_rmse) = plt.subplots(1, 2, figsize=(11, 4.2))
    for label, scores in scores_by_label.items():
        ahead = 1e3 * sample_time * np.arange(1, scores.r2.shape[0] + 1)
        for j, (axis, style) in enumerate(zip(AXES, ("-", "--"))):
            ax_r2.plot(ahead, scores.r2[:, j], style, marker=".", label=f"{label} {axis.upper()}")
            ax_rmse.plot(ahead, scores.rmse[:, j], style, marker=".", label=f"{label} {axis.upper()}")
    ax_r2.set(xlabel="forecast horizon (ms)", ylabel="R² (-)", title="R² per horizon step")
    ax_r2.set_ylim(top=1.02)
    ax_r2.grid(alpha=0.3)
    ax_rmse.set(xlabel="forecast horizon (ms)", ylabel="RMSE (N·m)", title="RMSE per horizon step")
    ax_rmse.grid(alpha=0.3)
    ax_rmse.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_scores_csv(scores: ForecastScores, sample_time: float, path: Path) -> Path:
    """The table of ``format_scores`` as CSV (one row per horizon step)."""
    k = np.arange(1, scores.r2.shape[0] + 1)
    data = np.column_stack([k, 1e3 * k * sample_time, scores.rmse[:, 0], scores.r2[:, 0], scores.pearson[:, 0],
                            scores.rmse[:, 1], scores.r2[:, 1], scores.pearson[:, 1]])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, data, delimiter=",", fmt=["%d", "%g"] + ["%.6g"] * 6, comments="",
               header="k,ahead_ms,rmse_rud_Nm,r2_rud,pearson_rud,rmse_fe_Nm,r2_fe,pearson_fe")
    return path
