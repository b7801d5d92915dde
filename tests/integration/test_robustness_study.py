"""The robustness study (thesis Fig. 3.14), shortened to the nominal and the heavy hand over
3 s: the nominal hand tracks best without tremor, the heavy one is off by more, and the
table and figure are written."""
import pytest

from tremorsim.studies import robustness_study


def test_the_heavy_hand_tracks_worse_than_the_nominal_one(tmp_path):
    study = robustness_study(tmp_path, hands=("mannequin", "p95_male"), predictor="bmflc", stop_time=3.0,
                             progress=False, log=lambda *_: None)
    nominal, heavy = study.tracking["mannequin"], study.tracking["p95_male"]
    assert nominal.tracking_rms[1] < 0.005                      # rad: the thesis's tracking goal
    assert heavy.tracking_rms[1] > 3 * nominal.tracking_rms[1]  # FE carries the extra weight
    assert set(study.with_tremor) == {"mannequin", "p95_male"}
    assert study.figure.stat().st_size > 10_000
    assert "| p95_male |" in (tmp_path / "robustness.md").read_text()


def test_an_unknown_predictor_is_refused(tmp_path):
    with pytest.raises(ValueError, match="predictor must be 'network' or 'bmflc', got 'lstm'"):
        robustness_study(tmp_path, predictor="lstm", log=lambda *_: None)
