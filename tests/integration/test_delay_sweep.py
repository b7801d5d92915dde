"""The delay sweep, shortened: hold degrades with the delay, the figure is written."""
from tremorsim.studies import SWEEP_BACKENDS, delay_sweep


def test_delay_sweep_writes_the_figure_and_hold_degrades_with_the_delay(tmp_path):
    sweep = delay_sweep(tmp_path, delays=(0.005, 0.04), overrides={"stop_time": 3.0}, progress=False,
                        log=lambda *_: None)
    assert set(sweep.ratios) == set(SWEEP_BACKENDS)
    assert sweep.figure.stat().st_size > 10_000
    hold_5ms, hold_40ms = sweep.ratios["hold"]
    assert hold_40ms[1] > 2 * hold_5ms[1]            # the held sample ages with the delay
    assert sweep.references["oracle (upper bound)"][1] < hold_5ms[1]
    assert "MPC + bmflc" in sweep.table
