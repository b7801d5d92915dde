"""Closed loop of the controller core with the Exudyn plant core in a plain Python loop
(5 ms steps, the authors' quasi-periodic reference, thesis weights, no tremor): the
thesis's tracking bound (0.05 rad) tightened to 5 mrad RMS, the torque limits, and a recorded reference run.

The loop itself and the recorded reference run (a snapshot of our own output, so those
tests carry the ``regression`` marker) are in ``tests/data/controller/record_qp_instances.py``;
record the run again with ``python -m tests.data.controller.record_qp_instances``.
"""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from controller_fmu import QpStatus
from tests.data.controller.record_qp_instances import CLOSED_LOOP_OUT as REFERENCE_RUN
from tests.data.controller.record_qp_instances import run_closed_loop
TRACKING_RMS_BOUND = 0.005        # rad per axis after the first second
TRACKING_MAX_BOUND = 0.05         # rad (the thesis's bound)
CLOSED_LOOP_ANGLE_TOLERANCE = 1e-7    # rad, against the recorded run
CLOSED_LOOP_TORQUE_TOLERANCE = 1e-5   # N*m, against the recorded run


def tracking_metrics(times, states, refs):
    error = (states - refs)[times > 1.0, :2]
    return np.sqrt(np.mean(error ** 2, axis=0)), np.abs(error).max(axis=0)


@pytest.fixture(scope="module")
def piqp_run():
    return run_closed_loop(solver="piqp")


def test_tracking_meets_the_thesis_bounds(piqp_run):
    times, states, refs, commands, statuses, settings = piqp_run
    rms, worst = tracking_metrics(times, states, refs)
    assert np.all(rms <= TRACKING_RMS_BOUND), rms
    assert np.all(worst <= TRACKING_MAX_BOUND), worst
    assert np.all(statuses == QpStatus.SOLVED)


def test_no_command_outside_the_torque_limits(piqp_run):
    *_, commands, _, settings = piqp_run
    lower, upper = settings.torque_bounds
    outside = np.sum(np.any((commands < lower) | (commands > upper), axis=1))
    assert outside == 0


@pytest.mark.regression
def test_closed_loop_reproduces_the_recorded_run(piqp_run):
    _, states, _, commands, _, _ = piqp_run
    recorded = np.load(REFERENCE_RUN)
    assert_allclose(states[:, :2], recorded["angles"], rtol=0, atol=CLOSED_LOOP_ANGLE_TOLERANCE)
    assert_allclose(commands, recorded["commands"], rtol=0, atol=CLOSED_LOOP_TORQUE_TOLERANCE)


@pytest.fixture(scope="module")
def daqp_run():
    return run_closed_loop(solver="daqp")


def test_daqp_path_tracks_as_well_over_the_whole_run(daqp_run):
    """20 s on the condensed DAQP path: the tracking bounds, no fallback, no command outside
    the limits."""
    times, states, refs, commands, statuses, settings = daqp_run
    rms, worst = tracking_metrics(times, states, refs)
    assert np.all(rms <= TRACKING_RMS_BOUND) and np.all(worst <= TRACKING_MAX_BOUND), (rms, worst)
    assert np.all(statuses == QpStatus.SOLVED)
    lower, upper = settings.torque_bounds
    assert not np.any((commands < lower) | (commands > upper))


@pytest.mark.regression
def test_daqp_path_reproduces_the_recorded_piqp_run(daqp_run):
    """Up to the QP accuracy (measured: 1.1e-7 rad and 1.3e-5 N*m, PIQP's ~4e-6 N*m per step
    carried through the loop)."""
    _, states, _, commands, _, _ = daqp_run
    recorded = np.load(REFERENCE_RUN)
    assert_allclose(states[:, :2], recorded["angles"], rtol=0, atol=10 * CLOSED_LOOP_ANGLE_TOLERANCE)
    assert_allclose(commands, recorded["commands"], rtol=0, atol=10 * CLOSED_LOOP_TORQUE_TOLERANCE)


@pytest.mark.parametrize("options", [{"discretisation": "zoh"}, {"solver": "cvxpy"},
                                     {"solver": "daqp", "discretisation": "zoh"}])
def test_other_paths_track_as_well(options):
    times, states, refs, *_ = run_closed_loop(seconds=3.0, **options)
    rms, worst = tracking_metrics(times, states, refs)
    assert np.all(rms <= TRACKING_RMS_BOUND) and np.all(worst <= TRACKING_MAX_BOUND), (rms, worst)


def test_the_reference_stays_in_the_range_of_motion_and_reaches_its_bound(piqp_run):
    """The free draw of seed 1 reaches 0.457 rad radial deviation, beyond the 0.44 rad bound
    (it then left a 0.017 rad error the plan could not remove); the generator scales that
    axis to peak 0.01 rad inside it, and the loop tracks the peak like the rest."""
    from tremor_sources.harmonics import RANGE_MARGIN

    times, states, refs, _, _, settings = piqp_run
    peak = int(np.argmax(refs[:, 0]))
    assert refs[peak, 0] == pytest.approx(settings.q_rud_max - RANGE_MARGIN, abs=1e-5)
    assert abs(states[peak, 0] - refs[peak, 0]) <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("plant_preset", ["p5_female", "p95_male"])
def test_nominal_mannequin_model_tracks_other_hands(plant_preset):
    """Model mismatch as in thesis 3.4: the controller keeps the mannequin (58 % and 163 %
    of its mass in the plant), with the input-rate weight of the test below: without it the
    lighter hand's command chatters at the Nyquist rate, and on the split wrist the loop
    diverges at t = 19.4 s (measured: RUD 0.075, FE 0.88 rad worst error). Measured over 20 s
    with R_d = 0.1: RMS 2.3e-3 / 5.3e-3 and 1.5e-3 / 9.8e-3 rad (RUD / FE), worst 0.029 and
    0.016 rad; only the thesis's 0.05 rad maximum is asserted."""
    times, states, refs, *_ = run_closed_loop(plant_preset=plant_preset, nominal_preset="mannequin",
                                              rate_weight_rud=0.1, rate_weight_fe=0.1)
    _, worst = tracking_metrics(times, states, refs)
    assert np.all(worst <= TRACKING_MAX_BOUND), worst


def test_an_input_rate_weight_stops_the_chatter_on_a_lighter_hand():
    """The p5_female hand (58 % of the mannequin's mass) under an MPC with the mannequin model:
    with the thesis's cost the FE command alternates at 100 Hz (the Nyquist frequency); an
    input-rate weight R_d = 0.1 removes it and tracks better (measured over 20 s under the
    master: FE torque RMS 3.6 -> 0.11 N*m, FE tracking RMS 0.46 -> 0.30 deg)."""
    def run(**rate):
        times, states, refs, commands, _, _ = run_closed_loop(
            seconds=3.0, plant_preset="p5_female", nominal_preset="mannequin", solver="daqp", **rate)
        late = times > 1.0
        step_to_step = np.diff(commands[late, 1])
        return np.sqrt(np.mean(step_to_step ** 2)), tracking_metrics(times, states, refs)[0][1]

    chatter, fe_rms = run()
    damped, damped_fe_rms = run(rate_weight_rud=0.1, rate_weight_fe=0.1)
    # measured over these 3 s: 6.2 and 6.1e-4 N*m per step; FE RMS 7.7e-3 and 5.4e-3 rad
    assert chatter > 1.0                  # N*m per step: the sign flips every step
    assert damped < 0.01 * chatter
    assert damped_fe_rms < fe_rms
