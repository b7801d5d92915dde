"""One FMU instance as the master drives it, for FMI 2.0 (FMPy's ``FMU2Slave``) and
FMI 3.0 (``FMU3Slave``) co-simulation FMUs.

Both connections offer the same few operations; the per-step ones (``real_setter``,
``getter``, ``do_step``) return callables bound to ctypes arrays prepared once, so the
master's loop makes one call per FMU and value type per step. FMI errors surface as FMPy's
``FMICallException``; the FMU's log lines collect in ``log``.
"""
from __future__ import annotations

import ctypes

STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
FMI2_WARNING = 1


def status_name(version: str, status: int) -> str:
    name = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
    return f"fmi{version}{name}"


def fmi2_message_text(message: bytes | None) -> str:
    """The text of an FMI 2.0 log message: the standard passes it as a printf format, and a
    message without arguments (what an FMU that logs data sends) only escapes '%' as '%%'."""
    return message.decode(errors="replace").replace("%%", "%") if message else ""


def connect(interface, unzip_dir: str, instance_name: str):
    """An instantiated connection to the FMU of ``interface`` (a scenario.FmuInterface)."""
    cls = Fmi3Connection if interface.fmi_version.startswith("3.") else Fmi2Connection
    return cls(interface, unzip_dir, instance_name)


class Fmi2Connection:
    version = "2"

    def __init__(self, interface, unzip_dir: str, instance_name: str):
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        self.log: list[str] = []
        self.slave = FMU2Slave(guid=interface.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=interface.model_identifier, instanceName=instance_name)

        def logger(env, name, status, category, message):
            self.log.append(f"[{status_name('2', status)}] {fmi2_message_text(message)}")

        self._callbacks = fmi2CallbackFunctions()  # must live as long as the instance
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave.instantiate(loggingOn=False, callbacks=self._callbacks)
        self._do_step = self.slave.dll.fmi2DoStep   # FMPy's function, called without its wrapper

    def set_parameter(self, var, value) -> None:
        setter = {"Real": self.slave.setReal, "Integer": self.slave.setInteger,
                  "Boolean": self.slave.setBoolean, "String": self.slave.setString}[var.type]
        cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[var.type]
        setter([var.value_reference], [cast(value)])

    def enter_initialization(self, start_time: float) -> None:
        self.slave.setupExperiment(startTime=start_time)
        self.slave.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.slave.exitInitializationMode()

    def _checked(self, name: str, vr_array, n: int, values):
        """A callable that calls the FMU's C function ``name`` (a per-step array call) on
        these arrays: straight into the library FMPy loaded, whose argument types FMPy set,
        without FMPy's Python wrapper, raising FMPy's ``FMICallException`` on a status worse
        than fmi2Warning as that wrapper does."""
        from fmpy.fmi1 import FMICallException

        function, component = getattr(self.slave.dll, name), self.slave.component

        def call():
            status = function(component, vr_array, n, values)
            if status > FMI2_WARNING:
                raise FMICallException(function=name, status=status)
        return call

    def real_setter(self, vrs: list[int]):
        """(values array to fill, callable that sends it)."""
        vr_array, values = (ctypes.c_uint * len(vrs))(*vrs), (ctypes.c_double * len(vrs))()
        return values, self._checked("fmi2SetReal", vr_array, len(vrs), values)

    def getter(self, fmi_type: str, vrs: list[int]):
        """(values array, callable that fills it) for Real, Integer or Boolean outputs."""
        c_type = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int}[fmi_type]
        vr_array, values = (ctypes.c_uint * len(vrs))(*vrs), (c_type * len(vrs))()
        return values, self._checked(f"fmi2Get{fmi_type}", vr_array, len(vrs), values)

    def do_step(self, t: float, h: float) -> None:
        status = self._do_step(self.slave.component, t, h, 1)
        if status > FMI2_WARNING:
            from fmpy.fmi1 import FMICallException

            raise FMICallException(function="fmi2DoStep", status=status)

    def close(self) -> None:
        for action in (self.slave.terminate, self.slave.freeInstance):
            try:
                action()
            except Exception:
                pass  # an instance in error state may refuse terminate; free it anyway


class Fmi3Connection(Fmi2Connection):
    version = "3"

    def __init__(self, interface, unzip_dir: str, instance_name: str):
        from fmpy.fmi3 import FMU3Slave

        self.log = []
        self.slave = FMU3Slave(guid=interface.guid, unzipDirectory=unzip_dir,
                               modelIdentifier=interface.model_identifier, instanceName=instance_name)

        def log_message(env, status, category, message):
            self.log.append(f"[{status_name('3', status)}] {message.decode(errors='replace') if message else ''}")

        self.slave.instantiate(loggingOn=False, logMessage=log_message)
        self._flags = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())

    def set_parameter(self, var, value) -> None:
        setter = {"Real": self.slave.setFloat64, "Integer": self.slave.setInt32,
                  "Boolean": self.slave.setBoolean, "String": self.slave.setString}[var.type]
        cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[var.type]
        setter([var.value_reference], [cast(value)])

    def enter_initialization(self, start_time: float) -> None:
        self.slave.enterInitializationMode(startTime=start_time)

    def real_setter(self, vrs: list[int]):
        vr_array, values = (ctypes.c_uint * len(vrs))(*vrs), (ctypes.c_double * len(vrs))()
        function, instance, n = self.slave.fmi3SetFloat64, self.slave.component, len(vrs)
        return values, lambda: function(instance, vr_array, n, values, n)

    def getter(self, fmi_type: str, vrs: list[int]):
        c_type, function = {"Real": (ctypes.c_double, self.slave.fmi3GetFloat64),
                            "Integer": (ctypes.c_int32, self.slave.fmi3GetInt32),
                            "Boolean": (ctypes.c_bool, self.slave.fmi3GetBoolean)}[fmi_type]
        vr_array, values, instance, n = (ctypes.c_uint * len(vrs))(*vrs), (c_type * len(vrs))(), \
            self.slave.component, len(vrs)
        return values, lambda: function(instance, vr_array, n, values, n)

    def do_step(self, t: float, h: float) -> None:
        event, terminate, early, last = self._flags
        self.slave.fmi3DoStep(self.slave.component, t, h, True, ctypes.byref(event), ctypes.byref(terminate),
                              ctypes.byref(early), ctypes.byref(last))
