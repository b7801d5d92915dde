"""The BMFLC parametric study of thesis section 3.2.4: forecast error and cost per step
over window M, stride Delta, components n, S and U, and the band.

``sweep`` varies one parameter at a time around a base setting (the thesis's way);
``grid`` takes every combination. Each case runs the predictor core over the same record
(``predictor_fmu.evaluation``, observed with the same sensor delay and noise); a case whose
settings are invalid is reported, not fatal. The table gives the 1-step-ahead error (what
the applied command depends on most) beside the full-horizon one (k = 1..N pooled).
"""
from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cosim_common.settings import SettingsError
from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.evaluation import ForecastScores, TorqueTrace, evaluate
from predictor_fmu.predictor import PredictorSettings

STUDY_FIELDS = ("window", "stride", "components", "reg", "weight", "band")


@dataclass(frozen=True)
class StudyCase:
    settings: BmflcSettings
    scores: ForecastScores | None
    error: str = ""


def _with(base: BmflcSettings, name: str, value) -> BmflcSettings:
    if name == "band":
        return dataclasses.replace(base, f_low=value[0], f_high=value[1])
    return dataclasses.replace(base, **{name: value})


def study_settings(values: dict[str, list], base: BmflcSettings, mode: str) -> list[BmflcSettings]:
    """The cases: ``values`` maps a study field (``STUDY_FIELDS``; ``band`` as (f_low,
    f_high) Hz) to the values to try. ``sweep``: the base, then each value of each field
    alone; ``grid``: every combination (fields not given stay at the base)."""
    if mode == "sweep":
        cases = [base]
        for name, options in values.items():
            cases += [s for s in (_with(base, name, v) for v in options) if s not in cases]
        return cases
    if mode != "grid":
        raise ValueError(f"study mode must be 'sweep' or 'grid', got {mode!r}")
    names = list(values)
    cases = []
    for combination in itertools.product(*(values[n] for n in names)):
        settings = base
        for name, value in zip(names, combination):
            settings = _with(settings, name, value)
        cases.append(settings)
    return cases


def run_study(record: TorqueTrace, cases: list[BmflcSettings], progress: bool = True, tremor_delay: float = 0.0,
              noise: float = 0.0, seed: int = 0) -> list[StudyCase]:
    """Evaluate every case on ``record`` observed ``tremor_delay`` s late with ``noise``
    N*m (``evaluation.observe``); the history buffer is sized to each window."""
    iterator = cases
    if progress:
        from tqdm import tqdm

        iterator = tqdm(cases, desc=f"BMFLC study on {record.name}", unit="case")
    results = []
    for settings in iterator:
        common = PredictorSettings(backend="bmflc", sample_time=record.sample_time,
                                   history_length=max(1, settings.window), tremor_delay=tremor_delay)
        try:
            results.append(StudyCase(settings, evaluate(record, common, settings, noise=noise, seed=seed)))
        except SettingsError as exc:
            results.append(StudyCase(settings, None, "; ".join(exc.problems)))
        except ValueError as exc:
            results.append(StudyCase(settings, None, str(exc)))
    return results


HEADER = ("M", "Delta", "n", "band Hz", "S", "U", "R2@1", "R2@10", "R2@20", "R2 1-20", "RMSE@1 N.m",
          "RMSE@20 N.m", "RMSE 1-20 N.m", "step us", "p99 us")
HEAD_COLUMNS = 6  # the settings; a row of an invalid case has one more: its error


def study_rows(results: list[StudyCase]) -> list[tuple]:
    """One row per case; R^2 and RMSE averaged over the two axes (k = 1, 10, 20, and the
    whole horizon k = 1..20 pooled)."""
    rows = []
    for case in results:
        s = case.settings
        head = (s.window, s.stride, s.components, f"{s.f_low:g}-{s.f_high:g}", s.reg, s.weight)
        if case.scores is None:
            rows.append(head + (case.error,))
            continue
        scores = case.scores
        r2, rmse = scores.r2.mean(axis=1), scores.rmse.mean(axis=1)
        rows.append(head + (r2[0], r2[9], r2[19], float(scores.r2_horizon.mean()), rmse[0], rmse[19],
                            float(scores.rmse_horizon.mean()), 1e6 * scores.step_time_median,
                            1e6 * scores.step_time_p99))
    return rows


def format_study(rows: list[tuple]) -> str:
    widths = (5, 5, 4, 8, 8, 6, 7, 7, 7, 7, 10, 11, 13, 8, 8)
    formats = (".3f",) * 4 + (".4f",) * 3 + (".1f",) * 2
    lines = [" ".join(h.rjust(w) for h, w in zip(HEADER, widths))]
    for row in rows:
        head = " ".join(str(v if not isinstance(v, float) else f"{v:g}").rjust(w)
                        for v, w in zip(row[:HEAD_COLUMNS], widths))
        if len(row) == HEAD_COLUMNS + 1:
            lines.append(f"{head}  invalid: {row[HEAD_COLUMNS]}")
            continue
        tail = " ".join(f"{v:{f}}".rjust(w) for v, w, f in zip(row[HEAD_COLUMNS:], widths[HEAD_COLUMNS:], formats))
        lines.append(f"{head} {tail}")
    return "\n".join(lines)


def write_study_csv(rows: list[tuple], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    names = ("window", "stride", "components", "band_Hz", "reg", "weight", "r2_k1", "r2_k10", "r2_k20",
             "r2_horizon", "rmse_k1_Nm", "rmse_k20_Nm", "rmse_horizon_Nm", "step_median_us", "step_p99_us")
    with path.open("w") as handle:
        handle.write(",".join(names) + ",error\n")
        for row in rows:
            if len(row) == HEAD_COLUMNS + 1:
                empty = "," * (len(names) - HEAD_COLUMNS + 1)
                handle.write(",".join(map(str, row[:HEAD_COLUMNS])) + empty + '"'
                             + row[HEAD_COLUMNS].replace('"', "'") + '"\n')
            else:
                handle.write(",".join(f"{v:.6g}" if isinstance(v, float) else str(v) for v in row) + ",\n")
    return path


def best_case(results: list[StudyCase]) -> StudyCase | None:
    """The valid case with the highest R^2 at the last horizon step (mean over axes)."""
    valid = [c for c in results if c.scores is not None]
    return max(valid, key=lambda c: float(np.mean(c.scores.r2[-1]))) if valid else None
