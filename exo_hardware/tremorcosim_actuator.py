"""PythonFMU script of Actuator.fmu: a one-method subclass of the real facade (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it defines nothing else)."""
from exo_hardware.actuator_fmu import ActuatorFacade


class Actuator(ActuatorFacade):
    """Actuator.fmu (see exo_hardware.actuator_fmu.ActuatorFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
