"""PythonFMU script of Actuator.fmu: a one-method subclass of the real facade (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it defines nothing else)."""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    ActuatorFacade = unavailable_facade(_problem)
else:
    from exo_hardware.actuator_fmu import ActuatorFacade


class Actuator(ActuatorFacade):
    """Actuator.fmu (see exo_hardware.actuator_fmu.ActuatorFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
