"""PythonFMU script of WristPlant.fmu: a one-method subclass of the real facade.

Why it looks like this (PythonFMU 0.7):
* every PythonFMU FMU in one process imports its script by module name into one
  interpreter, so the module name is unique to this project;
* at every fmi2Instantiate PythonFMU re-executes this file and keeps a reference to each
  class it defines, so the file defines as little as possible (a full facade here cost
  about 60 KiB per instance);
* it also releases one reference to this module's namespace per instantiation that it
  never took; the method below holds one (via its globals) in the class PythonFMU keeps,
  which balances it. Without any function defined here the module is freed after a few
  instances and the host crashes;
* it checks the packages the FMU needs before importing them (``cosim_common.requirements``),
  so a missing or wrong one is one fmi2Error naming it, not an import traceback.
"""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    WristPlantFacade = unavailable_facade(_problem)
else:
    from plant_exudyn.wristplant_fmu import WristPlantFacade


class WristPlant(WristPlantFacade):
    """WristPlant.fmu (see plant_exudyn.wristplant_fmu.WristPlantFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
