"""A stateful FMU whose inputs change again at the same time (set, get, set, get before
doStep: an iterating master) answers from its state before the first get, as a core stepped
only with the last inputs does, and goes on stepping as that core: the Sensors (random
streams, gyroscope samples in flight), the Actuator (motor torque, delayed commands) and the
StateEstimator, in-process through their facades (``CosimFacade.redo_safely``)."""
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from exo_hardware.actuator import ActuatorCore, ActuatorSettings
from exo_hardware.actuator_fmu import ActuatorFacade
from exo_hardware.sensors import SensorsCore, SensorSettings
from exo_hardware.sensors_fmu import SensorsFacade
from state_estimator.estimator import EstimatorSettings, WristStateEstimator
from state_estimator.stateestimator_fmu import StateEstimatorFacade

H = 0.005


def stepping(facade_class, **parameters):
    facade = facade_class(instance_name="redo", resources=None)
    messages = []
    facade.log = lambda message, *args, **kwargs: messages.append(message)
    facade.setup_experiment(0.0, None, None)
    facade.enter_initialization_mode()
    refs = {v.name: vr for vr, v in facade.vars.items()}
    for name, value in parameters.items():
        setter = facade.set_integer if isinstance(value, int) else facade.set_real
        setter([refs[name]], [value])
    facade.exit_initialization_mode()
    return facade, refs, messages


def sensors_reading(reading):
    return np.r_[reading.q, reading.dq, reading.gyro_bias]


CASES = {
    "sensors": (SensorsFacade, {"seed": 5, "gyro_rate": 700.0, "gyro_latency": 0.003},
                lambda: SensorsCore(SensorSettings(seed=5, gyro_rate=700.0, gyro_latency=0.003)),
                ("q_rud", "q_fe", "dq_rud", "dq_fe"),
                ("q_meas_rud", "q_meas_fe", "dq_meas_rud", "dq_meas_fe", "gyro_bias_rud", "gyro_bias_fe"),
                lambda core, t, x: sensors_reading(core.make_step(t, x[:2], x[2:]))),
    "actuator": (ActuatorFacade, {"friction_compensation": 0.01},
                 lambda: ActuatorCore(ActuatorSettings(friction_compensation=0.01)),
                 ("tau_cmd_rud", "tau_cmd_fe", "dq_rud", "dq_fe"), ("tau_exo_rud", "tau_exo_fe"),
                 lambda core, t, x: core.make_step(t, x[:2], x[2:], x[2:])),
    "estimator": (StateEstimatorFacade, {"resonators": 3},
                  lambda: WristStateEstimator(EstimatorSettings(resonators=3)),
                  ("q_meas_rud", "q_meas_fe", "dq_meas_rud", "dq_meas_fe"),
                  ("q_est_rud", "q_est_fe", "dq_est_rud", "dq_est_fe", "tau_tremor_est_fe", "nis"),
                  lambda core, t, x: (lambda e: np.r_[e.x, e.tau_tremor[1], e.innovation.nis])(
                      core.make_step(t, x[:2], x[2:], (0.0, 0.0)))),
}


@pytest.mark.parametrize("case", CASES)
def test_inputs_changed_at_the_same_time_are_answered_from_the_state_before(case):
    facade_class, parameters, make_core, inputs, outputs, core_step = CASES[case]
    facade, refs, messages = stepping(facade_class, **parameters)
    if case == "actuator":   # its rate read for the compensation is the rate itself here
        inputs = inputs + ("dq_meas_rud", "dq_meas_fe")
    core = make_core()
    rng = np.random.default_rng(3)
    for k in range(40):
        tries = [rng.normal(0, 0.2, 4) for _ in range(1 + k % 3)]   # one, two or three sets at t_k
        for x in tries:
            values = list(x) + (list(x[2:]) if case == "actuator" else [])
            facade.set_real([refs[n] for n in inputs], values)
            got = facade.get_real([refs[n] for n in outputs])
        assert_array_equal(got, core_step(core, facade.time, tries[-1]))   # the same float time
        assert facade.do_step(k * H, H)
    assert not messages
