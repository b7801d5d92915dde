"""Sensors FMU facade: joint encoders and an IMU gyroscope as an FMI 2.0 co-simulation slave.

The inputs set before ``doStep(t, h)`` are the true wrist state at t (the plant's
outputs); after it the outputs are the readings at t, for the estimator's step from t
(they depend directly on the inputs: an encoder reads the angle it is at). After
initialisation the outputs are the readings at the start time, which the first step then
keeps (one reading per communication point). ``gyro_bias_*`` is the bias inside the
current gyroscope reading: the truth, for checking an estimator, not a measurement. The
FMU's script is ``tremorcosim_sensors.py`` (see ``plant_exudyn/tremorcosim_wristplant.py``).
"""
from cosim_common.contract import AXES, AXIS_WORDS
from cosim_common.fmi_facade import CosimFacade, Var, parameters_from_settings, settings_from_parameters
from exo_hardware.sensors import SensorsCore, SensorSettings

ANGLES = tuple(f"q_{axis}" for axis in AXES)
RATES = tuple(f"dq_{axis}" for axis in AXES)


class SensorsFacade(CosimFacade):
    """True wrist state in, encoder angles and gyroscope rates out."""

    description = ("Sensors: joint encoders (resolution, noise) and an IMU gyroscope (noise "
                   "density, bias random walk, own sample rate and latency), seeded. tremor-cosim.")
    VARIABLES = (
        *(Var(name, "input", 0.0, "rad", f"true wrist angle {AXIS_WORDS[axis]}") for name, axis in zip(ANGLES, AXES)),
        *(Var(name, "input", 0.0, "rad/s", f"true wrist rate {AXIS_WORDS[axis]}") for name, axis in zip(RATES, AXES)),
        *(Var(f"q_meas_{axis}", "output", 0.0, "rad", f"encoder angle {AXIS_WORDS[axis]}", feedthrough=(name,))
          for name, axis in zip(ANGLES, AXES)),
        *(Var(f"dq_meas_{axis}", "output", 0.0, "rad/s", f"gyroscope rate {AXIS_WORDS[axis]} (newest "
              "available sample; 0 before the first arrives)", feedthrough=(name,))
          for name, axis in zip(RATES, AXES)),
        *(Var(f"gyro_bias_{axis}", "output", 0.0, "rad/s", f"true gyroscope bias {AXIS_WORDS[axis]} in "
              "that reading (for checking estimators)", feedthrough=(name,))
          for name, axis in zip(RATES, AXES)),
        *parameters_from_settings(SensorSettings),
    )
    def make_core(self):
        return SensorsCore(settings_from_parameters(SensorSettings, self.values), self.start_time)

    def evaluate(self, current_time: float) -> None:
        self.redo_safely(current_time, lambda: self._publish(current_time))

    def _publish(self, t: float) -> None:
        v = self.values
        reading = self.core.make_step(t, [v[n] for n in ANGLES], [v[n] for n in RATES])
        for prefix, row in (("q_meas", reading.q), ("dq_meas", reading.dq), ("gyro_bias", reading.gyro_bias)):
            v[f"{prefix}_rud"], v[f"{prefix}_fe"] = row.tolist()

    def step(self, current_time: float, step_size: float) -> None:
        """The reading of ``current_time`` was taken on get (``evaluate``)."""
