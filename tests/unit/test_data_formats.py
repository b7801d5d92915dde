"""Record formats: the plain CSV + JSON sidecar, the dataset's MATLAB layout, and bad input."""
import json
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tremor_data.formats import (DELSYS_UNITS, PINHEIRO_COLUMNS, load_record, write_record_csv,
                                 write_record_mat)
from tremor_data.record import (PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ, RecordError,
                                TremorRecord)

DURATION_S = 3.0
ROWS_PER_IMU_SAMPLE = 13  # 1925.93 Hz / 148.148 Hz


def small_record(tmp_path) -> TremorRecord:
    rng = np.random.default_rng(7)
    t = np.arange(int(DURATION_S * PINHEIRO_EMG_RATE_HZ)) / PINHEIRO_EMG_RATE_HZ
    t_imu = t[::ROWS_PER_IMU_SAMPLE]
    phase = 2 * np.pi * 5.0 * t_imu
    return TremorRecord(
        source=tmp_path / "P1.csv", subject="P1", condition="essential",
        emg_rate_hz=PINHEIRO_EMG_RATE_HZ, imu_rate_hz=PINHEIRO_IMU_RATE_HZ, t_emg=t,
        emg_flexor=1e-4 * rng.standard_normal(t.size), emg_extensor=5e-5 * rng.standard_normal(t.size),
        t_imu=t_imu, gyro=np.column_stack([0.1 * np.sin(phase), np.cos(phase), -0.3 * np.cos(phase)]),
        acc=np.column_stack([np.zeros_like(phase), 0.2 * np.sin(phase), np.full_like(phase, -9.81)]),
        imu_axes={"fe": "+y", "rud": "-z"}, notes="unit test")


@pytest.fixture
def record(tmp_path):
    return small_record(tmp_path)


def assert_same_record(loaded, original):
    assert (loaded.subject, loaded.condition, loaded.imu_axes) == (original.subject, original.condition,
                                                                   original.imu_axes)
    for name in ("t_emg", "emg_flexor", "emg_extensor", "t_imu", "gyro", "acc"):
        assert_allclose(getattr(loaded, name), getattr(original, name), rtol=1e-8, atol=1e-15, err_msg=name)


def test_csv_round_trip_in_the_dataset_layout(tmp_path, record):
    path = write_record_csv(record, tmp_path / "P1.csv")
    loaded = load_record(path)
    assert_same_record(loaded, record)
    assert_allclose(loaded.gyro_fe, record.gyro[:, 1])
    assert_allclose(loaded.gyro_rud, -record.gyro[:, 2])
    # the layout: one row per sEMG sample, IMU values on every 13th row and NaN between
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    header = path.read_text().splitlines()[0].split(",")
    gyro_y = data[:, header.index("gyro_y")]
    assert np.all(np.isfinite(gyro_y[::ROWS_PER_IMU_SAMPLE]))
    assert np.isnan(np.delete(gyro_y, np.s_[::ROWS_PER_IMU_SAMPLE])).all()
    assert json.loads(path.with_suffix(".json").read_text())["samples"] == data.shape[0]


def test_csv_with_own_column_names_units_and_empty_fields(tmp_path, record):
    """A lab's export: renamed columns, mV and deg/s, NaN as empty fields, no accelerometer."""
    rows = ["t,FCU,ECRL,gx,gy,gz"]
    imu_rows = set(range(0, record.t_emg.size, ROWS_PER_IMU_SAMPLE))
    k = 0
    for i, t in enumerate(record.t_emg):
        imu = ["", "", ""]
        if i in imu_rows:
            imu = [repr(math.degrees(float(v))) for v in record.gyro[k]]
            k += 1
        rows.append(",".join([repr(float(t)), repr(float(record.emg_flexor[i]) * 1e3),
                             repr(float(record.emg_extensor[i]) * 1e3), *imu]))
    path = tmp_path / "lab.csv"
    path.write_text("\n".join(rows) + "\n")
    path.with_suffix(".json").write_text(json.dumps({
        "emg_rate_hz": PINHEIRO_EMG_RATE_HZ, "imu_rate_hz": PINHEIRO_IMU_RATE_HZ, "condition": "essential",
        "columns": {"time": "t", "emg_flexor": "FCU", "emg_extensor": "ECRL",
                    "gyro_x": "gx", "gyro_y": "gy", "gyro_z": "gz"},
        "units": {"emg": "mV", "gyro": "deg/s"}, "imu_axes": {"fe": "+y", "rud": "-z"}}))
    loaded = load_record(path)
    assert loaded.subject == "lab" and loaded.acc is None
    assert_allclose(loaded.emg_flexor, record.emg_flexor, rtol=1e-12)
    assert_allclose(loaded.gyro, record.gyro, rtol=1e-12, atol=1e-15)


def test_mat_round_trip_in_the_dataset_columns_and_delsys_units(tmp_path, record):
    from scipy.io import loadmat

    path = write_record_mat(record, tmp_path / "P1.mat")
    matrix = loadmat(path)["data"]
    assert matrix.shape == (record.t_emg.size, 30)
    gyro_y = matrix[:, PINHEIRO_COLUMNS["gyro_y"] - 1]
    assert_allclose(gyro_y[::ROWS_PER_IMU_SAMPLE], np.degrees(record.gyro[:, 1]))   # deg/s on disk
    assert_allclose(matrix[::ROWS_PER_IMU_SAMPLE, PINHEIRO_COLUMNS["acc_z"] - 1], -9.81 / 9.80665)  # g
    assert_same_record(load_record(path), record)
    # without a sidecar: the dataset's defaults (rates, Delsys units, FE = +y, RUD = +z)
    path.with_suffix(".json").unlink()
    bare = load_record(path)
    assert (bare.emg_rate_hz, bare.imu_rate_hz, bare.imu_axes) == (PINHEIRO_EMG_RATE_HZ, PINHEIRO_IMU_RATE_HZ,
                                                                   {"fe": "+y", "rud": "+z"})
    assert_allclose(bare.gyro, record.gyro, rtol=1e-12)
    assert DELSYS_UNITS["gyro"] == "deg/s"


# --- bad input: each error names the file, the channel and the problem -------------------

def written(tmp_path, record):
    path = write_record_csv(record, tmp_path / "P1.csv")
    return path, path.read_text()


def test_truncated_csv_in_the_middle_of_a_row(tmp_path, record):
    path, text = written(tmp_path, record)
    path.write_text(text[: len(text) // 2 + 7])
    with pytest.raises(RecordError, match=r"P1\.csv: truncated: the last line has \d field\(s\), the header has 9"):
        load_record(path)


def test_truncated_csv_at_a_row_boundary(tmp_path, record):
    path, text = written(tmp_path, record)
    lines = text.splitlines(keepends=True)
    path.write_text("".join(lines[: len(lines) - 500]))
    with pytest.raises(RecordError, match=rf"P1\.csv: truncated: {len(lines) - 501} data rows, the sidecar "
                                          rf"declares {len(lines) - 1}"):
        load_record(path)


def test_truncated_mat_file(tmp_path, record):
    path = write_record_mat(record, tmp_path / "P1.mat")
    path.write_bytes(path.read_bytes()[:3000])
    with pytest.raises(RecordError, match=r"P1\.mat: cannot be read as a MATLAB v5/v7 file \(truncated"):
        load_record(path)


def test_missing_channel_in_the_csv(tmp_path, record):
    path, text = written(tmp_path, record)
    path.write_text(text.replace("emg_extensor", "emg_ext", 1))
    with pytest.raises(RecordError, match=r"P1\.csv, channel 'emg_extensor': missing: no column named "
                                          r"'emg_extensor'"):
        load_record(path)


def test_missing_channel_in_the_mat_matrix(tmp_path, record):
    from scipy.io import savemat

    path = tmp_path / "short.mat"
    savemat(path, {"data": np.zeros((100, 12))})
    with pytest.raises(RecordError, match=r"short\.mat, channel 'acc_x': missing: column 20 needed, the "
                                          r"matrix 'data' has 12 columns"):
        load_record(path)


def test_non_monotonic_time(tmp_path, record):
    record.t_emg = record.t_emg.copy()
    record.t_emg[1000] = record.t_emg[998]
    path = write_record_mat(record, tmp_path / "P1.mat")
    with pytest.raises(RecordError, match=r"P1\.mat, channel 'time': time is not strictly increasing: "
                                          r"sample 1000 is at"):
        load_record(path)


@pytest.mark.parametrize("key, value, channel", [("emg_rate_hz", 2000.0, "time"),
                                                  ("imu_rate_hz", 100.0, "imu time")])
def test_rate_that_disagrees_with_the_timestamps(tmp_path, record, key, value, channel):
    path, _ = written(tmp_path, record)
    sidecar = path.with_suffix(".json")
    meta = json.loads(sidecar.read_text())
    meta[key] = value
    sidecar.write_text(json.dumps(meta))
    with pytest.raises(RecordError, match=rf"P1\.csv, channel '{channel}': declared rate {value:g} Hz "
                                          r"disagrees with the timestamps, which give 1\d+\.?\d* Hz"):
        load_record(path)


def test_imu_channels_must_share_their_rows(tmp_path, record):
    path, text = written(tmp_path, record)
    lines = text.splitlines()
    fields = lines[2].split(",")   # a row between IMU samples
    fields[-1] = "0.5"
    lines[2] = ",".join(fields)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordError, match=r"channel 'gyro_z': its samples are not on the rows of gyro_y"):
        load_record(path)


def test_nan_in_an_emg_channel(tmp_path, record):
    record.emg_flexor[50] = np.nan
    path = write_record_mat(record, tmp_path / "P1.mat")
    with pytest.raises(RecordError, match=r"channel 'emg_flexor': 1 sample\(s\) are NaN or infinite, the "
                                          r"first at sample 50"):
        load_record(path)


def test_sidecar_problems_are_all_reported_and_unknown_keys_rejected(tmp_path, record):
    path, _ = written(tmp_path, record)
    path.with_suffix(".json").write_text(json.dumps({
        "emg_rate_hz": -5, "imu_rate_hz": 148.148, "sample_rate": 10, "units": {"emg": "volt"},
        "imu_axes": {"fe": "y"}}))
    with pytest.raises(RecordError) as info:
        load_record(path)
    message = str(info.value)
    assert "P1.json" in message and "unknown key(s) 'sample_rate'" in message
    assert "emg_rate_hz must be in (0, 1e+06] Hz, got -5" in message
    assert "units.emg must be one of 'V', 'mV', 'uV', got 'volt'" in message
    assert "imu_axes.fe: an axis must be written as +x" in message


def test_missing_sidecar_and_unknown_format(tmp_path, record):
    path, _ = written(tmp_path, record)
    path.with_suffix(".json").unlink()
    with pytest.raises(RecordError, match=r"P1\.csv: the sidecar P1\.json \(rates, channel names, units\) is missing"):
        load_record(path)
    other = tmp_path / "P1.parquet"
    other.write_bytes(b"PAR1")
    with pytest.raises(RecordError, match=r"unknown record format '\.parquet'"):
        load_record(other)
    with pytest.raises(FileNotFoundError, match="no such record"):
        load_record(tmp_path / "nothing.csv")


def test_mat_files_that_need_matlab_say_how_to_export(tmp_path):
    from scipy.io import savemat

    v73 = tmp_path / "v73.mat"
    v73.write_bytes(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema"
                    + bytes(200))
    with pytest.raises(RecordError, match=r"v73\.mat: is a MATLAB v7\.3 \(HDF5\) file.*table2array"):
        load_record(v73)
    cells = tmp_path / "cells.mat"
    savemat(cells, {"T": np.array([["a", "b"]], dtype=object)})
    with pytest.raises(RecordError, match=r"cells\.mat: holds MATLAB objects \(T\).*save\('S1\.mat', 'M', '-v7'\)"):
        load_record(cells)
    several = tmp_path / "several.mat"
    savemat(several, {"A": np.zeros((10, 30)), "B": np.zeros((10, 30))})
    with pytest.raises(RecordError, match=r"several numeric matrices \(A, B\); name one"):
        load_record(several)


def test_partial_accelerometer_is_a_missing_channel(tmp_path, record):
    path, _ = written(tmp_path, record)
    sidecar = path.with_suffix(".json")
    meta = json.loads(sidecar.read_text())
    del meta["columns"]["acc_z"]
    sidecar.write_text(json.dumps(meta))
    text = path.read_text()
    path.write_text(text.replace("acc_z", "temperature", 1))
    with pytest.raises(RecordError, match=r"channel 'acc_z': missing: the acc needs all three axes"):
        load_record(path)
