"""Checks of a loaded scenario against the signal contract (``docs/signals.md``), run by the
project's catalogue whenever a scenario loads (``tremorsim.catalog.ProjectCatalogue.check``).

They go by the contract's variable names, not by FMU names, so a swapped-in predictor,
source, plant or controller is checked too:

* timing: the plant holds its tremor input over each step and the controller's first
  stage uses the predictor's first forecast, so a predictor that reads the very sample the
  plant is about to integrate cancels it perfectly and every predictor looks perfect. A
  predictor's ``tau_tremor_obs_*`` input must not come from the true tremor (an output named
  ``tau_tremor_*``, or any output that also feeds some instance's ``tau_tremor_*`` input): a
  problem. Read from an observed ``tau_tremor_obs_*`` output whose ``tremor_delay`` is 0 or
  unknown, it is the same sample: a warning (a zero delay may be wanted, to show the
  effect). The trace goes upstream through outputs with direct feedthrough (in Gauss-Seidel
  order they pass on the same step's sample) and stops at outputs without (those are at
  least one step old).
* wiring: a predictor fed by ``tau_tremor_obs_*`` must be told the source's ``tremor_delay``
  (else its forecasts are for the wrong times); an ``oracle`` predictor must read every
  ``tau_tremor_future_*`` input from a source with ``oracle_preview`` on (else it sees
  zeros).
* hold: a controller fed a tremor forecast (``pred_tremor_*``) must assume the
  ``tremor_hold`` of the plant that integrates the true tremor (else its prediction
  carries the tremor half a step early or late).
* files: a replayed tremor record (``record_file`` in mode ``replay``) must exist (else the
  run fails at initialisation, after the FMUs are loaded).
* models: every instance with a ``with_exoskeleton`` parameter (the plant, and the models of
  the controller and the estimator) should agree with the plant that receives
  ``tau_exo_*``: a controller without the TAWE in its model holds the hand against the
  wrong inertia and gravity (a warning: a robustness study may want it); and an estimator
  whose estimates feed a controller should share that controller's nominal model (a
  warning: its bias and tremor estimates then carry the difference).
"""
from __future__ import annotations

from pathlib import Path

from controller_fmu.settings import NOMINAL_MODEL_FIELDS
from orchestrator.scenario import FmuInstance, Scenario

TREMOR_INPUTS = ("tau_tremor_obs_rud", "tau_tremor_obs_fe")
TRUE_TREMOR = ("tau_tremor_rud", "tau_tremor_fe")
OBSERVED_PREFIX = "tau_tremor_obs_"
FUTURE_PREFIX = "tau_tremor_future_"


def parameter(instance: FmuInstance, name: str):
    """The value ``name`` has in the run: the scenario's, else the model description's start
    (as a Python float or bool); None when the FMU has no such variable."""
    if name in instance.parameters:
        return instance.parameters[name]
    var = instance.interface.variables.get(name)
    if var is None:
        return None
    if var.type == "Boolean":
        return str(var.start).lower() == "true"
    if var.type == "Real":
        return float(var.start)
    return var.start


def predictors(scenario: Scenario) -> list[FmuInstance]:
    """Instances with the predictor's tremor inputs."""
    def is_input(inst, name):
        var = inst.interface.variables.get(name)
        return var is not None and var.causality == "input"

    return [inst for inst in scenario.instances if all(is_input(inst, n) for n in TREMOR_INPUTS)]


def _feeder(scenario: Scenario, target: str, input_: str) -> tuple[str, str] | None:
    return next(((c.source, c.output) for c in scenario.connections if (c.target, c.input) == (target, input_)), None)


def _same_step_origins(scenario: Scenario, target: str, input_: str) -> list[tuple[str, str]]:
    """The outputs whose value at this step reaches ``target.input_`` within the step."""
    found, pending, seen = [], [(target, input_)], set()
    while pending:
        feeder = _feeder(scenario, *pending.pop(0))
        if feeder is None or feeder in seen:
            continue
        seen.add(feeder)
        found.append(feeder)
        source = scenario.instance(feeder[0])
        if source.interface.variables[feeder[1]].feedthrough:
            pending += [(source.name, v.name) for v in source.interface.inputs()]
    return found


def timing_findings(scenario: Scenario) -> tuple[list[str], list[str]]:
    """(problems, warnings): every way a predictor of ``scenario`` reads the tremor sample the
    plant integrates in the same step."""
    plant_feeders = {(c.source, c.output) for c in scenario.connections if c.input in TRUE_TREMOR}
    problems, warnings = [], []
    for predictor in predictors(scenario):
        for input_ in TREMOR_INPUTS:
            for source_name, output in _same_step_origins(scenario, predictor.name, input_):
                source = scenario.instance(source_name)
                where = f"{predictor.name}.{input_} reads {source_name}.{output}"
                if output in TRUE_TREMOR or (source_name, output) in plant_feeders:
                    problems.append(f"{where}: the true tremor, the sample the plant integrates over the same "
                                    f"step; connect the observed tremor (TremorSource tau_tremor_obs_*) instead")
                elif output.startswith(OBSERVED_PREFIX):
                    delay = parameter(source, "tremor_delay")
                    if delay is None:
                        warnings.append(f"{where}, whose sensor delay is unknown ({source_name} has no "
                                        f"tremor_delay)")
                    elif delay == 0:
                        warnings.append(f"{where} with {source_name}.tremor_delay = 0: the sample the plant "
                                        f"integrates over the same step; use a delay of at least one step")
    return problems, warnings


def wiring_problems(scenario: Scenario) -> list[str]:
    """A predictor told another delay than its sensor's, or an oracle without its preview."""
    problems = []
    for predictor in predictors(scenario):
        told = parameter(predictor, "tremor_delay")
        for input_ in TREMOR_INPUTS:
            feeder = _feeder(scenario, predictor.name, input_)
            if feeder is None or not feeder[1].startswith(OBSERVED_PREFIX):
                continue
            actual = parameter(scenario.instance(feeder[0]), "tremor_delay")
            if told is not None and actual is not None and abs(told - actual) > 1e-12:
                problems.append(f"{predictor.name}.tremor_delay = {told:g} s but {feeder[0]}.tremor_delay = "
                                f"{actual:g} s: the forecasts would be for the wrong times; set both alike")
        if parameter(predictor, "backend") != "oracle":
            continue
        for var in predictor.interface.inputs():
            if not var.name.startswith(FUTURE_PREFIX):
                continue
            feeder = _feeder(scenario, predictor.name, var.name)
            if feeder is None or parameter(scenario.instance(feeder[0]), "oracle_preview") is not True:
                problems.append(f"{predictor.name}.{var.name} (backend oracle) is not fed by a tremor source with "
                                f"oracle_preview = true")
                break
    return list(dict.fromkeys(problems))  # one line per pair, not one per axis


def hold_problems(scenario: Scenario) -> list[str]:
    """A controller fed a tremor forecast that assumes another ``tremor_hold`` than the plant."""
    def holds(input_prefix):
        return [(inst.name, parameter(inst, "tremor_hold")) for inst in scenario.instances
                if parameter(inst, "tremor_hold") is not None
                and any(_feeder(scenario, inst.name, var.name) for var in inst.interface.inputs()
                        if var.name.startswith(input_prefix))]
    return [f"{controller}.tremor_hold = {assumed!r} but {plant}.tremor_hold = {applied!r}: set both alike"
            for controller, assumed in holds("pred_tremor_") for plant, applied in holds("tau_tremor_")
            if assumed != applied]


def file_problems(scenario: Scenario) -> list[str]:
    """A tremor record to replay that is not there (relative paths: from the working folder)."""
    return [f"{inst.name}.record_file = {inst.parameters['record_file']!r}: no such file (a tremor record: a CSV "
            f"with its JSON sidecar, see tremorsim data --help)"
            for inst in scenario.instances
            if parameter(inst, "mode") == "replay" and inst.parameters.get("record_file")
            and not Path(inst.parameters["record_file"]).exists()]


def model_warnings(scenario: Scenario) -> list[str]:
    """Instances whose ``with_exoskeleton`` differs from the plant's (the one fed ``tau_exo_*``)."""
    plants = [inst for inst in scenario.instances if parameter(inst, "with_exoskeleton") is not None
              and any(_feeder(scenario, inst.name, f"tau_exo_{axis}") for axis in ("rud", "fe"))]
    found = []
    for plant in plants:
        carried = parameter(plant, "with_exoskeleton")
        for inst in scenario.instances:
            assumed = parameter(inst, "with_exoskeleton")
            if inst is plant or assumed is None or assumed == carried:
                continue
            found.append(f"{plant.name}.with_exoskeleton = {str(carried).lower()} but {inst.name}.with_exoskeleton = "
                         f"{str(assumed).lower()}: {inst.name}'s model "
                         + ("lacks the exoskeleton the plant carries" if carried else "carries an exoskeleton the "
                            "plant lacks") + " (wrong inertia and gravity: the hand drifts); set both alike unless "
                         "that mismatch is what you study")
    return found


def nominal_model_warnings(scenario: Scenario) -> list[str]:
    """Estimators (instances with ``tau_tremor_est_*`` outputs) whose nominal-model fields
    differ from those of a controller they feed."""
    found = []
    for estimator in scenario.instances:
        if "tau_tremor_est_fe" not in estimator.interface.variables:
            continue
        fed = {c.target for c in scenario.connections if c.source == estimator.name}
        for controller in scenario.instances:
            if controller.name not in fed or controller is estimator:
                continue
            differ = [f"{field} = {parameter(estimator, field)!r} / {parameter(controller, field)!r}"
                      for field in NOMINAL_MODEL_FIELDS if parameter(controller, field) is not None
                      and parameter(estimator, field) is not None
                      and parameter(estimator, field) != parameter(controller, field)]
            if differ:
                found.append(f"{estimator.name} and {controller.name} differ in their nominal model ("
                             f"{estimator.name} / {controller.name}: {', '.join(differ)}): the estimator's bias "
                             f"and tremor estimates carry the difference (overriding {controller.name}'s field sets both, "
                             "unless the estimator's is set too)")
    return found


def contract_findings(scenario: Scenario) -> tuple[list[str], list[str]]:
    """(problems, warnings) of ``scenario`` against the signal contract (module docstring)."""
    problems, warnings = timing_findings(scenario)
    return (problems + wiring_problems(scenario) + hold_problems(scenario) + file_problems(scenario),
            warnings + model_warnings(scenario) + nominal_model_warnings(scenario))
