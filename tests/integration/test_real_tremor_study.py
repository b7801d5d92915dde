"""The real-tremor study (thesis Fig. 3.17), shortened to one subject and 3 s: every run
is there, the oracle bounds the predictors, the table and figure are written; a missing
record is refused by name."""
import math

import pytest

from tremorsim.studies import REAL_TREMOR_RUNS, real_tremor_study


def test_real_tremor_study_compares_the_predictors_per_subject(tmp_path):
    study = real_tremor_study(tmp_path, subjects=("S4",), stop_time=3.0, progress=False, log=lambda *_: None)
    assert set(study.ratios) == {"S4"} and set(study.ratios["S4"]) == set(REAL_TREMOR_RUNS)
    s4 = study.ratios["S4"]
    # every MPC run suppresses S4's tremor, which is in FE; the record is replayed on FE only,
    # so RUD carries no tremor and gets no ratio (its band RMS is the FE motion's coupling)
    for label in REAL_TREMOR_RUNS:
        assert 0.0 < s4[label][1] < 1.0 and math.isnan(s4[label][0]), (label, s4[label])
    assert s4["mpc_oracle"][1] < min(s4["mpc_bmflc"][1], s4["mpc_network"][1], s4["mpc"][1])
    assert study.figure.stat().st_size > 10_000
    assert (tmp_path / "real_tremor.md").read_text().startswith("tremor-band RMS")
    assert (tmp_path / "S4" / "report.md").is_file()


def test_a_missing_record_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.csv"):
        real_tremor_study(tmp_path, subjects=(), records=(tmp_path / "nowhere.csv",), progress=False,
                          log=lambda *_: None)
