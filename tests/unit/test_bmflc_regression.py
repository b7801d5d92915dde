"""Regression: R^2 per horizon step of BMFLC on the synthetic Parkinsonian tremor (seed 0,
10 s), thesis defaults and tuned settings, against values stored when the predictor was
written (``tremorsim predict-eval`` gives the same numbers on 30 s)."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from predictor_fmu.bmflc import BmflcSettings
from predictor_fmu.evaluation import evaluate, signal_record
from predictor_fmu.predictor import PredictorSettings

pytestmark = pytest.mark.regression

R2_TOLERANCE = 5e-4  # the stored values are rounded to 1e-4; the computation is deterministic

STORED_R2 = {  # rows k = 1..20 (t + 5 ms .. t + 100 ms); columns RUD, FE
    "thesis": (BmflcSettings(), np.array([
        [0.5961, 0.5587, 0.5181, 0.4760, 0.4344, 0.3953, 0.3603, 0.3309, 0.3079, 0.2916,
         0.2816, 0.2770, 0.2763, 0.2777, 0.2793, 0.2791, 0.2755, 0.2672, 0.2535, 0.2341],
        [0.5937, 0.5559, 0.5148, 0.4723, 0.4306, 0.3917, 0.3575, 0.3293, 0.3079, 0.2935,
         0.2855, 0.2827, 0.2833, 0.2854, 0.2868, 0.2856, 0.2800, 0.2691, 0.2524, 0.2300]]).T),
    "tuned": (BmflcSettings(window=400, stride=2, reg=0.01), np.array([
        [0.9999, 0.9998, 0.9996, 0.9993, 0.9989, 0.9983, 0.9975, 0.9966, 0.9954, 0.9941,
         0.9927, 0.9913, 0.9899, 0.9887, 0.9876, 0.9869, 0.9865, 0.9863, 0.9863, 0.9862],
        [0.9999, 0.9998, 0.9997, 0.9994, 0.9990, 0.9984, 0.9977, 0.9968, 0.9957, 0.9945,
         0.9932, 0.9919, 0.9906, 0.9895, 0.9886, 0.9880, 0.9876, 0.9875, 0.9874, 0.9873]]).T),
}


@pytest.mark.parametrize("label", list(STORED_R2))
def test_r2_per_horizon_step_matches_the_stored_reference(label):
    settings, stored = STORED_R2[label]
    scores = evaluate(signal_record("parkinsonian", duration=10.0), PredictorSettings(tremor_delay=0.0), settings)
    assert_allclose(scores.r2, stored, atol=R2_TOLERANCE)
