"""Unit tests of the user's weak PD (thesis eq. 3.28)."""
import pytest
from numpy.testing import assert_allclose

from cosim_common.settings import SettingsError
from tremor_sources.user_intent import UserIntentCore, UserIntentSettings


def test_pd_of_eq_3_28():
    user = UserIntentCore(UserIntentSettings(kp=0.5, kd=0.05))
    torque = user.make_step(0.0, ref_q=(0.1, -0.2), ref_dq=(0.0, 1.0), q=(0.0, 0.0), dq=(0.4, 0.0))
    assert_allclose(torque, [0.5 * 0.1 - 0.05 * 0.4, 0.5 * -0.2 + 0.05 * 1.0], atol=1e-15)


def test_defaults_are_the_authors_pd_gains():
    assert (UserIntentSettings().kp, UserIntentSettings().kd) == (0.1, 0.1)


def test_negative_gain_is_rejected():
    assert UserIntentSettings(kp=-1.0).validate() == ["kp must be in [0, 100] N*m/rad, got -1.0"]
    with pytest.raises(SettingsError):
        UserIntentCore(UserIntentSettings(kd=float("nan")))
