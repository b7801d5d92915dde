"""The loop through the tremor forecast, identified: ``python tools/tremor_loop_gain.py
[--scenario measured_posture_tremor_mpc_bmflc] [--hand p95_male] [--nominal mannequin]
[--backend bmflc|nn|hold] [--seconds 7] [--amplitude 0.03]``.

A measured scenario's cores (plant, sensors, estimator, predictor, MPC, actuator, each with
the scenario's parameters and the overrides above; the predictor without its forecast
guard) stepped in the master's order, without tremor, with the loop broken at the
predictor's input: the predictor reads a multisine
probe (equal amplitudes at odd multiples of 0.5 Hz, random phases) instead of the
estimator's tremor estimate, and everything else stays closed (the state and slow
disturbance estimates feed the MPC). Over the last 2 s, per probe frequency on the FE axis:

* ``L`` = tremor estimate / probe: the loop's gain through the forecast; closing it
  (estimate -> predictor) runs away where ``|L| > 1`` at a phase of 0 (positive feedback);
* ``F1`` = first forecast row / probe: the predictor's own gain (1 for the hold);
* ``C`` = command / probe: the MPC's answer to the forecast, with its feedback;
* ``T`` = tremor estimate / command: what the estimator takes of the command's own effect
  for tremor (about 1 - 1 / s for a hand s times the model's inertia, 0 for a matched one).

``L = T C``. The measured numbers are in the README (measured loop, the heavy hand).
"""
from __future__ import annotations

import argparse
import math

import numpy as np

FREQUENCIES = np.array([2.5, 4.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5, 12.5, 14.5, 16.5, 18.5, 20.5, 24.5, 30.5])
WINDOW = 2.0   # s: the analysis window at the end of the run (resolves odd multiples of 0.5 Hz)
BACKENDS = {"bmflc": {}, "hold": {"backend": "hold"},
            "nn": {"backend": "nn", "model_file": "inloop_corpus_mlp", "nn_axes": "both"}}


def build_cores(scenario: str, hand: str, nominal: str, backend: str):
    """The scenario's cores with its parameters, the plant's hand, the controller's and
    estimator's nominal preset and the predictor's backend replaced."""
    from controller_fmu.controller import make_controller
    from controller_fmu.settings import ControllerSettings
    from exo_hardware.actuator import ActuatorCore, ActuatorSettings
    from exo_hardware.sensors import SensorsCore, SensorSettings
    from plant_exudyn.settings import PlantSettings
    from plant_exudyn.simulator import WristPlantSimulator
    from predictor_fmu.bmflc import BmflcSettings
    from predictor_fmu.predictor import BMFLC_PREFIX, PredictorSettings, TremorPredictorCore
    from state_estimator.estimator import EstimatorSettings, WristStateEstimator
    from tremorsim.measured_loop import load_definition

    definition = load_definition(scenario)
    params = {entry["fmu"]: dict(entry.get("parameters", {})) for entry in definition["fmus"].values()}
    # without the forecast guard: the probe lies above the band, where it would trip at once
    predictor = {**params["TremorPredictor"], **BACKENDS[backend], "guard_frequency": 0.0}
    bmflc = {k[len(BMFLC_PREFIX):]: predictor.pop(k) for k in list(predictor) if k.startswith(BMFLC_PREFIX)}
    reads_model_torque = any(c["from"].startswith("controller.tau_exo_pred_") for c in definition["connections"])
    return dict(
        plant=WristPlantSimulator(PlantSettings(**{**params["WristPlant"], "hand_preset": hand})),
        controller=make_controller(ControllerSettings(**{**params["MPCController"], "nominal_preset": nominal})),
        predictor=TremorPredictorCore(PredictorSettings(**predictor), BmflcSettings(**bmflc)),
        sensors=SensorsCore(SensorSettings(**params.get("Sensors", {}))),
        estimator=WristStateEstimator(EstimatorSettings(**{**params["StateEstimator"], "nominal_preset": nominal})),
        actuator=ActuatorCore(ActuatorSettings(**params["Actuator"])),
        reads_model_torque=reads_model_torque)


def identify(cores: dict, seconds: float, amplitude: float, seed: int = 0) -> dict:
    """Step the broken loop with the probe on FE; the responses per probe frequency."""
    plant, controller, predictor = cores["plant"], cores["controller"], cores["predictor"]
    sensors, estimator, actuator = cores["sensors"], cores["estimator"], cores["actuator"]
    h = estimator.settings.sample_time
    phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, len(FREQUENCIES))
    reference = np.zeros((controller.settings.horizon, 4))
    steps = int(round(seconds / h))
    x, told = plant.state, np.zeros(2)
    log = {name: np.zeros(steps) for name in ("probe", "estimate", "forecast", "command")}
    for k in range(steps):
        t = k * h
        reading = sensors.make_step(t, x[:2], x[2:])
        estimate = estimator.make_step(t, reading.q, reading.dq, told)
        probe = amplitude * np.sin(2.0 * math.pi * FREQUENCIES * t + phases).sum()
        forecast = predictor.make_step(t, (0.0, probe))
        step = controller.make_step(t, estimate.x, reference, forecast, estimate.tau_bias)
        told = (controller.applied_torque if cores["reads_model_torque"] else step.u).copy()
        applied = actuator.make_step(t, step.u, x[2:], estimate.x[2:])
        x = plant.make_step(t + h, applied)
        for name, value in (("probe", probe), ("estimate", estimate.tau_tremor[1]), ("forecast", forecast[0, 1]),
                            ("command", step.u[1])):
            log[name][k] = value
    last = slice(steps - int(round(WINDOW / h)), steps)
    basis = np.exp(-2j * math.pi * np.outer(FREQUENCIES, np.arange(steps)[last] * h))
    spectra = {name: basis @ values[last] for name, values in log.items()}
    probe = spectra.pop("probe")
    L, F1, C = spectra["estimate"] / probe, spectra["forecast"] / probe, spectra["command"] / probe
    return {"L": L, "F1": F1, "C": C, "T": L / C}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="measured_posture_tremor_mpc_bmflc")
    parser.add_argument("--hand", default="p95_male")
    parser.add_argument("--nominal", default="mannequin")
    parser.add_argument("--backend", choices=tuple(BACKENDS), default="bmflc")
    parser.add_argument("--seconds", type=float, default=7.0, help="run length, > 4 s (BMFLC fills its window first)")
    parser.add_argument("--amplitude", type=float, default=0.03, help="N.m per probe frequency")
    args = parser.parse_args(argv)
    result = identify(build_cores(args.scenario, args.hand, args.nominal, args.backend), args.seconds, args.amplitude)
    print(f"{args.scenario}, plant {args.hand}, model {args.nominal}, {args.backend}; FE probe -> FE, magnitude∠degrees")
    print("   f Hz |        L        |       F1        |        C        |        T")
    for i, f in enumerate(FREQUENCIES):
        cells = " | ".join(f"{abs(result[k][i]):7.3f}∠{math.degrees(np.angle(result[k][i])):5.0f}"
                           for k in ("L", "F1", "C", "T"))
        print(f"{f:7.1f} | {cells}")


if __name__ == "__main__":
    main()
