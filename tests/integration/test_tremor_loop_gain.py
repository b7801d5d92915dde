"""``tools/tremor_loop_gain.py`` on the measured posture scenario's cores: the heavy hand's
loop through the forecast, broken at the predictor's input, has a gain above 1 where its
phase crosses zero with BMFLC (the runaway it closes, measured at 10.0-10.7 Hz in the loop)
and stays well below 1 with the hold (stable), and on the matched hand the estimate takes
much less of the command than on the heavy one (measured over 8.5-12.5 Hz with BMFLC,
whose forecast the MPC answers most: 0.12-0.17 against 0.29-0.35)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "tremor_loop_gain.py"


def identify(**kwargs):
    spec = importlib.util.spec_from_file_location("tremor_loop_gain", TOOL)
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    cores = tool.build_cores("measured_posture_tremor_mpc_bmflc", kwargs["hand"], "mannequin", kwargs["backend"])
    return tool.FREQUENCIES, tool.identify(cores, seconds=7.0, amplitude=0.03)


@pytest.mark.slow
def test_the_heavy_hands_loop_through_bmflc_crosses_zero_phase_above_one_and_the_holds_does_not():
    frequencies, bmflc = identify(hand="p95_male", backend="bmflc")
    band = (frequencies > 9.0) & (frequencies < 12.0)
    phase = np.degrees(np.angle(bmflc["L"][band]))
    assert phase.max() > 0.0 > phase.min()                     # the phase crosses zero there
    assert (np.abs(bmflc["L"][band]) > 1.0).all()
    _, hold = identify(hand="p95_male", backend="hold")
    assert np.abs(hold["L"]).max() < 0.6
    _, matched = identify(hand="mannequin", backend="bmflc")
    answered = (frequencies > 8.0) & (frequencies < 13.0)
    assert np.abs(matched["T"][answered]).max() < 0.75 * np.abs(bmflc["T"][answered]).min()
