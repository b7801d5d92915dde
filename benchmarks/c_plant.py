"""The C plant (WristPlantC.fmu) against the Exudyn plant (WristPlant.fmu) in a closed loop,
both against an independent solution of wrist_model's equations, and their step times.

    python benchmarks/c_plant.py [--scenario posture_tremor_mpc_bmflc] [--stop-time 20]
                                 [--kinematics split serial] [--exudyn-steps 2.5e-3 2.5e-4]
                                 [--json out.json]

For each wrist kinematics the scenario runs with the Exudyn plant (its generalized-alpha
step ``exo_internal_step`` for the split wrist at each value of --exudyn-steps; RK4 at
``internal_step`` for the serial wrist) and with the C plant swapped in (RK4 at
``internal_step``), the MPC's nominal model on the same kinematics. Reported per run: the
largest difference of q_rud, q_fe to the C plant's run (rad), and the median plant turn per
step (set, doStep, get through FMPy, us) with its ratio to the C plant's in the same run.

Reference: the plant inputs each run recorded (exoskeleton and tremor torques, the
tremor's slope: the first-order hold's midpoint value on every 1 ms internal step, as both
plants apply it) drive ``wrist_model.hand.HandModel.accelerations`` integrated by scipy's
DOP853 at rtol = atol = 1e-12 over each internal step, from the run's own initial state;
the largest difference of the run's angles to that solution is the plant's own error on
its own inputs (closed-loop runs drift apart when a plant's error feeds back; this does not).
"""
from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
from benchmark_cli import benchmark_parser, write_json

H = 0.005
ANGLES = ("q_rud", "q_fe")
INPUTS = ("controller.tau_exo_rud", "controller.tau_exo_fe", "tremor.tau_tremor_rud", "tremor.tau_tremor_fe",
          "tremor.dtau_tremor_rud", "tremor.dtau_tremor_fe")


def run(scenario_name: str, stop_time: float, kinematics: str, plant_parameters=None, swap=None):
    from orchestrator.master import CoSimulation
    from tremorsim.run import load_scenario

    overrides = {"stop_time": stop_time, "controller.nominal_wrist_kinematics": kinematics,
                 "plant.wrist_kinematics": kinematics}
    for name, value in (plant_parameters or {}).items():
        overrides[f"plant.{name}"] = value
    scenario = load_scenario(scenario_name, overrides, swaps={"plant": str(swap)} if swap else None)
    scenario = replace(scenario, record=tuple(dict.fromkeys((*scenario.record, *INPUTS,
                                                             "plant.q_rud", "plant.q_fe", "plant.dq_rud",
                                                             "plant.dq_fe"))))
    with CoSimulation(scenario) as cosim:
        result = cosim.run(progress=False)
    if not result.completed:
        raise RuntimeError(f"{scenario_name} ({kinematics}, swap={swap}) failed: {result.message}")
    columns = {name: i for i, name in enumerate(result.columns)}
    return {name: result.rows[:, columns[name]] for name in columns}, scenario


def reference_solution(rows, scenario, kinematics: str) -> np.ndarray:
    """The plant's angles at every step from its recorded inputs, by scipy (see the module docstring)."""
    from scipy.integrate import solve_ivp

    from plant_exudyn.settings import PlantSettings
    from wrist_model.hand import hand_preset

    parameters = scenario.instance("plant").parameters
    settings = PlantSettings(**{k: v for k, v in parameters.items() if k in PlantSettings.__dataclass_fields__})
    hand = hand_preset(settings.hand_preset, kinematics).scaled(settings.mass_scale)
    damping, gravity = settings.wrist_damping, settings.gravity
    if settings.end_stops:  # the comparison holds inside the range of motion only
        limit = max(np.abs(rows["plant.q_rud"]).max() / abs(settings.stop_rud_lower),
                    np.abs(rows["plant.q_fe"]).max() / settings.stop_fe_upper)
        if limit >= 0.5:
            raise RuntimeError("the run comes near an end stop: the reference has none")
    n_internal = int(np.ceil(H / settings.internal_step - 1e-9))
    dt = H / n_internal
    ramped = settings.tremor_hold == "first_order"
    x = np.array([rows[f"plant.{n}"][0] for n in ("q_rud", "q_fe", "dq_rud", "dq_fe")])
    angles = [x[:2].copy()]
    for k in range(len(rows["time"]) - 1):
        exo = np.array([rows["controller.tau_exo_rud"][k], rows["controller.tau_exo_fe"][k]])
        tremor = np.array([rows["tremor.tau_tremor_rud"][k], rows["tremor.tau_tremor_fe"][k]])
        slope = np.array([rows["tremor.dtau_tremor_rud"][k], rows["tremor.dtau_tremor_fe"][k]])
        for j in range(n_internal):
            tau = exo + tremor + ((j + 0.5) * dt * slope if ramped else 0.0)

            def f(_, y, tau=tau):
                return np.concatenate([y[2:], hand.accelerations(y[:2], y[2:], tau, damping, gravity)])

            x = solve_ivp(f, (0.0, dt), x, method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1]
        angles.append(x[:2].copy())
    return np.array(angles)


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--scenario", default="posture_tremor_mpc_bmflc")
    parser.add_argument("--stop-time", type=float, default=20.0)
    parser.add_argument("--kinematics", nargs="+", default=["split", "serial"], choices=["split", "serial"])
    parser.add_argument("--exudyn-steps", nargs="+", type=float, default=[2.5e-3, 2.5e-4],
                        help="exo_internal_step values of the split Exudyn plant (s)")
    parser.add_argument("--no-reference", action="store_true", help="skip the scipy reference (slow)")
    args = parser.parse_args(argv)

    from plant_c.build import build_c_plant
    from tremorsim.catalog import default_fmu_dir

    c_plant = build_c_plant(default_fmu_dir())[0]
    report = []
    for kinematics in args.kinematics:
        c_rows, scenario = run(args.scenario, args.stop_time, kinematics, swap=c_plant)
        runs = [("C plant (RK4)", c_rows)]
        steps = args.exudyn_steps if kinematics == "split" else [None]
        for step in steps:
            params = {"exo_internal_step": step} if step is not None else {}
            label = f"Exudyn (generalized-alpha {step * 1e3:g} ms)" if step is not None else "Exudyn (RK4)"
            runs.append((label, run(args.scenario, args.stop_time, kinematics, params)[0]))
        c_turn = np.median(c_rows["plant.dostep_time"])
        for label, rows in runs:
            entry = {"kinematics": kinematics, "plant": label,
                     "max_diff_to_c_rad": float(max(np.abs(rows[f"plant.{a}"] - c_rows[f"plant.{a}"]).max()
                                                    for a in ANGLES)),
                     "plant_turn_median_us": float(np.median(rows["plant.dostep_time"]) * 1e6),
                     "turn_ratio_to_c": float(np.median(rows["plant.dostep_time"]) / c_turn)}
            if not args.no_reference:
                exact = reference_solution(rows, scenario, kinematics)
                measured = np.column_stack([rows[f"plant.{a}"] for a in ANGLES])
                entry["max_diff_to_reference_rad"] = float(np.abs(measured - exact).max())
            report.append(entry)
            print(" | ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}" for k, v in entry.items()),
                  flush=True)
    write_json(args.json, {"scenario": args.scenario, "stop_time": args.stop_time, "runs": report})
    return 0


if __name__ == "__main__":
    sys.exit(main())
