"""The main job end to end, shortened: FMUs, a synthetic subject, four runs, the report."""
from tremorsim.demo import DEMO_RUNS, run_demo


def test_demo_writes_the_report_and_the_table(tmp_path):
    result = run_demo(tmp_path, stop_time=2.0, progress=False, log=lambda *_: None)
    text = result.report.read_text()
    for label, _ in DEMO_RUNS:
        assert f"**{label}**" in text and label in result.table
    for figure in ("angles", "errors", "torques", "spectra", "step_times"):
        assert (tmp_path / f"{figure}.png").stat().st_size > 10_000
    assert "ratio vs gravity FF" in result.table
