"""The loop's timing rule and the contract's wiring, checked when a scenario loads
(``tremorsim.contract_checks``, run by the project's catalogue): no predictor reads the
tremor sample that the plant integrates in the same step, a predictor is told its
sensor's delay, an oracle gets its preview, a controller holds the tremor as the plant.
"""
import textwrap
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.scenario import Connection, FmuInstance, FmuInterface, Scenario, ScenarioError, Variable
from tremorsim.catalog import shipped_scenarios
from tremorsim.contract_checks import contract_findings, timing_findings
from tremorsim.run import load_scenario

H = 0.005


@pytest.mark.parametrize("name", [name for name, _ in shipped_scenarios()])
def test_no_shipped_scenario_lets_the_predictor_read_the_sample_the_plant_integrates(name):
    scenario = load_scenario(name)   # a problem would refuse it
    assert contract_findings(scenario) == ([], []) and scenario.warnings == ()


# --- the checks on scenarios written here ------------------------------------------------

@pytest.fixture(scope="module")
def loop_fmus(project_fmu):
    return {name: project_fmu(name) for name in ("TremorSource", "TremorPredictor", "WristPlant", "MPCController")}


def write(tmp_path, loop_fmus, source="", predictor="", tremor_from="tau_tremor_obs_*", extra="", record="",
          name="loop"):
    """Source -> plant (true tremor) and source -> predictor (``tremor_from``), loaded with
    the project's catalogue (its contract checks)."""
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
    assert contract_findings(scenario) == ([], []) and scenario.warnings == ()


@pytest.mark.parametrize("options,problems", [
    ({"tremor_from": "tau_tremor_*"},
     [f"predictor.tau_tremor_obs_{a} reads source.tau_tremor_{a}: the true tremor, the sample the plant integrates over "
      "the same step; connect the observed tremor (TremorSource tau_tremor_obs_*) instead" for a in ("rud", "fe")]),
    ({"source": "tremor_delay = 0.02"},
     ["predictor.tremor_delay = 0.005 s but source.tremor_delay = 0.02 s: the forecasts would be for the wrong "
      "times; set both alike"]),  # once for the pair, not once per axis
    ({"predictor": 'backend = "oracle", tremor_delay = 0.005', "extra": ORACLE_CONNECTION},
     ["predictor.tau_tremor_future_rud[1] (backend oracle) is not fed by a tremor source with oracle_preview = "
      "true"]),
], ids=["true-tremor", "delay-mismatch", "oracle-without-preview"])
def test_a_loop_that_leaks_or_mislabels_the_tremor_is_refused_at_load(tmp_path, loop_fmus, options, problems):
    with pytest.raises(ScenarioError) as info:
        write(tmp_path, loop_fmus, **options)
    assert info.value.problems == problems


def test_a_zero_sensor_delay_loads_with_a_warning(tmp_path, loop_fmus):
    """A zero delay may be wanted (to show what it does); the scenario says so when it loads."""
    scenario = write(tmp_path, loop_fmus, source="tremor_delay = 0.0", predictor="tremor_delay = 0.0")
    assert list(scenario.warnings) == [
        f"predictor.tau_tremor_obs_{a} reads source.tau_tremor_obs_{a} with source.tremor_delay = 0: the sample the "
        "plant integrates over the same step; use a delay of at least one step" for a in ("rud", "fe")]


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
    if not problems:
        write(tmp_path, loop_fmus, extra=controller)
        return
    with pytest.raises(ScenarioError) as info:
        write(tmp_path, loop_fmus, extra=controller)
    assert info.value.problems == problems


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

    flagged, _ = timing_findings(scenario(relay_feedthrough=True))
    assert len(flagged) == 4  # each predictor input reaches both true tremor outputs through the relay
    assert flagged[0].startswith("predictor.tau_tremor_obs_rud reads source.tau_tremor_rud: the true tremor")
    assert timing_findings(scenario(relay_feedthrough=False)) == ([], [])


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
        assert (scenario.warnings == ()) == (delay > 0)
