"""The measured loop: every ideal-information scenario's counterpart on sensors, a state
estimator and an actuator (``measured_<name>`` scenarios).

In the ideal loop the controller reads the plant's exact state, the predictor reads the
true tremor torque (one step late), and the command acts on the wrist at once. Here:

* the plant's state reaches the controller through ``Sensors`` (encoders, gyroscope) and
  the ``StateEstimator`` (EKF on the controller's nominal model), which also gives the
  slow disturbance ``tau_bias_est_*`` to an offset-free MPC (``disturbance_compensation``)
  and the tremor-band torque ``tau_tremor_est_*`` to the predictor (assumption A5 dropped:
  nothing measures a tremor torque), low-passed at ``TREMOR_LOWPASS`` so that a hand heavier
  or lighter than the model does not close a fast loop through the forecast, and told to
  the predictor as ``estimate_age`` old (an override of the low-pass sets that age too);
* the command reaches the plant through an ``Actuator`` (preset ``direct_drive`` unless
  told otherwise). The MPC predicts with the drive's nominal dead time and lag
  (``actuator_model = "lag"``, ``controller_actuator_model``) and tells the estimator the
  joint torque that model expects (``tau_exo_pred_*``), so that both work on one actuator
  model; the estimator then models none (``actuator_time_constant = 0``). A PD controller has
  no actuator model: its estimator is told the command and models the actuator as a
  first-order lag of its nominal data (``actuator_time_constant``). An override of the
  controller's ``actuator_model`` alone leaves the estimator as it is: set the estimator's
  ``actuator_time_constant`` with it (``actuator_overrides`` gives both);
* the predictor's forecast guard (``predictor_fmu.forecast_guard``) hands the controller
  the hold on an axis whose tremor estimate rings above the band (``GUARD_FREQUENCY``,
  ``GUARD_SHARE``, ``GUARD_FLOOR``): with a hand heavier than the model the loop through
  the forecast has a gain above one there for BMFLC and the networks, not for the hold
  (measured: README);
* the oracle predictor still reads the true future tremor (it is a bound), the PD baseline
  reads the estimate without compensation (the thesis's PD), and EMG keeps its own delay;
* with a UserIntent (the user moves towards the generator's reference), the generator's
  trajectory reaches only the user, and the tracking error against it is how well the
  user's intent is met. The controller's reference is the estimator's ``ref_*`` outputs
  (``INTENT_ESTIMATOR``): an admittance driven by the user's torque estimated in the slow
  disturbance (``state_estimator.intent_admittance``), the exoskeleton yielding to the user
  below the tremor band; ``--set estimator.intent_reference=voluntary`` gives the earlier
  reference, the voluntary part of the estimated motion held (``state_estimator.voluntary``),
  with the estimator settings it had (``linked_overrides``).

The estimator's nominal model is the controller's: ``measured_definition`` copies the
controller's model fields (``NOMINAL_MODEL_FIELDS``) to it, and ``linked_overrides`` makes an
override of one of them on the controller (``--set controller.nominal_preset=mannequin``)
reach the estimator that feeds it as well, unless that estimator's field is overridden too.

``measured_definition`` turns a scenario definition (the parsed TOML) into its measured
counterpart; ``python -m tremorsim.measured_loop`` rewrites the shipped
``measured_*.toml`` files from their ideal scenarios (edit this module, not those files).
"""
from __future__ import annotations

import copy
import math
import tomllib
from pathlib import Path

from controller_fmu.settings import NOMINAL_MODEL_FIELDS
from cosim_common.contract import SAMPLE_TIME
from tremorsim.catalog import SCENARIO_DIR

# ideal scenario -> the thesis comparison it stands for; each gets a measured twin
MEASURED_SCENARIOS = (
    "posture_tremor_gravity_ff", "posture_tremor_pd", "posture_tremor_mpc", "posture_tremor_mpc_hold",
    "posture_tremor_mpc_bmflc", "posture_tremor_mpc_network", "posture_tremor_mpc_oracle",
    "mpc_tracking", "tracking_tremor_mpc_bmflc", "robustness_mannequin", "robustness_p5_female",
    "robustness_p95_male", "tracking_user_intent", "tracking_tremor_user_intent_bmflc",
    "tawe_posture_tremor_mpc", "tawe_posture_tremor_mpc_bmflc", "tawe_tracking",
)
# the age the predictor is told for the estimated tremor: the estimate is for t, but the
# filter's phase lag at tremor frequencies is about one step (see the README's numbers)
ESTIMATE_AGE = 0.005  # s
# the low-pass on the estimator's tremor output (``state_estimator.estimator``: it cuts the loop
# a wrong hand inertia closes through the forecast; measured: the light and heavy hands ran
# away without it); the predictor is told ``estimate_age`` for it
TREMOR_LOWPASS = 16.0  # Hz
# the estimator fields that decide how late its tremor output is (``estimate_age``): an
# override of one of them sets the age of the predictor the estimator feeds (``linked_overrides``)
AGE_FIELDS = ("tremor_lowpass", "tremor_f_low", "tremor_f_high")
# the forecast guard's high-pass (Hz), trip share and floor (N*m): above the 2-8 Hz band with the
# band's leak through the fourth-order high-pass small. Measured at 12 Hz on matched hands (the
# heavy hand with the hold included): a share of 0.04-0.09 and 0.003-0.008 N*m (0.017 in the
# estimator's first second); a runaway passes 0.05 N*m within 0.2-0.5 s of starting to grow
# (synthetic tremor, S1, S4). Before the user-intent rows' admittance reference, whose MPC held
# the voluntary angle against the user, the matched hand's RUD estimate rang there towards 10 s
# (0.06 N*m) and the guard tripped; with the admittance it does not
GUARD_FREQUENCY = 12.0
GUARD_SHARE = 0.15
GUARD_FLOOR = 0.05
STATE = ("q_rud", "q_fe", "dq_rud", "dq_fe")
# the drive's friction compensation knows its Coulomb friction only nominally: this share of
# the preset's (20 % under it, as drives are tuned so that a lower real friction does not
# turn the compensation into a push at every reversal); it reads the estimated rate
FRICTION_COMPENSATION_SHARE = 0.8
FRICTION_RATE_SOURCE = "estimator.dq_est_*"
# the estimator of a scenario with a user: its ref_* outputs are the admittance's, and its slow
# disturbance follows faster (N*m/sqrt(s); the default 0.1 lags the user's torque by about
# 0.15 s, and the admittance, 0.02 N*m*s^2/rad, oscillated on the user's own damping)
INTENT_ESTIMATOR = {"intent_reference": "admittance", "bias_walk": 0.3}
# what an override of the estimator's intent_reference brings with it (``linked_overrides``)
INTENT_LINKED = {"admittance": INTENT_ESTIMATOR, "voluntary": {"intent_reference": "voluntary", "bias_walk": 0.1}}


def actuator_time_constant(preset: str, bandwidth: float | None = None) -> float:
    """The first-order lag (s) the estimator assumes for an Actuator preset: 1 / (2 pi
    bandwidth) plus the dead time (``bandwidth``: a custom one, the preset's other fields)."""
    from exo_hardware.actuator import ACTUATOR_PRESETS

    if preset == "ideal":
        return 0.0
    preset_bandwidth, dead_time = ACTUATOR_PRESETS[preset][:2]
    return round(1.0 / (2.0 * math.pi * (bandwidth or preset_bandwidth)) + dead_time, 6)


def controller_actuator_model(preset: str, bandwidth: float | None = None) -> dict:
    """The MPC's actuator model (``ControllerSettings.actuator_model`` and its fields) for an
    Actuator preset: its nominal lag and dead time (``bandwidth``: a custom one, the preset's
    other fields), or none for ``ideal``."""
    from exo_hardware.actuator import ACTUATOR_PRESETS

    if preset == "ideal":
        return {"actuator_model": "ideal"}
    preset_bandwidth, dead_time = ACTUATOR_PRESETS[preset][:2]
    return {"actuator_model": "lag", "actuator_bandwidth": float(bandwidth or preset_bandwidth),
            "actuator_dead_time": dead_time}


def friction_compensation(preset: str) -> float:
    """The Coulomb friction (N*m) the drive of Actuator preset ``preset`` compensates:
    ``FRICTION_COMPENSATION_SHARE`` of the preset's (0 for ``ideal``, which has none)."""
    from exo_hardware.actuator import ACTUATOR_PRESETS, PRESET_FIELDS

    if preset == "ideal":
        return 0.0
    return round(FRICTION_COMPENSATION_SHARE * ACTUATOR_PRESETS[preset][PRESET_FIELDS.index("coulomb_friction")], 9)


def actuator_overrides(preset: str, bandwidth: float | None = None, controller: str = "controller",
                       mpc_models_actuator: bool = True) -> dict:
    """Scenario overrides that put the Actuator preset ``preset`` (``bandwidth``: a custom
    drive of this bandwidth, Hz, with the direct drive's other fields) into a measured MPC
    scenario (the controller instance ``controller``), with its friction compensation and
    the MPC's model of it (``controller_actuator_model``), whose expected torque the estimator
    reads (so it models no actuator of its own). ``mpc_models_actuator = False``: the MPC
    assumes an ideal actuator and the estimator models the drive as a first-order lag
    (``actuator_time_constant``), the loop before the MPC had an actuator model."""
    from exo_hardware.actuator import ACTUATOR_PRESETS, PRESET_FIELDS

    if preset != "ideal" and preset not in ACTUATOR_PRESETS and bandwidth is None:
        raise ValueError(f"actuator must be one of {', '.join(['ideal', *ACTUATOR_PRESETS])}, got {preset!r}")
    nominal = "direct_drive" if bandwidth is not None else preset
    if mpc_models_actuator:
        model = {"estimator.actuator_time_constant": 0.0,
                 **{f"{controller}.{k}": v for k, v in controller_actuator_model(nominal, bandwidth).items()}}
    else:
        model = {"estimator.actuator_time_constant": actuator_time_constant(nominal, bandwidth),
                 f"{controller}.actuator_model": "ideal"}
    if bandwidth is not None:
        drive = dict(zip(PRESET_FIELDS, ACTUATOR_PRESETS["direct_drive"]))
        return {"actuator.preset": "custom", **{f"actuator.{k}": v for k, v in drive.items()},
                "actuator.bandwidth": bandwidth,
                "actuator.friction_compensation": friction_compensation("direct_drive"), **model}
    return {"actuator.preset": preset, "actuator.friction_compensation": friction_compensation(preset), **model}


def estimate_age(estimator: dict | None = None) -> float:
    """The age (s) the predictor is told for the estimated tremor of a StateEstimator with
    the parameters ``estimator`` (None: the measured scenarios' own, ``TREMOR_LOWPASS``):
    ``ESTIMATE_AGE`` plus its low-pass's group delay over the tremor band
    (``EstimatorSettings.tremor_output_delay``), to the nearest sample (the network
    predictor forecasts whole samples ahead)."""
    from state_estimator.estimator import EstimatorSettings

    given = {"tremor_lowpass": TREMOR_LOWPASS} if estimator is None else estimator
    settings = EstimatorSettings(sample_time=SAMPLE_TIME, **{k: v for k, v in given.items() if k in AGE_FIELDS})
    return round(ESTIMATE_AGE + round(settings.tremor_output_delay / SAMPLE_TIME) * SAMPLE_TIME, 9)


def _instance(definition: dict, fmu: str) -> str | None:
    return next((name for name, entry in definition["fmus"].items() if entry.get("fmu") == fmu), None)


def measured_definition(ideal: dict, actuator: str = "direct_drive", offset_free: bool = True) -> dict:
    """The measured-loop counterpart of the scenario ``ideal`` (a parsed definition).

    ``actuator``: the Actuator preset (or ``"custom"`` with its fields set later by
    overrides); ``offset_free``: MPC controllers get ``disturbance_compensation``.
    """
    d = copy.deepcopy(ideal)
    fmus = d["fmus"]
    plant, controller = _instance(d, "WristPlant"), _instance(d, "MPCController")
    predictor = _instance(d, "TremorPredictor")
    if plant is None or controller is None:
        raise ValueError("a measured loop needs a WristPlant and an MPCController instance")
    for name in ("sensors", "estimator", "actuator"):
        if name in fmus:
            raise ValueError(f"the scenario already has an instance named {name!r}")
    user = _instance(d, "UserIntent")
    params = fmus[controller].setdefault("parameters", {})
    nominal = {key: params[key] for key in NOMINAL_MODEL_FIELDS if key in params}
    mpc = params.get("mode", "mpc") == "mpc"
    # the MPC models the drive (a custom drive's model comes with its fields, by overrides)
    # and tells the estimator the torque it expects; PD's estimator models the drive itself
    if mpc and actuator != "custom":
        params.update(controller_actuator_model(actuator))
    lag = 0.0 if mpc or actuator == "custom" else actuator_time_constant(actuator)
    fmus["sensors"] = {"fmu": "Sensors"}
    fmus["estimator"] = {"fmu": "StateEstimator",
                         "parameters": {**nominal, "actuator_time_constant": lag, "tremor_lowpass": TREMOR_LOWPASS,
                                        **(INTENT_ESTIMATOR if user else {})}}
    fmus["actuator"] = {"fmu": "Actuator", "parameters": {
        "preset": actuator, "friction_compensation": 0.0 if actuator == "custom" else friction_compensation(actuator)}}
    if offset_free and mpc:
        params["disturbance_compensation"] = True
    connections = []
    for c in d["connections"]:
        source, target = c["from"].split(".", 1)[0], c["to"].split(".", 1)[0]
        if (source, target) == (plant, controller):
            connections += [{"from": f"estimator.{s.replace('_', '_est_', 1)}", "to": f"{controller}.{s}"}
                            for s in STATE]
            connections += [{"from": f"estimator.tau_bias_est_{a}", "to": f"{controller}.tau_bias_est_{a}"}
                            for a in ("rud", "fe")]
        elif (source, target) == (controller, plant):
            connections += [{"from": c["from"], "to": "actuator.tau_cmd_*"},
                            {"from": "actuator.tau_exo_*", "to": c["to"]},
                            {"from": f"{plant}.dq_*", "to": "actuator.dq_*"},
                            {"from": FRICTION_RATE_SOURCE, "to": "actuator.dq_meas_*"},
                            {"from": f"{controller}.tau_exo_pred_*", "to": "estimator.tau_cmd_*"}]
        elif user is not None and target == controller and _instance(d, "ReferenceTrajectory") == source:
            connections.append({"from": "estimator.ref_*", "to": f"{controller}.ref_*"})
        elif target == predictor and c["to"].startswith(f"{predictor}.tau_tremor_obs_"):
            connections.append({"from": "estimator.tau_tremor_est_*", "to": c["to"]})
            fmus[predictor].setdefault("parameters", {}).update(
                tremor_delay=estimate_age(fmus["estimator"]["parameters"]), guard_frequency=GUARD_FREQUENCY,
                guard_share=GUARD_SHARE, guard_floor=GUARD_FLOOR)
        else:
            connections.append(c)
    connections += [{"from": f"{plant}.*", "to": "sensors.*"},
                    {"from": "sensors.q_meas_*", "to": "estimator.q_meas_*"},
                    {"from": "sensors.dq_meas_*", "to": "estimator.dq_meas_*"}]
    d["connections"] = connections
    if "record" in d:
        d["record"] = list(d["record"]) + ["actuator.tau_exo_*", "estimator.q_est_*", "estimator.dq_est_*",
                                           "estimator.tau_tremor_est_*", "estimator.tau_bias_est_*",
                                           "estimator.nis", "sensors.gyro_bias_*"]
        if user is not None:
            d["record"] += ["estimator.ref_q_rud", "estimator.ref_q_fe"]
        if predictor is not None:
            d["record"] += [f"{predictor}.guard_tripped_*"]
    d["name"] = f"measured_{ideal['name']}"
    intent = ("; the controller's reference is an admittance driven by the user's torque estimated from the "
              "measurements (the generator's reference drives only the user)" if user is not None else "")
    d["description"] = (f"Measured loop (sensors, state estimator, {actuator} actuator"
                        f"{', offset-free MPC' if params.get('disturbance_compensation') else ''}): "
                        f"{ideal.get('description', ideal['name'])}{intent}")
    return d


def linked_overrides(definition: dict, overrides: dict) -> dict:
    """``overrides`` plus what follows from them, each unless overridden itself:

    * for each override of a controller's ``NOMINAL_MODEL_FIELDS``, the same value for every
      StateEstimator instance whose outputs feed that controller: one nominal model for
      both, set by one name;
    * for each override of a StateEstimator's ``AGE_FIELDS`` (its tremor low-pass or band), the ``tremor_delay`` of every predictor it feeds: ``estimate_age`` of
      the estimator's parameters with the overrides;
    * for an override of a StateEstimator's ``intent_reference``, the estimator settings that
      go with that reference (``INTENT_LINKED``)."""
    fmus = definition.get("fmus", {})
    connections = [c for c in definition.get("connections", []) if isinstance(c, dict)]
    estimators = [name for name, entry in fmus.items() if isinstance(entry, dict) and entry.get("fmu") == "StateEstimator"]

    def fed_by(source: str) -> set[str]:
        return {str(c.get("to", "")).split(".", 1)[0] for c in connections
                if str(c.get("from", "")).split(".", 1)[0] == source}

    linked = dict(overrides)
    for key, value in overrides.items():
        instance, _, field = key.partition(".")
        if instance in estimators and field == "intent_reference" and value in INTENT_LINKED:
            for name, linked_value in INTENT_LINKED[value].items():
                linked.setdefault(f"{instance}.{name}", linked_value)
        if field not in NOMINAL_MODEL_FIELDS:
            continue
        for estimator in estimators:
            if instance in fed_by(estimator):
                linked.setdefault(f"{estimator}.{field}", value)
    for estimator in estimators:
        changed = {key.partition(".")[2]: value for key, value in overrides.items()
                   if key.partition(".")[0] == estimator and key.partition(".")[2] in AGE_FIELDS}
        if not changed:
            continue
        predictors = [name for name in fed_by(estimator)
                      if isinstance(fmus.get(name), dict) and fmus[name].get("fmu") == "TremorPredictor"]
        if predictors:
            try:
                age = estimate_age({**fmus[estimator].get("parameters", {}), **changed})
            except (TypeError, ValueError):
                continue   # an invalid value: the estimator's own check names it when the run starts
            for predictor in predictors:
                linked.setdefault(f"{predictor}.tremor_delay", age)
    return linked


def load_definition(name: str) -> dict:
    path = SCENARIO_DIR / f"{name}.toml"
    definition = tomllib.loads(path.read_text())
    definition.setdefault("name", name)
    return definition


# --- writing the shipped files ------------------------------------------------------------
def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"cannot write {value!r} as TOML")


def to_toml(definition: dict, header: str = "") -> str:
    """``definition`` as a scenario file (scalars, lists, FMU tables, connection arrays)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for key, value in definition.items():
        if key not in ("fmus", "connections"):
            lines.append(f"{key} = {_toml_value(value)}")
    for name, entry in definition["fmus"].items():
        lines += ["", f"[fmus.{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in entry.items() if v != {}]
    for c in definition["connections"]:
        lines += ["", "[[connections]]", f"from = {_toml_value(c['from'])}", f"to = {_toml_value(c['to'])}"]
    return "\n".join(lines) + "\n"


def write_shipped(directory: Path | None = None) -> list[Path]:
    """Rewrite ``measured_<name>.toml`` for every name of ``MEASURED_SCENARIOS``."""
    directory = SCENARIO_DIR if directory is None else Path(directory)
    written = []
    for name in MEASURED_SCENARIOS:
        definition = measured_definition(load_definition(name))
        header = (f"Generated by `python -m tremorsim.measured_loop` from {name}.toml (edit the\n"
                  "generator or the ideal scenario, not this file): the measured loop, see that module.")
        path = directory / f"{definition['name']}.toml"
        path.write_text(to_toml(definition, header))
        written.append(path)
    return written


if __name__ == "__main__":
    for path in write_shipped():
        print(path)
