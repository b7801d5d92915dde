"""``tremorsim data synth|info|spectrogram`` end to end on a short synthetic subject."""
import json

import pytest

from tremorsim.cli import main


@pytest.fixture(scope="module")
def synthetic_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    assert main(["data", "synth", "--out", str(out), "--subjects", "S3", "S4", "--duration", "12",
                 "--quiet"]) == 0
    return out


def test_synth_writes_record_sidecar_and_truth(synthetic_dir):
    names = sorted(p.name for p in synthetic_dir.iterdir())
    assert names == ["S3.csv", "S3.json", "S3.truth.npz", "S4.csv", "S4.json", "S4.truth.npz"]
    meta = json.loads((synthetic_dir / "S4.json").read_text())
    assert meta["emg_rate_hz"] == 1925.93 and meta["condition"] == "parkinson"


def test_info_reports_rates_duration_and_frequencies(synthetic_dir, capsys):
    assert main(["data", "info", str(synthetic_dir / "S3.csv"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["duration_s"] == pytest.approx(12.0, abs=1e-3)
    assert summary["imu"]["measured_rate_hz"] == pytest.approx(148.148, rel=1e-3)
    for channel in ("emg_flexor", "emg_extensor", "angle_fe", "angle_rud"):
        assert summary["channels"][channel]["dominant_frequency_hz"] == pytest.approx(5.7, abs=0.15)
    assert summary["truth"]["tremor_frequency_hz"] == 5.7
    assert main(["data", "info", str(synthetic_dir / "S3.csv")]) == 0
    text = capsys.readouterr().out
    assert "1925.93 Hz declared" in text and "angle_fe" in text and "ground truth" in text


def test_spectrogram_png(synthetic_dir, tmp_path, capsys):
    out = tmp_path / "fig" / "S4.png"
    assert main(["data", "spectrogram", str(synthetic_dir / "S4.csv"), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000
    assert f"wrote {out}" in capsys.readouterr().out


def test_mat_output_loads_back(tmp_path, capsys):
    assert main(["data", "synth", "--out", str(tmp_path), "--subjects", "S5", "--duration", "4",
                 "--format", "mat", "--quiet"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["S5.json", "S5.mat", "S5.truth.npz"]
    capsys.readouterr()
    assert main(["data", "info", str(tmp_path / "S5.mat"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["emg"]["samples"] == int(4 * 1925.93) + 1
    assert summary["channels"]["angle_fe"]["dominant_frequency_hz"] == pytest.approx(5.2, abs=0.3)


def test_errors_name_the_file_and_exit_2(tmp_path, capsys):
    assert main(["data", "info", str(tmp_path / "missing.csv")]) == 2
    assert "no such record" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("time,emg_flexor\n0,1\n")
    assert main(["data", "spectrogram", str(bad)]) == 2
    assert "bad.csv: the sidecar bad.json" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["data", "synth", "--subjects", "S9", "--duration", "-1"])


def test_own_subjects_from_a_json_file(tmp_path):
    config = tmp_path / "subjects.json"
    config.write_text(json.dumps([{"subject": "S1", "duration_s": 3.0, "fe_amplitude_deg": 4.0},
                                  {"subject": "E7", "condition": "essential", "tremor_frequency_hz": 8.5,
                                   "duration_s": 3.0}]))
    assert main(["data", "synth", "--config", str(config), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    from tremor_data.synthetic import load_truth

    e7 = load_truth(tmp_path / "out" / "E7.csv")
    assert e7.settings.tremor_frequency_hz == 8.5 and e7.settings.condition == "essential"
    assert load_truth(tmp_path / "out" / "S1.truth.npz").settings.seed == 1   # started from S1


def test_bad_subject_file_lists_every_problem(tmp_path, capsys):
    config = tmp_path / "subjects.json"
    config.write_text(json.dumps([{"subject": "X", "amplitude": 3, "tremor_frequency_hz": 9.0}]))
    assert main(["data", "synth", "--config", str(config), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"subject 1 of {config}" in err and "unknown option 'amplitude'" in err
    config.write_text(json.dumps([{"subject": "X", "tremor_frequency_hz": 9.0}]))
    assert main(["data", "synth", "--config", str(config), "--out", str(tmp_path)]) == 2
    assert "tremor_frequency_hz must be in [3, 6] Hz (parkinson), got 9.0" in capsys.readouterr().err
