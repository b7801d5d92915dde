"""The capability flags of every project FMU say what holds, and what they deny fails loudly."""
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException

from orchestrator.catalog import project_fmus
from tests.fmu_harness import FMI2_ERROR, FmuHarness

# FMUs whose previews, delays or samples are tied to sample_time (5 ms)
FIXED_STEP = {"MPCController", "TremorPredictor", "TremorSource"}
NAMES = [spec.name for spec in project_fmus()]


@pytest.mark.parametrize("name", NAMES)
def test_flags_hold(project_fmu, name):
    path = project_fmu(name)
    cosim = read_model_description(str(path)).coSimulation
    assert cosim.canHandleVariableCommunicationStepSize == (name not in FIXED_STEP)
    assert not cosim.canGetAndSetFMUstate and not cosim.canSerializeFMUstate
    assert not cosim.providesDirectionalDerivative and not cosim.canInterpolateInputs
    assert not cosim.canBeInstantiatedOnlyOncePerProcess  # isolated: many instances, many FMUs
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
