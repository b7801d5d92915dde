"""The main job end to end, shortened (one tremor, 3 s runs): FMUs, a synthetic subject, the
seven runs, the report in Markdown and in HTML, the HTML opened in a real browser."""
import math
import re

import pytest

from tremorsim.demo import DEMO_RUNS, MARKER, DemoSettings, Spread, prepare_folder, ratio_spread, run_demo
from tremorsim.metrics import COLUMNS


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return run_demo(DemoSettings(out, tremors=("S1",), stop_time=3.0), progress=False, log=lambda *_: None)


def test_demo_writes_the_report_and_the_table(demo):
    text = demo.report.read_text()
    for heading in ("What was run", "The tremors", "The predictors", "Suppression over the tremors: mean and spread",
                    "Metrics per tremor", "Columns"):
        assert f"## {heading}" in text
    assert set(demo.run_dirs["S1"]) == {label for label, _ in DEMO_RUNS}
    for figure in ("suppression", "angle_grid", "counter_torque", "spectra", "step_times"):
        assert f"({figure}.png)" in text and (demo.report.parent / f"{figure}.png").stat().st_size > 10_000
    assert "MPC + BMFLC" in demo.table


def test_the_report_says_what_was_run_and_defines_every_column(demo):
    text = demo.report.read_text()
    assert "3 s each" in text and "sensor delay of the observed tremor 5 ms" in text
    assert "| `tremor.mode` | replay |" in text and "| `tremor.record_file` | S1.csv |" in text
    assert "other recordings of this subject (seed + 1000) are in its training set" in text  # S1 and the network
    header = next(line for line in text.splitlines() if line.startswith("| run | track RMS"))
    for column in (c.strip() for c in header.strip("|").split("|")):
        assert f"**{column}**" in text, f"column {column!r} is not defined"
    assert len([c for c in COLUMNS if "{label}" not in c]) + 2 == header.count("|") - 1


def test_an_axis_without_tremor_gets_no_ratio(demo):
    assert "**RUD carries no tremor**" in demo.report.read_text()
    for label, _ in DEMO_RUNS:
        m = demo.metrics["S1"][label]
        assert m.tremor_axes == (False, True)
        assert math.isnan(m.suppression_vs["gravity FF"][0]) and m.suppression_vs["gravity FF"][1] > 0
    assert demo.spread["mpc"]["RUD"].n == 0 and demo.spread["mpc"]["FE"].n == 1


def test_the_html_page_holds_the_same_content_and_needs_no_other_file(demo):
    md, page = demo.report.read_text(), demo.html.read_text()
    assert re.findall(r'src="(?!data:image/png;base64,)', page) == []   # every figure inside the page
    assert "<script" not in page
    headings = re.findall(r"^#{1,3} (.+)$", md, re.M)
    assert re.findall(r"<h[123]>(.+?)</h[123]>", page) == headings
    assert page.count("<figure") == md.count("![")
    assert page.count("<table>") == len(re.findall(r"^\|(---\|)+$", md, re.M))


def test_the_html_page_renders_in_a_real_browser(demo):
    from tremorsim.browser import BrowserMissing, find_browser, probe

    try:
        find_browser()
    except BrowserMissing as exc:
        pytest.skip(str(exc))
    seen = probe(demo.html)
    md = demo.report.read_text()
    assert len(seen["images"]) == md.count("![")
    for image in seen["images"]:   # every embedded PNG decoded, at its own size
        assert image["complete"] and image["width"] >= 600 and image["height"] >= 200, image
    assert seen["tables"] == len(re.findall(r"^\|(---\|)+$", md, re.M))
    assert seen["headings"][1:] == re.findall(r"^## (.+)$", md, re.M)
    assert set(seen["figures"]) == {f"fig-{name}" for name in
                                    ("suppression", "angle_grid", "counter_torque", "spectra", "step_times")}


def test_a_rerun_into_the_folder_keeps_nothing_stale(tmp_path):
    prepare_folder(tmp_path / "demo")
    for stale in ("report.html", "S9/gravity_ff/results.csv", "data/S1.csv"):
        (tmp_path / "demo" / stale).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "demo" / stale).write_text("old")
    assert DemoSettings(tmp_path / "demo").problems() == []   # the demo's own folder may be reused
    prepare_folder(tmp_path / "demo")
    assert [p.name for p in (tmp_path / "demo").iterdir()] == [MARKER]


def test_mean_and_spread_leave_out_the_tremors_without_that_axis():
    class Row:
        def __init__(self, rud, fe):
            self.suppression_vs = {"gravity FF": (rud, fe)}

    metrics = {"S1": {"mpc": Row(math.nan, 0.1)}, "S2": {"mpc": Row(math.nan, 0.2)},
               "harmonic": {"mpc": Row(0.5, 0.3)}}
    spread = ratio_spread(metrics)["mpc"]
    assert spread["FE"].n == 3 and math.isclose(spread["FE"].mean, 0.2) and math.isclose(spread["FE"].sd, 0.1)
    assert spread["RUD"].values == {"harmonic": 0.5} and spread["RUD"].text() == "0.500 (harmonic only)"
    assert Spread({}).text() == "-"


def test_the_predictor_table_is_the_band_rms_of_each_run(demo):
    from tremorsim.demo_report import gap_closed

    table = (demo.report.parent / "predictors.md").read_text()
    assert table.strip() == demo.predictors.strip() and "## The predictors in the loop, per tremor" in \
        demo.report.read_text()
    rows = [line.strip("|").split("|") for line in table.splitlines()[2:]]
    assert [(r[0].strip(), r[1].strip(), r[2].strip()) for r in rows] == [("S1", "ideal", "FE")]  # RUD not driven
    band = {label: math.degrees(demo.metrics["S1"][label].tremor_band_rms[1])
            for label in ("mpc", "mpc_hold", "mpc_bmflc", "mpc_network", "mpc_oracle")}
    assert [float(c) for c in rows[0][3:8]] == pytest.approx(list(band.values()), abs=1e-4)
    share = gap_closed(band["mpc_hold"], band["mpc_network"], band["mpc_oracle"])
    assert rows[0][9].strip() == f"{100 * share:.0f} %"


def test_the_gap_closed_is_one_at_the_oracle_zero_at_hold():
    from tremorsim.demo_report import gap_closed

    assert gap_closed(2.0, 1.0, 1.0) == 1.0 and gap_closed(2.0, 2.0, 1.0) == 0.0
    assert gap_closed(2.0, 1.5, 1.0) == 0.5 and gap_closed(2.0, 3.0, 1.0) == -1.0
    assert math.isnan(gap_closed(1.0, 0.5, 1.0))
