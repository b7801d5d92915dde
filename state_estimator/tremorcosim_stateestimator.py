"""PythonFMU script of StateEstimator.fmu: a one-method subclass of the real facade (see
``plant_exudyn/tremorcosim_wristplant.py`` for why it defines nothing else)."""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    StateEstimatorFacade = unavailable_facade(_problem)
else:
    from state_estimator.stateestimator_fmu import StateEstimatorFacade


class StateEstimator(StateEstimatorFacade):
    """StateEstimator.fmu (see state_estimator.stateestimator_fmu.StateEstimatorFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
