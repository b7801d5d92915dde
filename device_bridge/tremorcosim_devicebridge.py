"""PythonFMU script of DeviceBridge.fmu: a one-method subclass of the real facade (see
plant_exudyn/tremorcosim_wristplant.py for why it looks like this)."""
from cosim_common.requirements import missing_requirement, unavailable_facade

_problem = missing_requirement(__file__)  # a package missing in this Python: fail with its name
if _problem:
    DeviceBridgeFacade = unavailable_facade(_problem)
else:
    from device_bridge.devicebridge_fmu import DeviceBridgeFacade


class DeviceBridge(DeviceBridgeFacade):
    """DeviceBridge.fmu (see device_bridge.devicebridge_fmu.DeviceBridgeFacade)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
