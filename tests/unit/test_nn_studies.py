"""The chapter-2 studies on Dask: a tiny Table 2.1 (2 architectures x 1 tiny subject, 2
epochs) completes and writes its table, a second run recomputes nothing, a changed setting
is a new cell, the EMG ablation reuses Table 2.1's cells, BMFLC extrapolates a sinusoid."""
from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_networks.corpus import CorpusSettings
from tremorsim.nn_studies import (STUDIES, StudySettings, bmflc_window_forecasts, cell_id, run_study,
                                     study_cells, table_rows)


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    from tremor_data.synthetic import default_subject, write_subject

    folder = tmp_path_factory.mktemp("study_data")
    write_subject(replace(default_subject("S1"), duration_s=12.0), folder)
    return folder


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client, LocalCluster

    # both closed by their context managers, the client first, and no dashboard: with a
    # bare cluster.close() a fresh-clone run once printed "Future exception was never
    # retrieved" (a TimeoutError) at exit, rc 0
    with LocalCluster(processes=False, n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as c:
        yield c


def tiny(data_dir, **changes) -> StudySettings:
    """200 Hz (1 s in, 100 ms = 20 samples ahead), every 4th window, 2 epochs."""
    return replace(StudySettings(data_dir=str(data_dir), subjects=("S1",), architectures=("mlp", "cnn1"),
                                 rate_hz=200.0, stride=4, max_epochs=2, batch_size=32), **changes)


@pytest.fixture(scope="module")
def first_run(data_dir, client, tmp_path_factory):
    out = tmp_path_factory.mktemp("studies")
    return out, run_study("table2.1", tiny(data_dir), out, client, progress=False, log=lambda *_: None)


def test_tiny_table_2_1_completes_and_writes_its_table(first_run):
    out, result = first_run
    assert (result.computed, result.reused) == (2, 0)
    assert result.table_md.read_text() == result.markdown
    assert "| S1 | MLP |" in result.markdown and "| S1 | CNN 1 |" in result.markdown
    assert "| mean of 1 | CNN 1 |" in result.markdown
    with result.table_csv.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["Subject", "Model", "RMSE", "R-Squared", "PC", "cell wall s", "cells"]
    assert [r[:2] for r in rows[1:]] == [["S1", "MLP"], ["S1", "CNN 1"], ["mean of 1", "MLP"],
                                         ["mean of 1", "CNN 1"]]
    cells = sorted((out / "table2.1" / "cells").glob("*.json"))
    assert len(cells) == 2
    for path in cells:
        data = json.loads(path.read_text())
        assert data["wall_s"] > 0 and data["scores"]["epochs_run"] == 2
        assert 0 < data["scores"]["rmse"] < 1
        assert path.stem == cell_id(data["cell"])
    summary = json.loads((out / "table2.1" / "study.json").read_text())
    assert summary["computed"] == 2 and set(summary["cell_wall_s"]) == {p.stem for p in cells}


def test_second_run_recomputes_nothing(first_run, data_dir, client):
    out, result = first_run
    before = {p: p.read_text() for p in (out / "table2.1" / "cells").glob("*.json")}
    again = run_study("table2.1", tiny(data_dir), out, client, progress=False, log=lambda *_: None)
    assert (again.computed, again.reused) == (0, 2)
    assert {p: p.read_text() for p in before} == before
    assert again.markdown == result.markdown


def test_a_changed_setting_is_a_new_cell(data_dir):
    ids = {cell_id(c) for c in study_cells("table2.1", tiny(data_dir))}
    assert ids.isdisjoint(cell_id(c) for c in study_cells("table2.1", tiny(data_dir, max_epochs=3)))
    assert ids == {cell_id(c) for c in study_cells("table2.1", tiny(data_dir))}
    assert {c["learning_rate"] for c in study_cells("table2.1", tiny(data_dir, learning_rate=1e-4))} == {1e-4}
    assert {c["learning_rate"] for c in study_cells("table2.4", tiny(data_dir, learning_rate=1e-4))} == {
        0.01, 0.001, 0.0001}   # Table 2.4's own rates


def test_emg_ablation_reuses_table_2_1_cells(first_run, data_dir, client):
    out, _ = first_run
    result = run_study("emg-ablation", tiny(data_dir, architectures=("mlp",)), out, client, progress=False,
                       log=lambda *_: None)
    assert (result.computed, result.reused) == (1, 1)   # MLP on EMG + FE angle comes from Table 2.1
    labels = [r[:3] for r in table_rows("emg-ablation", result.results)[1]]
    assert labels[:2] == [["S1", "MLP", "EMG + FE angle"], ["S1", "MLP", "FE angle only"]]


def test_hyperparameter_tables_average_over_subjects():
    results = [{"cell": {"subject": s, "learning_rate": lr}, "wall_s": 2.0,
                "scores": {"rmse": rmse, "r2": 0.5, "pearson": 0.9}}
               for s, lr, rmse in (("S1", 0.01, 0.2), ("S4", 0.01, 0.4), ("S1", 0.001, 0.1))]
    header, rows = table_rows("table2.4", results)
    assert header[:4] == ["Learning Rate", "RMSE", "R-Squared", "PC"]
    assert rows[0][0] == "0.01" and rows[0][-1] == 2
    assert_allclose(rows[0][1], 0.3)
    assert rows[1][0] == "0.001" and rows[1][-1] == 1


def test_bmflc_extrapolates_a_tremor_sinusoid():
    rate, horizon = 1000.0, 100
    t = np.arange(1000 + horizon) / rate
    signal = 0.4 + 0.2 * np.sin(2 * np.pi * 5.0 * t + 0.3)   # scaled: 0 rad reads 0.4
    guess = bmflc_window_forecasts(signal[None, :1000], rate, horizon, 0.4, reg=1e-3)
    assert_allclose(guess[0], signal[1000:], atol=0.01)   # 5 % of the amplitude, 100 ms ahead
    shrunk = bmflc_window_forecasts(signal[None, :1000], rate, horizon, 0.4, reg=50.0)
    assert np.ptp(shrunk) < 0.9 * np.ptp(signal[1000:])   # the thesis's ridge shrinks the amplitude


def test_every_study_has_cells_and_bad_settings_are_listed(data_dir):
    for name in STUDIES:
        assert study_cells(name, tiny(data_dir, architectures=()))
    assert len(study_cells("table2.1", StudySettings())) == 40
    assert len(study_cells("table2.2", StudySettings())) == 24   # 8 windows x S1, S4, S5
    with pytest.raises(SettingsError) as error:
        study_cells("table2.1", StudySettings(stride=0, max_epochs=-1, architectures=("gru",)))
    assert len(error.value.problems) == 3
    assert "architectures must be one of" in " ".join(error.value.problems)
    with pytest.raises(SettingsError, match="study must be one of table2.1, table2.2"):
        study_cells("table9", StudySettings())


def test_study_command_refuses_missing_records_before_starting_a_cluster(tmp_path, capsys):
    from tremorsim.cli import main

    assert main(["nn", "study", "bmflc-baseline", "--data", str(tmp_path), "--subjects", "S1", "S9"]) == 2
    captured = capsys.readouterr()
    assert f"no such record(s): {tmp_path / 'S1.csv'}, {tmp_path / 'S9.csv'}" in captured.err
    assert "Dask" not in captured.out


# --- on the corpus ---------------------------------------------------------------------

TINY_CORPUS = CorpusSettings(duration_s=6.0, train_subjects=2, validation_subjects=1, test_subjects=1,
                             harmonic_series=0, multi_series=0, replay=False, seed=3)


def tiny_corpus_study(**changes) -> StudySettings:
    """The tiny corpus at 200 Hz (1 s in, 100 ms = 20 samples ahead), one epoch of 256
    windows, forecast origins every 50 samples."""
    return replace(StudySettings(rate_hz=200.0, corpus=TINY_CORPUS, architectures=("mlp",), max_epochs=1,
                                 windows_per_epoch=256, stride=50, batch_size=32), **changes)


@pytest.fixture(scope="module")
def corpus_run(client, tmp_path_factory):
    out = tmp_path_factory.mktemp("corpus_studies")
    return out, run_study("table2.1", tiny_corpus_study(), out, client, progress=False, log=lambda *_: None)


def test_corpus_study_table_matches_its_saved_network_scored_independently(corpus_run):
    """The S4 row of the table against the saved checkpoint run by ONNX Runtime on windows
    cut by hand from the saved corpus, R^2 computed here, and hold the same way."""
    from tremor_networks.checkpoint import load_checkpoint
    from tremor_networks.corpus import TremorCorpus
    from tremor_networks.inference import OnnxRuntimeRunner

    out, result = corpus_run
    assert (result.computed, result.reused) == (1, 0)
    [cell] = result.results
    [corpus_file] = (out / "corpus").glob("*.npz")
    series = next(s for s in TremorCorpus.load(corpus_file).series if s.name == "S4-physiological")
    checkpoint = load_checkpoint(cell["scores"]["checkpoint"])
    n_in, horizon, history, stride = 200, 20, 400, 50     # 1 s, 100 ms; the evaluation's history and stride
    origins = np.arange(history, series.clean.size - horizon + 1, stride)
    runner = OnnxRuntimeRunner(checkpoint.build_model(), n_in, 1, batch=origins.size)
    runner.input[:, :, 0] = np.stack([series.observed[p - n_in:p] for p in origins])
    network = runner.run()
    truth = np.stack([series.clean[p:p + horizon] for p in origins])
    hold = np.repeat(series.observed[origins - 1][:, None], horizon, axis=1)

    def r2(guess, step):   # about the series' mean (nn_corpus.step_scores's convention)
        t, g = truth[:, step - 1].astype(float), guess[:, step - 1].astype(float)
        return 1.0 - np.sum((t - g) ** 2) / np.sum((t - truth.mean()) ** 2)

    expected = {"network R2@1": r2(network, 1), "network R2@H": r2(network, horizon), "hold R2@1": r2(hold, 1),
                "hold R2@H": r2(hold, horizon)}
    header, rows = table_rows("table2.1", result.results)
    [row] = [r for r in rows if r[:2] == ["MLP", "S4"]]
    for column, value in expected.items():
        assert_allclose(row[header.index(column)], value, rtol=0, atol=2e-5)
    assert f"| MLP | S4 | 1 | {expected['network R2@1']:.3f} |" in result.markdown
    assert (out / "table2.1" / "series.md").read_text().count("| MLP |") == len(cell["scores"]["series"])
    groups = [r[1] for r in rows]
    assert groups[-2:] == ["held-out subjects", "held-out families"]
    assert {"S5", "harmonic (loop)", "amplitude x0.25", "amplitude x4", "three components"} <= set(groups)


def test_corpus_study_reuses_its_corpus_and_cells(corpus_run, client):
    out, result = corpus_run
    again = run_study("table2.1", tiny_corpus_study(), out, client, progress=False, log=lambda *_: None)
    assert (again.computed, again.reused) == (0, 1)
    assert again.markdown == result.markdown
    cells = study_cells("table2.3", tiny_corpus_study())
    assert [c["activation"] for c in cells] == ["tanh", "relu", "leaky_relu", "sigmoid"]   # one cell each
    assert {c["subject"] for c in cells} == {"corpus"}


def test_corpus_studies_refuse_what_has_no_corpus_form():
    with pytest.raises(SettingsError, match="no EMG"):
        study_cells("emg-ablation", tiny_corpus_study())
    with pytest.raises(SettingsError, match="bmflc-baseline has no corpus form"):
        study_cells("bmflc-baseline", tiny_corpus_study())
    with pytest.raises(SettingsError) as error:
        study_cells("table2.1", tiny_corpus_study(rate_hz=1000.0, windows_per_epoch=8, residual="quadratic"))
    text = " ".join(error.value.problems)
    assert "corpus.rate_hz (200 Hz) must be the study's rate_hz (1000 Hz)" in text
    assert "run at the loop's 200 Hz" in text and "windows_per_epoch" in text and "residual" in text
