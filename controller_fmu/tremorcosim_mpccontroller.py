"""PythonFMU script of MPCController.fmu: a one-method subclass of the real facade.

PythonFMU re-executes this file at every instantiation, keeps what it defines and
over-releases the module namespace unless a function is defined here; see
plant_exudyn/tremorcosim_wristplant.py for the details.
"""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    MPCControllerFacade = unavailable_facade(_problem)
else:
    from controller_fmu.mpccontroller_fmu import MPCControllerFacade


class MPCController(MPCControllerFacade):
    """MPCController.fmu (see controller_fmu.mpccontroller_fmu.MPCControllerFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
