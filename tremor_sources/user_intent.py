"""The user's voluntary torque: the weak PD of thesis eq. 3.28.

``tau_user = kp (q_ref - q) + kd (dq_ref - dq)`` per axis [RUD, FE] (N*m), with scalar
gains. The thesis gives no values; the defaults are the authors' PD baseline gains
(kp = kd = 0.1), weak against the hand's gravity torque. The MPC never sees this torque:
it reaches the plant's ``tau_user_*`` only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cosim_common.settings import ProblemList, setting


@dataclass
class UserIntentSettings:
    kp: float = setting(0.1, "N.m/rad", "proportional gain K_P, [0, 100]")
    kd: float = setting(0.1, "N.m.s/rad", "derivative gain K_D, [0, 10]")

    def validate(self) -> list[str]:
        p = ProblemList()
        p.check_range("kp", self.kp, 0.0, 100.0, "N*m/rad")
        p.check_range("kd", self.kd, 0.0, 10.0, "N*m*s/rad")
        return p


class UserIntentCore:
    """``make_step(t, ref_q, ref_dq, q, dq)`` -> voluntary torque [RUD, FE] (N*m) at ``t``."""

    def __init__(self, settings: UserIntentSettings):
        ProblemList(settings.validate()).raise_if_any("user intent settings")
        self.settings = settings

    def make_step(self, t: float, ref_q, ref_dq, q, dq) -> np.ndarray:
        """The torque at ``t`` (s) from the reference and the wrist state at ``t``."""
        s = self.settings
        return s.kp * (np.asarray(ref_q) - np.asarray(q)) + s.kd * (np.asarray(ref_dq) - np.asarray(dq))
