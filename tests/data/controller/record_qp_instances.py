"""Record the controller's regression data: ``python -m tests.data.controller.record_qp_instances``.

Writes ``qp_instances.npz`` (below) and ``closed_loop_tracking.npz``, the 20 s closed loop
``run_closed_loop`` (default settings, PIQP-direct) that tests/unit/test_controller_closed_loop.py
also runs. Imports no test.

Each instance is one controller input (state, last command, reference preview, predicted
tremor preview) taken from closed loops of the controller core with the Exudyn plant core,
in four scenarios chosen so that every kind of bound is active somewhere:

* ``tracking``: the authors' quasi-periodic reference (seed 1), no tremor;
* ``range_of_motion``: an FE reference of 1.6 rad amplitude and a RUD one towards -1 rad
  (state bounds active, slacks possibly nonzero);
* ``torque_limits``: a square-wave reference (steps of 0.8-1.2 rad) with a weak actuator (torque
  limits of 0.6 N*m about RUD and 1 N*m about FE, active);
* ``tremor_fast``: a 1 Hz reference of 0.9 rad (rate bounds active) with a 3-6 Hz tremor
  torque of about 1 N*m in the plant and in the preview.

Stored with each scenario's settings overrides (JSON) and the PIQP-direct solution (first
input and whole plan), so the tests compare the QP paths with each other and with this
record.
"""
import json
from pathlib import Path

import numpy as np

from controller_fmu import ControllerSettings, MpcCore, make_controller
from plant_exudyn import PlantSettings, WristPlantSimulator
from tremor_sources.harmonics import HarmonicSignal, quasi_periodic_reference

H, N = 0.005, 20
OUT = Path(__file__).with_name("qp_instances.npz")
CLOSED_LOOP_OUT = Path(__file__).with_name("closed_loop_tracking.npz")
# the instances are recorded on the serial wrist (plant and nominal model): they are inputs for
# comparing the QP paths, whose answers do not depend on which wrist produced them
SERIAL = {"nominal_wrist_kinematics": "serial"}
SCENARIO_SETTINGS = {"tracking": SERIAL, "range_of_motion": SERIAL, "tremor_fast": SERIAL,
                     "torque_limits": {"tau_rud_min": -0.6, "tau_rud_max": 0.6,
                                       "tau_fe_min": -1.0, "tau_fe_max": 1.0, **SERIAL}}


def sine(amplitude, frequency, offset=0.0):
    w = 2.0 * np.pi * frequency
    return (lambda t: offset + amplitude * np.sin(w * t)), (lambda t: amplitude * w * np.cos(w * t))


def square_reference(t):
    """[RUD, FE] switching between [-0.5, 0.6] and [0.3, -0.6] rad every 0.4 s."""
    first_half = (np.asarray(t) % 0.8 < 0.4)[..., None]
    return np.where(first_half, [-0.5, 0.6], [0.3, -0.6])


def scenario_references():
    qp = quasi_periodic_reference(seed=1)
    fe, dfe = sine(1.6, 0.5)
    rud, drud = sine(0.6, 0.4, -0.4)
    fast_fe, fast_dfe = sine(0.9, 1.0)
    fast_rud, fast_drud = sine(0.35, 1.0, -0.15)
    return {
        "tracking": (lambda t: qp.value(t), lambda t: qp.rate(t), None),
        "range_of_motion": (lambda t: np.stack([rud(t), fe(t)], -1),
                            lambda t: np.stack([drud(t), dfe(t)], -1), None),
        "torque_limits": (square_reference, lambda t: np.zeros(np.shape(t) + (2,)), None),
        "tremor_fast": (lambda t: np.stack([fast_rud(t), fast_fe(t)], -1),
                        lambda t: np.stack([fast_drud(t), fast_dfe(t)], -1),
                        HarmonicSignal.random(np.arange(3.0, 6.01, 0.5), 0.6, seed=7)),
    }


def record(samples_per_scenario=55, steps=400):
    rng = np.random.default_rng(2026)
    rows = {k: [] for k in ("scenario", "x0", "u_last", "reference", "tremor", "u0", "u_plan")}
    for index, (name, (value, rate, tremor)) in enumerate(scenario_references().items()):
        controller = MpcCore(ControllerSettings(solver="piqp", time_budget=10.0,
                                                      **SCENARIO_SETTINGS.get(name, {})))
        q0 = value(0.0)
        plant = WristPlantSimulator(PlantSettings(wrist_kinematics="serial", q0_rud=float(q0[0]),
                                                  q0_fe=float(q0[1])))
        picked = set(rng.choice(steps, samples_per_scenario, replace=False).tolist())
        x = plant.state
        for k in range(steps):
            t = k * H
            times = t + H * np.arange(1, N + 1)
            reference = np.hstack([value(times), rate(times)])
            tremor_preview = np.zeros((N, 2)) if tremor is None else tremor.value(times)
            u_last = controller.command.last.copy()
            step = controller.make_step(plant.time, x, reference, tremor_preview)
            if k in picked:
                rows["scenario"].append(index)
                rows["x0"].append(x)
                rows["u_last"].append(u_last)
                rows["reference"].append(reference)
                rows["tremor"].append(tremor_preview)
                rows["u0"].append(step.u)
                rows["u_plan"].append(step.plan.u)
            tau_tremor = (0.0, 0.0) if tremor is None else tremor.value(t)
            x = plant.make_step(plant.time + H, step.u, tau_tremor)
    names = list(scenario_references())
    np.savez_compressed(OUT, scenario_names=np.array(names),
                        scenario_settings=np.array([json.dumps(SCENARIO_SETTINGS.get(n, {})) for n in names]),
                        **{k: np.array(v) for k, v in rows.items()})
    print(f"{OUT}: {len(rows['x0'])} instances")


def run_closed_loop(seconds=20.0, seed=1, plant_preset="cad", **controller_options):
    """Returns times t_k+1, states x_k+1, references r(t_k+1), commands u_k and statuses."""
    from plant_exudyn import PlantSettings, WristPlantSimulator

    settings = ControllerSettings(**{"time_budget": 10.0, **controller_options})
    controller = make_controller(settings)
    reference = quasi_periodic_reference(seed)
    q0 = reference.value(0.0)
    plant = WristPlantSimulator(PlantSettings(hand_preset=plant_preset, q0_rud=float(q0[0]),
                                              q0_fe=float(q0[1])))
    x = plant.state
    steps = int(round(seconds / H))
    times = H * np.arange(1, steps + 1)
    states, commands, statuses = [], [], []
    for k in range(steps):
        preview_times = k * H + H * np.arange(1, N + 1)
        preview = np.hstack([reference.value(preview_times), reference.rate(preview_times)])
        step = controller.make_step(plant.time, x, preview)
        x = plant.make_step(plant.time + H, step.u)
        states.append(x)
        commands.append(step.u)
        statuses.append(int(step.status))
    refs = np.hstack([reference.value(times), reference.rate(times)])
    return times, np.array(states), refs, np.array(commands), np.array(statuses), settings


def record_closed_loop():
    times, states, _, commands, _, _ = run_closed_loop(solver="piqp")
    np.savez_compressed(CLOSED_LOOP_OUT, angles=states[:, :2], commands=commands)
    print(f"{CLOSED_LOOP_OUT}: {len(times)} samples")


if __name__ == "__main__":
    record()
    record_closed_loop()
