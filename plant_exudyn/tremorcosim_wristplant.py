"""PythonFMU script of WristPlant.fmu: it binds the FMU class and defines nothing else.

Why it looks like this (PythonFMU 0.7):
* every PythonFMU FMU in one process imports its script by module name into one
  interpreter, so the module name is unique to this FMU and build;
* at every fmi2Instantiate PythonFMU executes this file again and keeps each class bound
  in it alive, and it releases one reference to this module's namespace that it never
  took: ``cosim_common.fmu_script.fmu_class`` returns the class of the first execution
  and balances the reference (see that module);
* it checks the packages the FMU needs before importing them (``cosim_common.requirements``),
  so a missing or wrong one is one fmi2Error naming it, not an import traceback.
"""
from cosim_common.fmu_script import fmu_class
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    WristPlant = fmu_class(globals(), unavailable_facade(_problem), "WristPlant")
else:  # the module, not the class: PythonFMU keeps a list per class bound here
    from plant_exudyn import wristplant_fmu

    WristPlant = fmu_class(globals(), wristplant_fmu.WristPlantFacade, "WristPlant")
