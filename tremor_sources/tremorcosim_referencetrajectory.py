"""PythonFMU script of ReferenceTrajectory.fmu: a one-method subclass of the real facade.

It defines nothing else on purpose; ``plant_exudyn/tremorcosim_wristplant.py`` explains
why (PythonFMU re-executes the script at every instantiation, keeps what it defines, and
over-releases the module namespace unless a function is defined here).
"""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    ReferenceTrajectoryFacade = unavailable_facade(_problem)
else:
    from tremor_sources.referencetrajectory_fmu import ReferenceTrajectoryFacade


class ReferenceTrajectory(ReferenceTrajectoryFacade):
    """ReferenceTrajectory.fmu (see tremor_sources.referencetrajectory_fmu.ReferenceTrajectoryFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
