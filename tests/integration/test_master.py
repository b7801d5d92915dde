"""Integration tests of the co-simulation master with built FMUs."""
import json
import pickle
import textwrap
import time

import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.master import CoSimulation, CosimulationError, CosimulationFailed, gauss_seidel_order
from orchestrator.pacing import RealtimeOptions
from orchestrator.recorder import load_run
from orchestrator.run import run_scenario
from orchestrator.scenario import ScenarioError, load_scenario
from plant_exudyn import PlantSettings, WristPlantSimulator
from tests.cosim_test_fmus.facades import PdLaw

H = 0.005
PD = dict(kp=5.0, kd=0.3, tau_ff_fe=0.19)


def write_scenario(tmp_path, text: str, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def pd_loop(tmp_path, wristplant_fmu, test_fmu):
    def make(algorithm="gauss-seidel", stop_time=2.0):
        return write_scenario(tmp_path, f"""
            name = "pd_loop"
            stop_time = {stop_time}
            algorithm = "{algorithm}"
            [fmus.plant]
            fmu = "{wristplant_fmu}"
            parameters = {{ hand_preset = "mannequin", q0_fe = 0.3, q0_rud = -0.1 }}
            [fmus.controller]
            fmu = "{test_fmu('TestPdController')}"
            parameters = {{ kp = {PD['kp']}, kd = {PD['kd']}, tau_ff_fe = {PD['tau_ff_fe']} }}
            [[connections]]
            from = "plant.*"
            to = "controller.*"
            [[connections]]
            from = "controller.*"
            to = "plant.*"
            """, f"pd_{algorithm}.toml")
    return make


def plain_loop(n_steps):
    """The same cores in a plain Python loop: u_k from the state at t_k, held over the step."""
    plant = WristPlantSimulator(PlantSettings(hand_preset="mannequin", q0_fe=0.3, q0_rud=-0.1))
    law = PdLaw(PD["kp"], PD["kd"], (0.0, 0.0), (0.0, PD["tau_ff_fe"]))
    states, commands = [], []
    state = plant.state
    for _ in range(n_steps):
        states.append(state)
        commands.append(law.make_step(plant.time, state))
        state = plant.make_step(plant.time + H, commands[-1])
    return np.array(states), np.array(commands)


def test_gauss_seidel_closed_loop_equals_a_plain_loop(pd_loop):
    scenario = load_scenario(pd_loop())
    assert gauss_seidel_order(scenario) == ["controller", "plant"]
    with CoSimulation(scenario) as cosim:
        result = cosim.run(progress=False)
    columns = result.columns
    states, commands = plain_loop(scenario.n_steps)
    recorded_state = result.rows[:, [columns.index(f"plant.{n}") for n in ("q_rud", "q_fe", "dq_rud", "dq_fe")]]
    recorded_u = result.rows[:, [columns.index(f"controller.tau_exo_{a}") for a in ("rud", "fe")]]
    assert np.max(np.abs(recorded_state - states)) < 1e-10
    assert np.max(np.abs(recorded_u - commands)) < 1e-10
    assert_allclose(result.rows[:, 0], H * np.arange(scenario.n_steps), rtol=0, atol=1e-12)


def test_jacobi_feeds_the_previous_step_values(pd_loop):
    scenario = load_scenario(pd_loop("jacobi"))
    with CoSimulation(scenario) as cosim:
        result = cosim.run(progress=False)
    columns = result.columns
    u = result.rows[:, [columns.index(f"controller.tau_exo_{a}") for a in ("rud", "fe")]]
    states = result.rows[:, [columns.index(f"plant.{n}") for n in ("q_rud", "q_fe", "dq_rud", "dq_fe")]]
    law = PdLaw(PD["kp"], PD["kd"], (0.0, 0.0), (0.0, PD["tau_ff_fe"]))
    # the command applied over step k was computed from the state at t_(k-1)
    expected = np.array([law.make_step((k - 1) * H, states[k - 1]) for k in range(1, len(states))])
    assert_allclose(u[1:], expected, rtol=0, atol=1e-12)


def test_recorded_run_is_complete_and_described(tmp_path, pd_loop):
    out = tmp_path / "run"
    result = run_scenario(pd_loop(stop_time=1.0), out, progress=False)
    assert result.completed and result.steps_done == 200
    run = load_run(out)
    assert run.finished and len(run.time) == 200
    assert {"plant.q_fe", "controller.tau_exo_fe", "plant.dostep_time", "controller.dostep_time",
            "master.step_time"} <= set(run.signals)
    assert np.all(run["plant.dostep_time"] > 0)
    meta = json.loads((out / "run.json").read_text())
    assert meta["completed"] and meta["steps_done"] == 200 and meta["order"] == ["controller", "plant"]
    assert len(meta["fmus"]["plant"]["sha256"]) == 64
    assert meta["versions"]["fmpy"] and meta["seed"] == 0
    # the versions of what the FMUs declare (resources/requirements.txt), as installed here
    from importlib.metadata import version
    assert meta["versions"]["exudyn"] == version("exudyn") and "torch" not in meta["versions"]
    assert any("tau_tremor_rud" in note for note in meta["notes"])  # unconnected inputs listed
    assert "unconnected input(s)" in (out / "run.log").read_text()
    assert not (out / "results.journal").exists()


def test_failing_fmu_stops_the_run_and_keeps_every_step_before(tmp_path, wristplant_fmu, test_fmu):
    path = write_scenario(tmp_path, f"""
        stop_time = 2.0
        [fmus.plant]
        fmu = "{wristplant_fmu}"
        [fmus.breaker]
        fmu = "{test_fmu('TestFailing')}"
        parameters = {{ fail_time = 1.0 }}
        """)
    out = tmp_path / "failed"
    with pytest.raises(CosimulationFailed) as info:
        run_scenario(path, out, progress=False)
    message = str(info.value)
    assert "breaker: fmi2DoStep returned fmi2Error at t = 1 s" in message
    assert "deliberate failure at t = 1 s" in message  # the FMU's own log line
    run = load_run(out)
    assert_allclose(run.time, H * np.arange(200), atol=1e-12)  # every step before t = 1 s
    meta = json.loads((out / "run.json").read_text())
    assert not meta["completed"] and "breaker" in meta["failure"]
    # a worker process hands the failure to its parent pickled: it must arrive whole
    copy = pickle.loads(pickle.dumps(info.value))
    assert str(copy) == message and copy.result.completed == info.value.result.completed
    cause = CosimulationError("breaker", "fmi2DoStep", 1.0, 3, ["deliberate failure"])
    assert str(pickle.loads(pickle.dumps(cause))) == str(cause)


def test_realtime_pacing_keeps_the_schedule_and_leaves_the_results_alone(tmp_path, pd_loop, capsys):
    """Against expectations from outside the pacer: the paced run records the unpaced run's
    values bit for bit; a clock around the call sees the 100 steps of 5 ms at x5 take at
    least 100 ms after the warm-up; with a period (50 ns) far below any step's work, every
    step misses its deadline and no step is later than the whole loop lasted."""
    from tremorsim.cli import main

    scenario = pd_loop(stop_time=0.5)
    run_scenario(scenario, tmp_path / "free", progress=False)
    start = time.perf_counter()
    result = run_scenario(scenario, tmp_path / "rt", realtime=5.0, progress=False)
    outside = time.perf_counter() - start
    paced, free = load_run(tmp_path / "rt"), load_run(tmp_path / "free")
    for name in ("plant.q_rud", "plant.q_fe", "plant.dq_fe", "controller.tau_exo_fe"):
        assert np.array_equal(paced[name], free[name]), name
    report = result.realtime
    assert report.steps == len(free.time) == 100
    assert outside >= report.warmup + 100 * H / 5.0
    saved = json.loads((tmp_path / "rt" / "run.json").read_text())["realtime"]
    assert saved["deadline_misses"] == report.deadline_misses and "lateness" in saved["definitions"]

    for catch_up in ("skip", "run-late"):
        start = time.perf_counter()
        with CoSimulation(load_scenario(pd_loop(stop_time=0.1))) as cosim:
            overloaded = cosim.run(realtime=RealtimeOptions(1e5, catch_up), progress=False).realtime
        loop = time.perf_counter() - start - overloaded.warmup
        assert overloaded.deadline_misses == overloaded.steps == 20, catch_up
        assert 0 < overloaded.lateness["max"] <= loop, catch_up

    assert main(["run", str(pd_loop(stop_time=0.1)), "--out", str(tmp_path / "q"), "--realtime", "4",
                 "--quiet", "--catch-up", "run-late", "--wait", "spin"]) == 0
    out = capsys.readouterr().out
    assert "real time x4 (catch-up: run-late)" in out and "lateness (end of step - its deadline" in out
    assert "wake-up jitter" in out and "step time" in out and "waits for each release by spinning" in out
    assert main(["run", str(pd_loop(stop_time=0.1)), "--wait", "spin"]) == 2   # not paced: refused
    assert "apply to a paced run: add --realtime" in capsys.readouterr().err


@pytest.mark.parametrize("factor", ["0", "-2", "nan"])
def test_a_realtime_factor_that_is_not_positive_is_refused(factor, capsys):
    from tremorsim.cli import main

    with pytest.raises(SystemExit):
        main(["run", "pd_posture", "--realtime", factor])
    assert f"must be > 0, got {factor}" in capsys.readouterr().err


# --- malformed scenarios: each with the message it must print ----------------------------

MALFORMED = [
    ("unknown top-level key", 'stop_time = 1.0\nduration = 3\n[fmus.plant]\nfmu = "{plant}"\n',
     "unknown key 'duration'"),
    ("missing stop time", '[fmus.plant]\nfmu = "{plant}"\n', "stop_time is required (s)"),
    ("non-positive step", 'stop_time = 1.0\nstep_size = 0.0\n[fmus.plant]\nfmu = "{plant}"\n',
     "step_size must be > 0 s, got 0.0"),
    ("stop not a whole number of steps", 'stop_time = 1.0025\n[fmus.plant]\nfmu = "{plant}"\n',
     "must be a whole number of steps of 0.005 s"),
    ("unknown algorithm", 'stop_time = 1.0\nalgorithm = "rk4"\n[fmus.plant]\nfmu = "{plant}"\n',
     "algorithm must be one of gauss-seidel, jacobi, got 'rk4'"),
    ("missing FMU file", 'stop_time = 1.0\n[fmus.plant]\nfmu = "nowhere/Missing.fmu"\n',
     "no such FMU file"),
    ("a name without a catalogue", 'stop_time = 1.0\n[fmus.plant]\nfmu = "WristPlant"\n',
     "'WristPlant' is not a path to an .fmu file (no FMU catalogue resolves names here)"),
    ("unknown parameter", 'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\nparameters = {{ mass_scal = 2.0 }}\n',
     "WristPlant has no variable 'mass_scal' (did you mean mass_scale?)"),
    ("parameter type mismatch", 'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\nparameters = {{ hand_preset = 3 }}\n',
     "hand_preset is String, got int 3"),
    ("setting an output", 'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\nparameters = {{ q_fe = 0.1 }}\n',
     "q_fe is an output, only parameters and inputs can be set"),
    ("unknown instance in a connection",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[[connections]]\nfrom = "ctrl.tau_exo_fe"\nto = "plant.tau_exo_fe"\n',
     "no FMU instance 'ctrl'"),
    ("unknown variable in a connection",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[fmus.pd]\nfmu = "{pd}"\n'
     '[[connections]]\nfrom = "pd.tau_exo_flex"\nto = "plant.tau_exo_fe"\n',
     "pd (TestPdController) has no variable 'tau_exo_flex' (did you mean tau_exo_fe"),
    ("wrong causality",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[fmus.pd]\nfmu = "{pd}"\n'
     '[[connections]]\nfrom = "plant.tau_exo_fe"\nto = "pd.q_fe"\n',
     "plant.tau_exo_fe is an input, not an output"),
    ("unit mismatch",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[fmus.pd]\nfmu = "{pd}"\n'
     '[[connections]]\nfrom = "plant.dq_fe"\nto = "pd.q_fe"\n',
     "unit mismatch, rad/s output into rad input"),
    ("input fed twice",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[fmus.pd]\nfmu = "{pd}"\n'
     '[[connections]]\nfrom = "plant.q_fe"\nto = "pd.q_fe"\n[[connections]]\nfrom = "plant.q_rud"\nto = "pd.q_fe"\n',
     "input pd.q_fe is fed twice: by plant.q_fe and by plant.q_rud"),
    ("input fed by a connection and a constant",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\nparameters = {{ tau_exo_fe = 0.2 }}\n[fmus.pd]\nfmu = "{pd}"\n'
     '[[connections]]\nfrom = "pd.tau_exo_fe"\nto = "plant.tau_exo_fe"\n',
     "input plant.tau_exo_fe is fed twice: by pd.tau_exo_fe and by a constant in its parameters"),
    ("interface lacks what a wildcard needs",
     'stop_time = 1.0\n[fmus.plant]\nfmu = "{plant}"\n[fmus.gain]\nfmu = "{gain}"\n'
     '[[connections]]\nfrom = "plant.*"\nto = "gain.*"\n',
     "the pattern connects nothing (outputs matched: 12, none has a matching input in gain)"),
    ("record matches nothing",
     'stop_time = 1.0\nrecord = ["plant.angle*"]\n[fmus.plant]\nfmu = "{plant}"\n',
     "record: 'plant.angle*' matches no Real, Integer or Boolean output"),
]


@pytest.mark.parametrize("case,text,message", MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_scenario_is_rejected_with_its_message(tmp_path, wristplant_fmu, test_fmu, case, text, message):
    path = write_scenario(tmp_path, text.format(plant=wristplant_fmu, pd=test_fmu("TestPdController"),
                                                gain=test_fmu("TestGain")))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert message in str(info.value)


def test_the_project_catalogue_names_its_fmus_and_refuses_others(tmp_path):
    from tremorsim.run import load_scenario as load_project_scenario

    path = write_scenario(tmp_path, 'stop_time = 1.0\n[fmus.plant]\nfmu = "WristPlantt"\n')
    with pytest.raises(ScenarioError, match="unknown FMU 'WristPlantt'; this project builds: WristPlant, "):
        load_project_scenario(path)


def test_every_problem_is_listed_at_once(tmp_path, wristplant_fmu):
    path = write_scenario(tmp_path, f"""
        stop_time = -1.0
        algorithm = "rk4"
        [fmus.plant]
        fmu = "{wristplant_fmu}"
        parameters = {{ mass_scal = 2.0, q_fe = 0.1 }}
        """)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert len(info.value.problems) == 4


def test_ssp_export_is_valid_and_runs_back_identically(tmp_path, pd_loop):
    from fmpy.ssp.ssd import read_ssd

    from orchestrator.ssp import export_ssp

    scenario = load_scenario(pd_loop(stop_time=1.0))
    archive = export_ssp(scenario, tmp_path / "pd_loop.ssp")
    ssd = read_ssd(str(archive), validate=True)  # against the SSP 1.0 schema
    assert sorted(e.name for e in ssd.system.elements) == ["controller", "plant"]
    assert len(ssd.system.connections) == len(scenario.connections)
    direct = run_scenario(pd_loop(stop_time=1.0), tmp_path / "direct", progress=False)
    via_ssp = run_scenario(archive, tmp_path / "via_ssp", progress=False)
    assert direct.steps_done == via_ssp.steps_done == 200
    a, b = load_run(tmp_path / "direct"), load_run(tmp_path / "via_ssp")
    for name in ("plant.q_rud", "plant.q_fe", "plant.dq_fe", "controller.tau_exo_fe"):
        assert_allclose(b[name], a[name], rtol=0, atol=0)  # identical, bit for bit


def test_integer_and_boolean_outputs_are_recorded(tmp_path, test_fmu):
    path = write_scenario(tmp_path, f"""
        stop_time = 0.05
        [fmus.gain]
        fmu = "{test_fmu('TestGain')}"
        parameters = {{ k = -2.0, u = 0.5 }}
        """)
    run_scenario(path, tmp_path / "out", progress=False)
    run = load_run(tmp_path / "out")
    assert_allclose(run["gain.y"], [-1.0] * 10)        # feedthrough: computed on get at t_k
    assert_allclose(run["gain.steps"], np.arange(10))  # not feedthrough: the value at t_k
    assert_allclose(run["gain.negative"], [1.0] * 10)


def test_fmi3_and_fmi2_fmus_run_together(tmp_path, test_fmu):
    path = write_scenario(tmp_path, f"""
        stop_time = 0.05
        [fmus.first]
        fmu = "{test_fmu('TestGain')}"
        parameters = {{ k = 3.0, u = 0.5 }}
        [fmus.second]
        fmu = "{test_fmu('TestFmi3Gain')}"
        parameters = {{ k = -2.0 }}
        [[connections]]
        from = "first.y"
        to = "second.u"
        """)
    scenario = load_scenario(path)
    assert scenario.instance("second").interface.fmi_version.startswith("3.")
    assert gauss_seidel_order(scenario) == ["first", "second"]
    run_scenario(path, tmp_path / "out", progress=False)
    run = load_run(tmp_path / "out")
    assert_allclose(run["first.y"], 1.5)
    assert_allclose(run["second.y"], -3.0)  # fresh within the step: y is computed from u
