"""A small FMPy harness for the integration tests: instances with captured log lines."""
from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from orchestrator.fmi_connections import fmi2_message_text


FMI2_WARNING, FMI2_ERROR = 1, 3


@dataclass
class Instance:
    slave: FMU2Slave
    vr: dict
    logs: list = field(default_factory=list)
    callbacks: object = None  # the ctypes logger must live as long as the FMU instance

    def set(self, **values) -> None:
        reals = {k: v for k, v in values.items() if isinstance(v, float)}
        integers = {k: v for k, v in values.items() if isinstance(v, int) and not isinstance(v, bool)}
        strings = {k: v for k, v in values.items() if isinstance(v, str)}
        bools = {k: v for k, v in values.items() if isinstance(v, bool)}
        if reals:
            self.slave.setReal([self.vr[k] for k in reals], list(reals.values()))
        if integers:
            self.slave.setInteger([self.vr[k] for k in integers], list(integers.values()))
        if strings:
            self.slave.setString([self.vr[k] for k in strings], list(strings.values()))
        if bools:
            self.slave.setBoolean([self.vr[k] for k in bools], list(bools.values()))

    def get(self, *names) -> list[float]:
        return self.slave.getReal([self.vr[n] for n in names])


class FmuHarness:
    def __init__(self, path):
        self.path = path
        self.md = read_model_description(str(path))
        self.unzipped = extract(str(path))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}

    def instantiate(self, name: str = "instance", guid: str | None = None) -> Instance:
        """A new instance; ``guid`` stands in for the model description's (a host that read
        another build's modelDescription.xml)."""
        slave = FMU2Slave(guid=self.md.guid if guid is None else guid, unzipDirectory=self.unzipped,
                          modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        inst = Instance(slave, self.vr)

        def logger(env, instance_name, status, category, message):
            inst.logs.append((status, fmi2_message_text(message)))

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        inst.callbacks = callbacks
        try:
            slave.instantiate(loggingOn=False, callbacks=callbacks)
        except Exception as exc:  # FMPy says only "Failed to instantiate model": add what the FMU logged
            slave.freeLibrary()
            raise RuntimeError(f"{exc}: {'; '.join(message for _, message in inst.logs)}") from exc
        return inst

    def initialized(self, name: str = "instance", start_time: float = 0.0, **parameters) -> Instance:
        inst = self.instantiate(name)
        inst.set(**parameters)
        inst.slave.setupExperiment(startTime=start_time)
        inst.slave.enterInitializationMode()
        inst.slave.exitInitializationMode()
        return inst

    def initialization_error_logs(self, **parameters) -> list:
        """Logs of an instance whose exitInitializationMode must fail with fmi2Error."""
        inst = self.instantiate("bad")
        inst.set(**parameters)
        inst.slave.setupExperiment(startTime=0.0)
        inst.slave.enterInitializationMode()
        with pytest.raises(FMICallException) as info:
            inst.slave.exitInitializationMode()
        assert info.value.status == FMI2_ERROR
        inst.slave.freeInstance()
        return inst.logs


def rss_growth_over_cycles(cycle, warmup: int = 10, cycles: int = 50) -> int:
    """Resident memory growth (bytes) over ``cycles`` calls of ``cycle(i)`` after
    ``warmup`` calls (imports and allocator pools settle during the warm-up). The garbage
    collector runs after each call: the host's own reference cycles (FMPy's FMU2Slave and
    its ctypes callbacks) would otherwise wait for a collection whose timing depends on
    what the process ran before (measured: 3.0 MiB over 50 controller cycles with the
    collector off, 0.5 MiB with a collection per cycle), and only what the FMU keeps counts."""
    import gc

    def rss() -> int:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * 4096

    for i in range(warmup):
        cycle(i)
        gc.collect()
    before = rss()
    for i in range(warmup, warmup + cycles):
        cycle(i)
        gc.collect()
    return rss() - before
