"""The predictor FMU's nn_engine parameter: each engine serves the network inside the
FMU as the core does, and an unknown engine is an fmi2Error at initialisation naming the
allowed ones."""
from numpy.testing import assert_allclose

from predictor_fmu.predictor import PredictorSettings, TremorPredictorCore
from tests.fmu_harness import FMI2_ERROR, FmuHarness
from tests.integration.test_tremorpredictor_fmu import run_fmu, tremor


def test_every_engine_in_the_fmu_matches_the_core(tmp_path, project_fmu):
    from tests.nn_fixtures import make_checkpoint
    from tremor_networks.checkpoint import save_checkpoint

    predictor = FmuHarness(project_fmu("TremorPredictor"))
    path = save_checkpoint(tmp_path / "inloop.pt", make_checkpoint())
    samples = tremor(230)
    core = TremorPredictorCore(PredictorSettings(tremor_delay=0.0, backend="nn", model_file=str(path), nn_engine="torchscript"))
    expected = [core.make_step(k * 0.005, row).copy() for k, row in enumerate(samples)]
    for engine in ("onnxruntime", "torchscript", "compiled"):   # compiled: its C source travels in the FMU
        inst = predictor.initialized(engine, backend="nn", model_file=str(path), nn_engine=engine, tremor_delay=0.0)
        previews, ready = run_fmu(inst, samples)
        assert ready[-1]
        assert_allclose(previews, expected, rtol=0, atol=1e-5)
        inst.slave.freeInstance()
    assert (FMI2_ERROR, "nn_engine must be one of 'onnxruntime', 'torchscript', 'compiled', got 'tensorrt'") in \
        predictor.initialization_error_logs(nn_engine="tensorrt")
