"""PythonFMU script of Sensors.fmu: a one-method subclass of the real facade (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it defines nothing else)."""
from exo_hardware.sensors_fmu import SensorsFacade


class Sensors(SensorsFacade):
    """Sensors.fmu (see exo_hardware.sensors_fmu.SensorsFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
