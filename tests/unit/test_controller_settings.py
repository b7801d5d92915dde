"""Controller settings: the thesis's bounds in the plant's sign convention, and bad settings
rejected at once with the field, the allowed range and the value named."""
import math

import pytest

from controller_fmu import ControllerSettings, MpcCore, PdCore, make_controller
from cosim_common.settings import SettingsError


def test_defaults_are_the_thesis_settings_in_the_plant_convention():
    s = ControllerSettings()
    assert s.validate() == []
    assert (s.tau_fe_min, s.tau_fe_max) == (-12.0, 7.0)      # flexion 12, extension 7 N*m
    assert (s.tau_rud_min, s.tau_rud_max) == (-9.5, 11.0)    # ulnar 9.5, radial 11 N*m
    assert (s.q_rud_min, s.q_rud_max, s.q_fe_min, s.q_fe_max) == (-0.79, 0.44, -1.31, 1.31)
    assert s.dq_fe_max == -s.dq_fe_min == 1.5 * math.pi
    assert s.state_weights.tolist() == [200.0, 1000.0, 0.1, 0.1]
    assert s.terminal_weights.tolist() == [200.0, 1000.0, 0.1, 0.1]
    assert s.input_weights.tolist() == [0.4, 0.4]
    assert s.horizon == 20
    assert (s.pd_kp_fe, s.pd_kd_fe) == (0.1, 0.1)


def test_empty_bounds_are_rejected_with_both_values():
    problems = ControllerSettings(tau_fe_min=8.0, q_rud_min=0.5, dq_fe_max=-5.0).validate()
    assert ("tau_fe_min must be < tau_fe_max (N*m): the bounds make the problem empty, "
            "got tau_fe_min = 8.0 and tau_fe_max = 7.0") in problems
    assert ("q_rud_min must be < q_rud_max (rad): the bounds make the problem empty, "
            "got q_rud_min = 0.5 and q_rud_max = 0.44") in problems
    assert any(p.startswith("dq_fe_min must be < dq_fe_max (rad/s)") for p in problems)
    assert len(problems) == 3


@pytest.mark.parametrize("name", ["q_weight_fe", "dq_weight_rud", "terminal_q_weight_rud",
                                  "r_weight_fe", "slack_penalty_linear"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_weights_are_rejected(name, value):
    problems = ControllerSettings(**{name: value}).validate()
    assert problems == [f"{name} must be in (0, 1e+09] (-), got {value!r}"]


def test_every_problem_is_reported_at_once():
    settings = ControllerSettings(mode="lqr", solver="qpoases", horizon=0, r_weight_rud=-1.0,
                                  time_budget=math.nan, nominal_preset="robot")
    with pytest.raises(SettingsError) as info:
        MpcCore(settings)
    problems = info.value.problems
    assert len(problems) == 6
    assert "mode must be one of 'mpc', 'pd', got 'lqr'" in problems
    assert "solver must be one of 'piqp', 'cvxpy', 'daqp', got 'qpoases'" in problems
    assert "horizon must be an integer in [1, 200] samples, got 0" in problems
    assert "time_budget must be a finite number s, got nan" in problems
    assert any(p.startswith("nominal_preset must be one of 'cad'") for p in problems)


def test_unknown_options_are_rejected():
    with pytest.raises(TypeError, match="unexpected keyword argument 'q_weight'"):
        ControllerSettings(q_weight=1.0)


def test_make_controller_picks_the_mode():
    assert isinstance(make_controller(ControllerSettings(mode="pd")), PdCore)
    with pytest.raises(ValueError, match="MpcCore needs mode 'mpc', got 'pd'"):
        MpcCore(ControllerSettings(mode="pd"))


def test_bmflc_options_are_checked():
    problems = ControllerSettings(tremor_model="bmflc", bmflc_components=0, bmflc_f_low=9.0,
                                  bmflc_f_high=120.0, bmflc_reg=0.0).validate()
    assert problems == [
        "tremor_model must be one of 'none', 'bmflc_naive', got 'bmflc'",
        "bmflc_components must be an integer in [1, 64] per axis, got 0",
        "bmflc_reg must be in (0, 1e+09] (-), got 0.0",
        "bmflc_f_high must be in (0, 100) Hz (below the Nyquist frequency of sample_time), got 120.0",
    ]
    assert ControllerSettings(bmflc_f_low=7.0).validate() == [
        "bmflc_f_low must be in (0, bmflc_f_high = 7.0) Hz, got 7.0"]
