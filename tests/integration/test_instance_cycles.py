"""Instantiating and freeing an FMU again and again leaves no class behind.

PythonFMU 0.7's binary executes the FMU's script at every fmi2Instantiate and never releases
a list of the MRO of each class bound in it (see cosim_common/fmu_script.py). With a script
that defined its class anew, each cycle left that class alive (12 Python objects, about
5 KiB); the scripts now bind the class of the first execution, so a cycle leaves only
PythonFMU's own list. Counted with the garbage collector in a child process, which is
deterministic where a resident-memory slope is not."""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

CHILD = textwrap.dedent("""
    import gc, json, sys
    from collections import Counter
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = sys.argv[1]
    md = read_model_description(path)
    folder = extract(path)

    def cycle():
        slave = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                          modelIdentifier=md.coSimulation.modelIdentifier, instanceName="cycle")
        slave.instantiate()
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        slave.exitInitializationMode()
        slave.doStep(0.0, 0.005)
        slave.terminate()
        slave.freeInstance()

    counts = []
    for n in (10, 50):
        while len(counts) < n:
            cycle()
            counts.append(None)
        gc.collect()
        counts[n - 1] = Counter(type(o).__name__ for o in gc.get_objects())
    grown = counts[49] - counts[9]
    print(json.dumps({"per_cycle": {k: v / 40 for k, v in grown.items()}}))
""")


@pytest.mark.parametrize("name", ["TremorSource", "MPCController"])
def test_a_cycle_leaves_no_class_behind(project_fmu, name):
    done = subprocess.run([sys.executable, "-c", CHILD, str(project_fmu(name))], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    per_cycle = json.loads(done.stdout.strip().splitlines()[-1])["per_cycle"]
    assert per_cycle.get("ABCMeta", 0) == 0 and per_cycle.get("type", 0) == 0, per_cycle
    assert per_cycle.pop("list", 0) <= 1.0, per_cycle  # PythonFMU's MRO list
    # the rest is the host's caches filling once (FMPy, ctypes), not a share of each cycle
    assert sum(per_cycle.values()) < 1.0, per_cycle
