"""Unit tests of the tracking references and their preview (no FMI)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_sources.csv_table import TableFileError
from tremor_sources.harmonics import quasi_periodic_reference
from tremor_sources.reference import PREVIEW_STEPS, ReferenceSettings, ReferenceTrajectoryCore

H = 0.005


def test_quasi_periodic_preview_is_the_authors_reference_at_t_plus_k_h():
    reference = ReferenceTrajectoryCore(ReferenceSettings(seed=7))
    signal = quasi_periodic_reference(seed=7)
    angles, rates = reference.make_step(2.5)
    times = 2.5 + H * np.arange(PREVIEW_STEPS + 1)
    assert_allclose(angles, signal.value(times), atol=0)
    assert_allclose(rates, signal.rate(times), atol=0)
    assert angles.shape == (21, 2)


def test_the_reference_keeps_inside_the_range_of_motion_it_is_given():
    tight = ReferenceTrajectoryCore(ReferenceSettings(seed=7, q_fe_min=-0.3, q_fe_max=0.3))
    angles = np.vstack([tight.make_step(t)[0] for t in np.arange(0.0, 45.0, 0.05)])
    assert -0.3 < angles[:, 1].min() and angles[:, 1].max() < 0.3
    problems = ReferenceSettings(q_rud_max=-0.1).validate()
    assert any(p.startswith("q_rud_max") for p in problems)


def test_constant_posture():
    # any seed is accepted: the master hands the scenario's seed to every FMU that has one
    angles, rates = ReferenceTrajectoryCore(ReferenceSettings(mode="constant", constant_fe=-0.3, seed=9)).make_step(4.0)
    assert_allclose(angles, np.tile([0.0, -0.3], (21, 1)), atol=0)
    assert_allclose(rates, 0.0, atol=0)


def write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    return path


def test_file_replay_interpolates_and_differentiates(tmp_path):
    t = np.arange(0.0, 2.0, 0.01)
    rows = np.column_stack([t, 0.1 * t, np.sin(t)])
    path = write_csv(tmp_path / "ref.csv", ["time_s", "q_rud_rad", "q_fe_rad"], rows)
    reference = ReferenceTrajectoryCore(ReferenceSettings(mode="file", file=str(path)))
    angles, rates = reference.make_step(0.5)
    times = 0.5 + H * np.arange(21)
    assert_allclose(angles[:, 0], 0.1 * times, atol=1e-12)
    assert_allclose(angles[:, 1], np.sin(times), atol=2e-5)
    assert_allclose(rates[:, 0], 0.1, atol=1e-9)
    assert_allclose(rates[:, 1], np.cos(times), atol=1e-3)
    end_angles, end_rates = reference.make_step(5.0)  # after the file: last posture, at rest
    assert_allclose(end_angles, np.tile(rows[-1, 1:], (21, 1)), atol=0)
    assert_allclose(end_rates, 0.0, atol=0)


def test_file_rates_are_used_when_given(tmp_path):
    t = np.arange(0.0, 1.0, 0.01)
    rows = np.column_stack([t, 0 * t, 0 * t, 0 * t + 0.3, 0 * t - 0.2])
    path = write_csv(tmp_path / "ref.csv", ["time_s", "q_rud_rad", "q_fe_rad", "dq_rud_rad_s", "dq_fe_rad_s"], rows)
    _, rates = ReferenceTrajectoryCore(ReferenceSettings(mode="file", file=str(path))).make_step(0.2)
    assert_allclose(rates, np.tile([0.3, -0.2], (21, 1)), atol=1e-12)


@pytest.mark.parametrize("header,rows,message", [
    (["time_s", "q_rud_rad"], [[0, 0], [1, 0]], "missing column 'q_fe_rad'"),
    (["time_s", "q_rud_rad", "q_fe_rad"], [[0, 0, 0], [1, "nan", 0], [2, 0, 0]],
     "column 'q_rud_rad' has 1 missing or non-finite value(s) (NaN gaps), first at data row 2"),
    (["time_s", "q_rud_rad", "q_fe_rad"], [[0, 0, 0], [0, 0, 0]], "column 'time_s' must increase"),
    (["time_s", "q_rud_rad", "q_fe_rad", "dq_rud_rad_s"], [[0, 0, 0, 0], [1, 0, 0, 0]],
     "missing column 'dq_fe_rad_s'"),
])
def test_bad_files_name_the_file_and_column(tmp_path, header, rows, message):
    path = write_csv(tmp_path / "bad.csv", header, rows)
    with pytest.raises(TableFileError) as info:
        ReferenceTrajectoryCore(ReferenceSettings(mode="file", file=str(path)))
    assert str(path) in str(info.value) and message in str(info.value)


@pytest.mark.parametrize("settings,message", [
    (ReferenceSettings(mode="constant", amplitude=0.3),
     "amplitude is set to 0.3 but is not used: mode 'constant' uses only constant_fe, constant_rud; "
     "leave it at 0.2"),
    (ReferenceSettings(seed=-2), "seed must be an integer in [0, 2147483647], got -2"),
    (ReferenceSettings(mode="file"), "file must name a CSV file in mode 'file', got ''"),
    (ReferenceSettings(mode="sine"), "mode must be one of 'quasi_periodic', 'constant', 'file', got 'sine'"),
    (ReferenceSettings(amplitude=2.0), "amplitude must be in [0, 1] rad, got 2.0"),
])
def test_bad_settings_name_the_field(settings, message):
    assert message in settings.validate()
    with pytest.raises(SettingsError):
        ReferenceTrajectoryCore(settings)
