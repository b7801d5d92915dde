"""Unit tests of the forecast evaluation (scores, tremor records from CSV) and the commands."""
import csv

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremorsim.cli import main
from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.evaluation import (SIGNALS, TorqueTrace, read_tremor_record, score_forecasts,
                                      signal_record)
from tremor_sources.csv_table import TableFileError

H = 0.005


def test_scores_of_a_perfect_and_of_a_zero_forecast():
    record = signal_record("three-component", duration=5.0)
    n = len(record.time)
    perfect = np.stack([record.torque[np.minimum(np.arange(n) + k, n - 1)] for k in range(1, 21)], axis=1)
    ready = np.ones(n, dtype=bool)
    scores = score_forecasts(record, perfect, ready, np.zeros(n))
    assert_allclose(scores.r2, 1.0, atol=1e-12)
    assert_allclose(scores.pearson, 1.0, atol=1e-12)
    assert_allclose(scores.rmse, 0.0, atol=1e-15)
    zero = score_forecasts(record, np.zeros_like(perfect), ready, np.zeros(n))
    assert np.all(np.isnan(zero.pearson))
    assert_allclose(zero.r2, 0.0, atol=0.01)  # the record's mean is about zero
    assert zero.forecasts == n - 20


def test_only_ready_forecasts_are_scored():
    record = signal_record("grid", duration=2.0)
    n = len(record.time)
    ready = np.arange(n) >= 150
    scores = score_forecasts(record, np.zeros((n, 20, 2)), ready, np.zeros(n))
    assert scores.forecasts == n - 20 - 150


@pytest.mark.parametrize("name", list(SIGNALS))
def test_named_signals_are_seeded_tremor_torques(name):
    a, b = signal_record(name, 4.0, seed=1), signal_record(name, 4.0, seed=1)
    assert np.array_equal(a.torque, b.torque) and a.torque.shape == (800, 2)
    assert 0.02 < np.sqrt(np.mean(a.torque**2)) < 0.5
    assert not np.array_equal(a.torque, signal_record(name, 4.0, seed=2).torque)


def write(path, header, rows):
    path.write_text(header + "\n" + "\n".join(",".join(f"{v}" for v in r) for r in rows) + "\n")
    return path


def test_tremor_record_from_csv(tmp_path):
    t = H * np.arange(100)
    path = write(tmp_path / "rec.csv", "time_s,tau_tremor_rud_Nm,tau_tremor_fe_Nm", np.column_stack([t, 0 * t, np.sin(t)]))
    record = read_tremor_record(path)
    assert isinstance(record, TorqueTrace) and record.name == "rec"
    assert_allclose(record.torque[:, 1], np.sin(t), atol=1e-15)


@pytest.mark.parametrize("rows,header,message", [
    ([[0, 0, 0], [H, float("nan"), 0], [2 * H, 0, 0]], "time_s,tau_tremor_rud_Nm,tau_tremor_fe_Nm",
     "column 'tau_tremor_rud_Nm' has 1 missing or non-finite value(s) (NaN gaps), first at data row 2"),
    ([[0, 0, 0], [0.001, 0, 0], [0.002, 0, 0]], "time_s,tau_tremor_rud_Nm,tau_tremor_fe_Nm",
     "column 'time_s' must be spaced by 0.005 s (200 Hz), got 0.001 s at data row 2 (rate mismatch)"),
    ([[0, 0], [H, 0]], "time_s,tau_tremor_rud_Nm", "missing column 'tau_tremor_fe_Nm'"),
])
def test_bad_tremor_records_name_the_file_and_column(tmp_path, rows, header, message):
    path = write(tmp_path / "bad.csv", header, rows)
    with pytest.raises(TableFileError) as info:
        read_tremor_record(path)
    assert str(path) in str(info.value) and message in str(info.value)


def test_predict_eval_command_writes_table_csv_and_plot(tmp_path, capsys):
    assert main(["predict-eval", "--signal", "drifting", "--duration", "3", "--window", "200", "--stride", "2",
                 "--reg", "0.01", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "bmflc M=200 D=2" in out and " 20      100 |" in out
    table = np.loadtxt(tmp_path / "predict_eval.csv", delimiter=",", skiprows=1)
    assert table.shape == (20, 8) and np.all(table[:, 3] > 0.8)
    assert (tmp_path / "predict_eval.png").stat().st_size > 10_000


def test_predict_eval_reports_a_bad_record_as_an_error(tmp_path, capsys):
    path = write(tmp_path / "gap.csv", "time_s,tau_tremor_rud_Nm,tau_tremor_fe_Nm", [[0, 0, 0], [H, 0, "nan"]])
    assert main(["predict-eval", "--signal", str(path), "--out", str(tmp_path)]) == 2
    assert "column 'tau_tremor_fe_Nm'" in capsys.readouterr().err


def test_bmflc_study_command_sweeps_and_reports_invalid_cases(tmp_path, capsys):
    assert main(["bmflc-study", "--signal", "three-component", "--duration", "3", "--window", "100,3",
                 "--reg", "0.01", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "invalid: bmflc_window must be >= bmflc_stride" in out
    assert "best R2@20: M=150 Delta=5 n=16 band 2-7 Hz S=0.01" in out  # one at a time: M stays 150
    lines = (tmp_path / "bmflc_study.csv").read_text().splitlines()
    assert len(lines) == 1 + 4  # the base case, M = 100, M = 3 (invalid), S = 0.01 with the base M


def test_study_grid_takes_every_combination():
    from predictor_fmu.study import study_settings

    cases = study_settings({"window": [100, 200], "band": [(2.0, 7.0), (3.0, 6.0)]}, BmflcSettings(), "grid")
    assert [(c.window, c.f_low, c.f_high) for c in cases] == [(100, 2.0, 7.0), (100, 3.0, 6.0),
                                                              (200, 2.0, 7.0), (200, 3.0, 6.0)]


def test_predict_eval_on_a_replayed_subject_recording(tmp_path, capsys):
    from tremor_data import SubjectSettings, write_subject

    path, _ = write_subject(SubjectSettings(subject="S1", duration_s=4.0), tmp_path)
    assert main(["predict-eval", "--replay", "--signal", str(path), "--window", "200", "--stride", "2",
                 "--reg", "0.01", "--out", str(tmp_path / "out")]) == 0
    assert "on S1 (600 samples" in capsys.readouterr().out  # about 3 s from 1 s into the record, at 200 Hz
    table = np.loadtxt(tmp_path / "out" / "predict_eval.csv", delimiter=",", skiprows=1)
    assert np.all(table[:, 6] > 0.5)  # FE R^2 per horizon step: real forecasts


def test_predict_eval_sets_bmflc_between_hold_and_the_oracle_with_one_step_and_horizon_errors(tmp_path, capsys):
    """Several backends in one call: a per-step table each, then the 1-step-ahead error
    beside the full-horizon one per backend; the oracle is named an upper bound."""
    from predictor_fmu.evaluation import evaluate
    from predictor_fmu.predictor import PredictorSettings

    assert main(["predict-eval", "--signal", "three-component", "--duration", "3", "--backend", "hold,bmflc,oracle",
                 "--delay", "0.01", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "the predictor sees the tremor 10 ms late" in out
    assert "1 step = 5 ms ahead; 1-N = k = 1..20 pooled (5-100 ms)" in out
    assert "oracle (true future: upper bound, simulation only) |" in out
    with (tmp_path / "predict_eval_summary.csv").open() as handle:
        summary = list(csv.reader(handle))
    assert summary[0][:3] == ["predictor", "rmse_k1_rud_Nm", "r2_k1_rud"]
    assert [row[0] for row in summary[1:]] == [
        "hold", "bmflc M=150 D=5 n=16 2-7 Hz S=50 U=1", "oracle (true future: upper bound, simulation only)"]
    hold = evaluate(signal_record("three-component", 3.0), PredictorSettings("hold", H, 400, 0.01), BmflcSettings())
    assert_allclose([float(v) for v in summary[1][1:]],
                    [hold.rmse[0, 0], hold.r2[0, 0], hold.rmse[0, 1], hold.r2[0, 1], hold.rmse_horizon[0],
                     hold.r2_horizon[0], hold.rmse_horizon[1], hold.r2_horizon[1]], rtol=1e-5)
    assert_allclose([float(v) for v in summary[3][1:]], [0, 1, 0, 1, 0, 1, 0, 1], atol=0)
    for backend in ("hold", "bmflc", "oracle"):
        assert np.loadtxt(tmp_path / f"predict_eval_{backend}.csv", delimiter=",", skiprows=1).shape == (20, 8)


@pytest.mark.parametrize("arguments,message", [
    (["--backend", "hold,nn"], "--backend takes distinct comma-separated backends out of none, hold, bmflc, "
                               "oracle, got 'hold,nn'"),
    (["--delay", "0.0075"], "tremor_delay must be a whole number of samples of the record (0.005 s)"),
])
def test_predict_eval_rejects_bad_backends_and_delays(tmp_path, capsys, arguments, message):
    assert main(["predict-eval", "--duration", "2", "--out", str(tmp_path), *arguments]) == 2
    assert message in capsys.readouterr().err


def test_bmflc_study_reports_the_one_step_error_beside_the_horizon(tmp_path, capsys):
    assert main(["bmflc-study", "--signal", "three-component", "--duration", "3", "--reg", "0.01",
                 "--delay", "0.02", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "samples seen 20 ms late" in out
    assert "R2 1-20" in out and "RMSE@1 N.m" in out and "RMSE 1-20 N.m" in out
    lines = (tmp_path / "bmflc_study.csv").read_text().splitlines()
    names = lines[0].split(",")
    assert names[6:13] == ["r2_k1", "r2_k10", "r2_k20", "r2_horizon", "rmse_k1_Nm", "rmse_k20_Nm", "rmse_horizon_Nm"]
    base = dict(zip(names, lines[1].split(",")))
    assert float(base["rmse_k1_Nm"]) < float(base["rmse_horizon_Nm"])  # one step ahead is the easiest


def test_the_commands_default_delay_is_the_tremor_sources():
    from predictor_fmu.commands import DEFAULT_DELAY
    from tremor_sources.tremor_source import TremorSourceSettings

    assert DEFAULT_DELAY == TremorSourceSettings().tremor_delay
