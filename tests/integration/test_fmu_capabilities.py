"""The capability flags of every project FMU say what holds, and what they deny fails loudly."""
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from tremorsim.catalog import project_fmus
from tests.fmu_harness import FMI2_ERROR, FmuHarness

# FMUs whose previews, delays or samples are tied to sample_time (5 ms)
FIXED_STEP = {"MPCController", "TremorPredictor", "TremorSource", "DeviceBridge", "Actuator", "StateEstimator"}
NAMES = [spec.name for spec in project_fmus()]


@pytest.mark.parametrize("name", NAMES)
def test_flags_hold(project_fmu, name):
    path = project_fmu(name)
    cosim = read_model_description(str(path)).coSimulation
    assert cosim.canHandleVariableCommunicationStepSize == (name not in FIXED_STEP)
    assert not cosim.canGetAndSetFMUstate and not cosim.canSerializeFMUstate
    assert not cosim.providesDirectionalDerivative and not cosim.canInterpolateInputs
    assert not cosim.canBeInstantiatedOnlyOncePerProcess  # isolated: many instances, many FMUs
    if name == "DeviceBridge":  # runs only against a device (test_device_bridge.py)
        return
    # a stop time that is no whole number of steps: a variable-step FMU ends with a shorter
    # step, a fixed-step one stops at the last whole step (FMPy reads the flag)
    result = simulate_fmu(str(path), stop_time=0.0123, output_interval=0.005)
    assert result["time"][-1] == pytest.approx(0.01 if name in FIXED_STEP else 0.0123, abs=1e-12)


@pytest.mark.parametrize("name", ["WristPlant", "MPCController"])
def test_fmu_state_functions_return_fmi2_error(project_fmu, name):
    inst = FmuHarness(project_fmu(name)).initialized("state")
    with pytest.raises(FMICallException) as info:
        inst.slave.getFMUstate()
    assert info.value.status == FMI2_ERROR
    assert any("fmi2GetFMUstate is not supported by this FMU (canGetAndSetFMUstate=false)" in m
               for _, m in inst.logs)
    inst.slave.freeInstance()


def test_a_wrong_package_version_is_one_fmi2_error_naming_it_and_the_python(tmp_path, project_fmu):
    """Each FMU carries resources/requirements.txt (the versions it was built and tested
    with) and checks it at instantiation: here numpy is pinned to a version this Python
    does not have."""
    source, patched = project_fmu("UserIntent"), tmp_path / "UserIntent.fmu"
    with zipfile.ZipFile(source) as original, zipfile.ZipFile(patched, "w") as copy:
        for item in original.infolist():
            data = original.read(item.filename)
            if item.filename == "resources/requirements.txt":
                assert re.search(rb"^numpy==\d", data, re.M)
                data = re.sub(rb"^numpy==\S+", b"numpy==1.0.0", data, flags=re.M)
            copy.writestr(item, data)
    # a fresh process: PythonFMU imports an FMU's script once per process and name, so an
    # earlier UserIntent of this build in this process would answer for this copy
    proc = subprocess.run([sys.executable, "-c", FRESH_HOST, str(patched)], capture_output=True, text=True,
                          timeout=300, cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stderr[-2000:]
    status, logs = json.loads(proc.stdout.strip().splitlines()[-1])
    assert status == FMI2_ERROR
    message = next(m for s, m in logs if s == FMI2_ERROR)
    assert "built and tested with numpy==1.0.0" in message and sys.executable in message
    assert "pip install -r" in message


FRESH_HOST = r"""
import json, sys
from fmpy.fmi1 import FMICallException
from tests.fmu_harness import FmuHarness

inst = FmuHarness(sys.argv[1]).instantiate("old-numpy")
try:
    inst.slave.setupExperiment(startTime=0.0)
    status = 0
except FMICallException as exc:
    status = exc.status
print(json.dumps([status, inst.logs]))
"""
