"""The shipped scenarios under the master: they load, and they do what they claim."""
import numpy as np
import pytest
from numpy.testing import assert_allclose

from orchestrator.recorder import load_run
from tremorsim.run import run_scenario
from orchestrator.scenario import compact_names
from tremorsim.catalog import shipped_scenarios
from tremorsim.metrics import run_limits
from tremorsim.run import load_scenario

H = 0.005


@pytest.mark.parametrize("name", [n for n, _ in shipped_scenarios()])
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(name)
    assert scenario.connections and scenario.n_steps > 0


def test_pd_posture_brings_the_hand_back(tmp_path):
    run_scenario("pd_posture", tmp_path, progress=False)
    run = load_run(tmp_path)
    start = np.hypot(run["plant.q_rud"][0], run["plant.q_fe"][0])
    end = np.hypot(run["plant.q_rud"][-1], run["plant.q_fe"][-1])
    assert end < 0.15 * start  # the weak PD (kp = kd = 0.1) with gravity feed-forward


def plain_mpc_loop(n_steps: int, seed: int):
    """The same cores as mpc_tracking in a plain Python loop, from the zero state."""
    from controller_fmu import ControllerSettings, make_controller
    from plant_exudyn import PlantSettings, WristPlantSimulator
    from tremor_sources.harmonics import quasi_periodic_reference

    controller = make_controller(ControllerSettings(mode="mpc", nominal_preset="cad", time_budget=10.0))
    reference = quasi_periodic_reference(seed)
    plant = WristPlantSimulator(PlantSettings(hand_preset="cad"))
    state, states, commands = plant.state, [], []
    for k in range(n_steps):
        times = H * (k + np.arange(1, 21))
        step = controller.make_step(plant.time, state, np.hstack([reference.value(times), reference.rate(times)]))
        states.append(state)
        commands.append(step.u)
        state = plant.make_step(plant.time + H, step.u)
    return np.array(states), np.array(commands)


def test_mpc_tracking_meets_the_thesis_bounds_and_equals_the_plain_loop(tmp_path):
    """Thesis Fig. 3.4 under the master: tracking RMS <= 0.005 rad per axis after the first
    second, max <= 0.05 rad, no command outside the torque limits, no fallback; and the
    recorded run equals the same cores called in a plain loop (the master adds neither
    delay nor error)."""
    scenario = load_scenario("mpc_tracking")
    run_scenario("mpc_tracking", tmp_path, progress=False)
    run = load_run(tmp_path)
    after = run.time >= 1.0
    for axis in ("rud", "fe"):
        error = (run[f"reference.ref_q_{axis}"] - run[f"plant.q_{axis}"])[after]
        assert np.sqrt(np.mean(error ** 2)) <= 0.005
        assert np.max(np.abs(error)) <= 0.05
    _, limits = run_limits(run)
    for axis, (low, high) in limits.items():
        assert np.all((low <= run[f"controller.tau_exo_{axis}"]) & (run[f"controller.tau_exo_{axis}"] <= high))
    u_rud, u_fe = run["controller.tau_exo_rud"], run["controller.tau_exo_fe"]
    assert not np.any(run["controller.fallback_active"])
    # The reference FMU forms its preview times as t + j*h, the plain loop as (k + j)*h:
    # they differ in the last bit, and PIQP's interior-point iterations carry that to
    # ~1e-10 over 4000 steps (measured: 1.3e-10 rad/s at most). With a PD controller the
    # master reproduces the plain loop exactly (tests/integration/test_master.py).
    states, commands = plain_mpc_loop(scenario.n_steps, scenario.seed)
    recorded = np.column_stack([run[f"plant.{n}"] for n in ("q_rud", "q_fe", "dq_rud", "dq_fe")])
    assert np.max(np.abs(recorded - states)) < 1e-8
    assert_allclose(np.column_stack([u_rud, u_fe]), commands, rtol=0, atol=1e-8)


def test_unconnected_previews_are_listed_as_ranges():
    assert compact_names(["a", "x[1]", "x[2]", "x[3]", "y[2]", "y[5]"]) == ["a", "x[1..3]", "y[2]", "y[5]"]
