"""PythonFMU script of Actuator.fmu: it binds the FMU class and defines nothing else
(see plant_exudyn/tremorcosim_wristplant.py for why)."""
from cosim_common.fmu_script import fmu_class
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    Actuator = fmu_class(globals(), unavailable_facade(_problem), "Actuator")
else:  # the module, not the class: PythonFMU keeps a list per class bound here
    from exo_hardware import actuator_fmu

    Actuator = fmu_class(globals(), actuator_fmu.ActuatorFacade, "Actuator")
