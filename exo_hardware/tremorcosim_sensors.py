"""PythonFMU script of Sensors.fmu: a one-method subclass of the real facade (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it defines nothing else)."""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    SensorsFacade = unavailable_facade(_problem)
else:
    from exo_hardware.sensors_fmu import SensorsFacade


class Sensors(SensorsFacade):
    """Sensors.fmu (see exo_hardware.sensors_fmu.SensorsFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
