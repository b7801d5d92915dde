"""StateEstimator FMU facade: the wrist's extended Kalman filter as an FMI 2.0 co-simulation slave.

Inputs: the sensors' readings at t (``q_meas_*``, ``dq_meas_*``) and ``tau_cmd_*``, the
exoskeleton torque over the last step [t - h, t): the controller's command, or an
actuator's applied torque where it is measured. After ``doStep(t, h)`` the outputs are the
estimates at t, after the readings at t (they depend directly on the readings, not on
``tau_cmd_*``: that input only drives the prediction from t - h). Under this project's
master an FMU fed by the estimator's outputs that sends ``tau_cmd_*`` back steps after it,
so the estimator reads the value sent in the previous step, which is the one it needs.
``ref_q_*``, ``ref_dq_*`` and their preview ``[k]`` (t + k h, k = 1..20, named as the
controller's reference inputs): the reference of a controller that follows the user's
intent (``intent_reference``): the estimated motion's voluntary part, tremor separated out
(``voluntary``), or an admittance driven by the user's torque estimated in
``tau_bias_est_*`` (``admittance``, ``state_estimator.intent_admittance``).
After initialisation the outputs are 0 (no reading processed yet). The FMU's script is
``tremorcosim_stateestimator.py`` (see ``plant_exudyn/tremorcosim_wristplant.py``).
"""
import math

from cosim_common.contract import AXES, AXIS_WORDS, PREVIEW_STEPS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from state_estimator.estimator import EstimatorSettings, WristStateEstimator

READINGS = tuple(f"{prefix}_{axis}" for prefix in ("q_meas", "dq_meas") for axis in AXES)
TORQUES = tuple(f"tau_cmd_{axis}" for axis in AXES)
# (output prefix, unit, words), each with a _std twin
ESTIMATES = (("q_est", "rad", "estimated wrist angle"), ("dq_est", "rad/s", "estimated wrist rate"),
             ("tau_tremor_est", "N.m", "estimated tremor-band torque"),
             ("tau_bias_est", "N.m", "estimated slow disturbance torque (model error)"))


def _estimate_vars():
    for prefix, unit, words in ESTIMATES:
        for axis in AXES:
            yield Var(f"{prefix}_{axis}", "output", 0.0, unit, f"{words} {AXIS_WORDS[axis]}", feedthrough=READINGS)
        for axis in AXES:
            yield Var(f"{prefix}_std_{axis}", "output", 0.0, unit, f"standard deviation of {prefix}_{axis}",
                      feedthrough=READINGS)


# the user's intent as a reference: (quantity, unit, words), now and at t + k h
INTENT = (("q", "rad", "angle"), ("dq", "rad/s", "rate"))


def _intent_vars():
    for quantity, unit, word in INTENT:
        for axis in AXES:
            yield Var(f"ref_{quantity}_{axis}", "output", 0.0, unit, f"intended {word} {AXIS_WORDS[axis]} "
                      "(intent_reference: the admittance or the voluntary motion)", feedthrough=READINGS)
            for k in range(1, PREVIEW_STEPS + 1):
                yield Var(f"ref_{quantity}_{axis}[{k}]", "output", 0.0, unit, f"intended {word} "
                          f"{AXIS_WORDS[axis]} forecast to t + {k} h", feedthrough=READINGS)


class StateEstimatorFacade(CosimFacade):
    """Sensor readings and the applied torque in; state, disturbance and their spreads out."""

    description = ("State estimator: extended Kalman filter on the controller's nominal wrist model, "
                   "augmented with a slow disturbance torque (random walk), a tremor-band torque "
                   "(resonator bank) and the gyroscope bias; innovation statistics. tremor-cosim.")
    VARIABLE_STEP = False  # the model is discretised at sample_time
    VARIABLES = (
        *(Var(name, "input", 0.0, "rad" if name.startswith("q") else "rad/s",
              f"{'encoder angle' if name.startswith('q') else 'gyroscope rate'} {AXIS_WORDS[name[-3:].strip('_')]}")
          for name in READINGS),
        *(Var(name, "input", 0.0, "N.m", f"exoskeleton torque over the last step {AXIS_WORDS[axis]}")
          for name, axis in zip(TORQUES, AXES)),
        *_estimate_vars(),
        *(Var(f"gyro_bias_est_{axis}", "output", 0.0, "rad/s", f"estimated gyroscope bias {AXIS_WORDS[axis]}",
              feedthrough=READINGS) for axis in AXES),
        *(Var(f"input_gain_est_{axis}", "output", 1.0, "1", f"estimated input gain {AXIS_WORDS[axis]} (the "
              "model sees it times the command; 1 without input_gain_adaptation)", feedthrough=READINGS)
          for axis in AXES),
        Var("nis", "output", 0.0, "1", "normalised innovation squared of this step's readings (chi-square, "
            "4 degrees of freedom, when the filter is consistent)", feedthrough=READINGS),
        *(Var(f"innovation_{name}", "output", 0.0, "1", f"innovation of {name}, divided by its predicted "
              "standard deviation (standard normal when consistent)", feedthrough=READINGS) for name in READINGS),
        *_intent_vars(),
        *parameters_from_settings(EstimatorSettings),
    )

    def make_core(self):
        return WristStateEstimator(settings_from_parameters(EstimatorSettings, self.values))

    def step(self, current_time: float, step_size: float) -> None:
        h = self.core.settings.sample_time
        if not math.isclose(step_size, h, rel_tol=1e-9):
            raise ValueError(f"communicationStepSize must equal sample_time = {h:g} s (the model is "
                             f"discretised at it), got {step_size!r}")

    def evaluate(self, current_time: float) -> None:
        self.redo_safely(current_time, lambda: self._estimate(current_time))

    def _estimate(self, current_time: float) -> None:
        v = self.values
        est = self.core.make_step(current_time, [v[n] for n in READINGS[:2]], [v[n] for n in READINGS[2:]],
                                  [v[n] for n in TORQUES])
        for prefix, value, spread in (("q_est", est.x[:2], est.x_std[:2]), ("dq_est", est.x[2:], est.x_std[2:]),
                                      ("tau_tremor_est", est.tau_tremor, est.tau_tremor_std),
                                      ("tau_bias_est", est.tau_bias, est.tau_bias_std)):
            v[f"{prefix}_rud"], v[f"{prefix}_fe"] = value.tolist()
            v[f"{prefix}_std_rud"], v[f"{prefix}_std_fe"] = spread.tolist()
        v["gyro_bias_est_rud"], v["gyro_bias_est_fe"] = est.gyro_bias.tolist()
        v["input_gain_est_rud"], v["input_gain_est_fe"] = est.input_gain.tolist()
        innovation = est.innovation
        v["nis"] = innovation.nis
        for name, nu, variance in zip(READINGS, innovation.nu, innovation.S.diagonal()):
            v[f"innovation_{name}"] = float(nu / math.sqrt(variance))
        now, preview = self.core.reference_preview(est, PREVIEW_STEPS)
        for j, axis in enumerate(AXES):
            v[f"ref_q_{axis}"], v[f"ref_dq_{axis}"] = float(now[j]), float(now[2 + j])
            for k, (angle, rate) in enumerate(zip(preview[:, j].tolist(), preview[:, 2 + j].tolist()), start=1):
                v[f"ref_q_{axis}[{k}]"], v[f"ref_dq_{axis}[{k}]"] = angle, rate
