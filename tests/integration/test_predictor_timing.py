"""The loop's timing rule, checked on scenarios: no predictor reads the tremor sample that
the plant integrates in the same step.

The plant holds its tremor input over each step, and the controller's first stage uses
the predictor's first forecast, so a predictor that reads the very sample the plant is
about to integrate cancels it perfectly and every predictor looks perfect. The checks
below work on a loaded scenario (``orchestrator.scenario.load_scenario``) and go by the
signal contract's variable names, not by FMU names, so a swapped-in predictor or source
is checked too:

* ``timing_problems``: a predictor's tremor input (``tau_tremor_obs_rud``, ``tau_tremor_obs_fe``) must
  not come from the true tremor (an output named ``tau_tremor_*``, or any output that also
  feeds some instance's ``tau_tremor_*`` input), nor from an observed ``tau_tremor_obs_*``
  output whose ``tremor_delay`` is 0 or unknown. The trace goes upstream through outputs
  with direct feedthrough (in Gauss-Seidel order they pass on the same step's sample) and
  stops at outputs without (those are at least one step old).
* ``wiring_problems``: a predictor fed by ``tau_tremor_obs_*`` must be told the same
  ``tremor_delay`` as the source (else its forecasts are for the wrong times); an
  ``oracle`` predictor must read every ``tau_tremor_future_*`` input from a source with
  ``oracle_preview`` on (else it sees zeros).

Both are parametrised over ``orchestrator.scenario.shipped_scenarios()`` (none are shipped
yet: those tests are then reported as skipped) and exercised on scenarios written here.
Import them to check any other scenario.
"""
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.scenario import Connection, FmuInstance, FmuInterface, Scenario, Variable
from tremorsim.catalog import shipped_scenarios
from tremorsim.run import load_scenario

H = 0.005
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


def timing_problems(scenario: Scenario) -> list[str]:
    """Every way a predictor of ``scenario`` reads the tremor sample the plant integrates
    in the same step (empty: none)."""
    plant_feeders = {(c.source, c.output) for c in scenario.connections if c.input in TRUE_TREMOR}
    problems = []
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
                        problems.append(f"{where}, whose sensor delay is unknown ({source_name} has no "
                                        f"tremor_delay)")
                    elif delay == 0:
                        problems.append(f"{where} with {source_name}.tremor_delay = 0: the sample the plant "
                                        f"integrates over the same step; use a delay of at least one step")
    return problems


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
    return problems


def hold_problems(scenario: Scenario) -> list[str]:
    """A controller fed a tremor forecast (``pred_tremor_*``) that assumes another
    ``tremor_hold`` than the plant integrating the true tremor (``tau_tremor_*``): its
    prediction would carry the tremor half a step early or late."""
    def holds(input_prefix):
        return [(inst.name, parameter(inst, "tremor_hold")) for inst in scenario.instances
                if parameter(inst, "tremor_hold") is not None
                and any(_feeder(scenario, inst.name, var.name) for var in inst.interface.inputs()
                        if var.name.startswith(input_prefix))]
    return [f"{controller}.tremor_hold = {assumed!r} but {plant}.tremor_hold = {applied!r}: set both alike"
            for controller, assumed in holds("pred_tremor_") for plant, applied in holds("tau_tremor_")
            if assumed != applied]


@pytest.mark.parametrize("name", [name for name, _ in shipped_scenarios()])
def test_no_shipped_scenario_lets_the_predictor_read_the_sample_the_plant_integrates(name):
    scenario = load_scenario(name)
    assert timing_problems(scenario) == []
    assert wiring_problems(scenario) == []
    assert hold_problems(scenario) == []


# --- the checks on scenarios written here ------------------------------------------------

@pytest.fixture(scope="module")
def loop_fmus(project_fmu):
    return {name: project_fmu(name) for name in ("TremorSource", "TremorPredictor", "WristPlant", "MPCController")}


def write(tmp_path, loop_fmus, source="", predictor="", tremor_from="tau_tremor_obs_*", extra="", record="",
          name="loop"):
    """Source -> plant (true tremor) and source -> predictor (``tremor_from``), loaded."""
    path = Path(tmp_path) / f"{name}.toml"
    path.write_text(textwrap.dedent(f"""
        name = "{name}"
        stop_time = 0.5
        seed = 3
        {record}
        [fmus.source]
        fmu = "{loop_fmus['TremorSource']}"
        parameters = {{ {source} }}
        [fmus.predictor]
        fmu = "{loop_fmus['TremorPredictor']}"
        parameters = {{ {predictor} }}
        [fmus.plant]
        fmu = "{loop_fmus['WristPlant']}"
        parameters = {{ hand_preset = "mannequin" }}
        [[connections]]
        from = "source.tau_tremor_*"
        to = "plant.tau_tremor_*"
        [[connections]]
        from = "source.{tremor_from}"
        to = "predictor.tau_tremor_obs_*"
        {extra}
        """))
    return load_scenario(path)


ORACLE_CONNECTION = """
        [[connections]]
        from = "source.tau_tremor_future_*"
        to = "predictor.tau_tremor_future_*"
"""


@pytest.mark.parametrize("options", [
    {"predictor": 'backend = "hold", tremor_delay = 0.005'},
    {"source": "tremor_delay = 0.02, tremor_noise = 0.01", "predictor": "tremor_delay = 0.02"},
    {"source": "oracle_preview = true", "predictor": 'backend = "oracle", tremor_delay = 0.005',
     "extra": ORACLE_CONNECTION},
], ids=["hold", "bmflc-20ms", "oracle"])
def test_a_loop_reading_the_observed_tremor_passes(tmp_path, loop_fmus, options):
    scenario = write(tmp_path, loop_fmus, **options)
    assert timing_problems(scenario) == [] and wiring_problems(scenario) == []


@pytest.mark.parametrize("options,check,problems", [
    ({"tremor_from": "tau_tremor_*"}, timing_problems,
     [f"predictor.tau_tremor_obs_{a} reads source.tau_tremor_{a}: the true tremor, the sample the plant integrates over "
      "the same step; connect the observed tremor (TremorSource tau_tremor_obs_*) instead" for a in ("rud", "fe")]),
    ({"source": "tremor_delay = 0.0"}, timing_problems,
     [f"predictor.tau_tremor_obs_{a} reads source.tau_tremor_obs_{a} with source.tremor_delay = 0: the sample the plant "
      "integrates over the same step; use a delay of at least one step" for a in ("rud", "fe")]),
    ({"source": "tremor_delay = 0.02"}, wiring_problems,
     ["predictor.tremor_delay = 0.005 s but source.tremor_delay = 0.02 s: the forecasts would be for the wrong "
      "times; set both alike"] * 2),
    ({"predictor": 'backend = "oracle", tremor_delay = 0.005', "extra": ORACLE_CONNECTION}, wiring_problems,
     ["predictor.tau_tremor_future_rud[1] (backend oracle) is not fed by a tremor source with oracle_preview = "
      "true"]),
], ids=["true-tremor", "zero-delay", "delay-mismatch", "oracle-without-preview"])
def test_a_loop_that_leaks_or_mislabels_the_tremor_fails(tmp_path, loop_fmus, options, check, problems):
    assert check(write(tmp_path, loop_fmus, **options)) == problems


@pytest.mark.parametrize("controller_hold,problems", [
    ("zero_order", []),
    ("first_order", ["controller.tremor_hold = 'first_order' but plant.tremor_hold = 'zero_order': set both alike"]),
])
def test_a_controller_must_hold_the_tremor_as_the_plant_does(tmp_path, loop_fmus, controller_hold, problems):
    controller = f"""
        [fmus.controller]
        fmu = "{loop_fmus['MPCController']}"
        parameters = {{ tremor_hold = "{controller_hold}" }}
        [[connections]]
        from = "predictor.pred_tremor_*"
        to = "controller.pred_tremor_*"
"""
    assert hold_problems(write(tmp_path, loop_fmus, extra=controller)) == problems


def test_the_trace_goes_through_feedthrough_relays_and_stops_at_a_step_delay():
    """A relay between source and predictor: with direct feedthrough it passes the same
    step's sample (flagged), without it the sample is one step old (not flagged)."""
    def var(name, causality, feedthrough=False):
        return Variable(name=name, value_reference=0, causality=causality, type="Real", unit="N.m", start="0.0",
                        feedthrough=feedthrough)

    def instance(name, *variables):
        interface = FmuInterface(path=Path(f"{name}.fmu"), model_name=name, fmi_version="2.0", guid="",
                                 model_identifier=name, variables={v.name: v for v in variables})
        return FmuInstance(name=name, source=name, interface=interface, parameters={})

    def scenario(relay_feedthrough):
        source = instance("source", var("tau_tremor_rud", "output"), var("tau_tremor_fe", "output"))
        relay = instance("relay", var("u_rud", "input"), var("u_fe", "input"),
                         var("y_rud", "output", relay_feedthrough), var("y_fe", "output", relay_feedthrough))
        predictor = instance("predictor", var("tau_tremor_obs_rud", "input"), var("tau_tremor_obs_fe", "input"))
        connections = [Connection("source", f"tau_tremor_{a}", "relay", f"u_{a}") for a in ("rud", "fe")]
        connections += [Connection("relay", f"y_{a}", "predictor", f"tau_tremor_obs_{a}") for a in ("rud", "fe")]
        return Scenario(name="relay", description="", start_time=0.0, stop_time=1.0, step_size=H, seed=0,
                        algorithm="gauss-seidel", instances=(source, relay, predictor),
                        connections=tuple(connections), record=())

    flagged = timing_problems(scenario(relay_feedthrough=True))
    assert len(flagged) == 4  # each predictor input reaches both true tremor outputs through the relay
    assert flagged[0].startswith("predictor.tau_tremor_obs_rud reads source.tau_tremor_rud: the true tremor")
    assert timing_problems(scenario(relay_feedthrough=False)) == []


def test_in_the_run_the_predictor_sees_the_sample_the_plant_integrated_one_step_earlier(tmp_path, loop_fmus):
    """The hold predictor under the master: its forecast at step k is the tremor torque the
    plant integrated over step k - 1, never the one of step k; with tremor_delay = 0 it
    is the one of step k, and the run log says so."""
    from orchestrator.master import CoSimulation
    from orchestrator.recorder import load_run

    record = ('record = ["source.tau_tremor_rud", "source.tau_tremor_fe", "predictor.pred_tremor_fe[1]", '
              '"predictor.pred_tremor_rud[20]"]')
    for delay, lag in ((0.005, 1), (0.0, 0)):
        scenario = write(tmp_path, loop_fmus, source=f"tremor_delay = {delay}",
                         predictor=f'backend = "hold", tremor_delay = {delay}', record=record, name=f"hold_{lag}")
        out = tmp_path / f"run_{lag}"
        with CoSimulation(scenario, out) as cosim:
            cosim.run(progress=False)
        run = load_run(out)
        plant_fe, plant_rud = run["source.tau_tremor_fe"], run["source.tau_tremor_rud"]
        n = len(plant_fe)
        assert_allclose(run["predictor.pred_tremor_fe[1]"][lag:], plant_fe[:n - lag], atol=1e-13)
        assert_allclose(run["predictor.pred_tremor_rud[20]"][lag:], plant_rud[:n - lag], atol=1e-13)
        assert np.max(np.abs(np.diff(plant_fe))) > 1e-3  # so a lag of one step is visible
        warned = "tremor_delay = 0: tau_tremor_obs_* is the very sample" in (out / "run.log").read_text()
        assert warned == (delay == 0.0)
        assert (timing_problems(scenario) == []) == (delay > 0)
