"""The whole loop in a C host: hosts/run_ssp.c on libcosim's C API (libcosimc from the
libcosimpy wheel) runs the exported SSP, with the environment ``c_host_environment`` gives
(libpython preloaded, PYTHONHOME, PYTHONPATH), and equals ``tremorsim run`` with the SSP's
bindings."""
import csv
import io
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from cosim_common.fmu_build import c_host_environment
from orchestrator.master import CoSimulation
from tremorsim.run import load_scenario
from orchestrator.ssp import bound_parameters, export_ssp

ROOT = Path(__file__).resolve().parents[2]
libcosimpy = pytest.importorskip("libcosimpy")
LIBCOSIMC = Path(libcosimpy.__file__).parent / "libcosimc"


@pytest.fixture(scope="module")
def run_ssp(tmp_path_factory):
    compiler = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if compiler is None:
        pytest.skip("no C compiler")
    binary = tmp_path_factory.mktemp("host") / "run_ssp"
    subprocess.run([compiler, "-O2", "-std=c99", "-o", str(binary), str(ROOT / "hosts" / "run_ssp.c"),
                    f"-L{LIBCOSIMC}", "-lcosimc", f"-Wl,-rpath,{LIBCOSIMC}"], check=True)
    return binary


@pytest.mark.slow  # six FMUs started in a C process
def test_c_host_runs_the_whole_loop_as_tremorsim_does(tmp_path, run_ssp):
    name, steps = "posture_tremor_mpc_bmflc", 100
    scenario = load_scenario(name, {"stop_time": steps * 0.005})
    ssp = export_ssp(scenario, tmp_path / f"{name}.ssp")
    proc = subprocess.run([str(run_ssp), str(ssp), str(steps), "plant.q_rud", "plant.q_fe"],
                          capture_output=True, text=True, timeout=900, env={**os.environ, **c_host_environment()})
    assert proc.returncode == 0, proc.stderr[-3000:]
    header, *rows = list(csv.reader(io.StringIO(proc.stdout)))  # the CSV alone: logs go to stderr
    assert header == ["step", "plant.q_rud", "plant.q_fe"]
    theirs = np.array([[float(x) for x in row[1:]] for row in rows])
    overrides = {"stop_time": steps * 0.005}
    for inst in scenario.instances:
        overrides.update({f"{inst.name}.{k}": v for k, v in bound_parameters(scenario, inst).items()})
    with CoSimulation(load_scenario(name, overrides)) as cosim:
        ours = cosim.run(progress=False)
    columns = [ours.columns.index(f"plant.{n}") for n in ("q_rud", "q_fe")]
    assert theirs.shape == (steps, 2)
    assert np.abs(theirs[:-1] - ours.rows[1:, columns]).max() <= 1e-9  # rows t_1 .. t_99


def test_without_the_environment_the_host_cannot_run_the_python_fmus(tmp_path, run_ssp):
    """Without libpython preloaded and the two paths the host stops with an error (the
    reason README's steps set them)."""
    scenario = load_scenario("pd_posture", {"stop_time": 0.01})
    ssp = export_ssp(scenario, tmp_path / "pd.ssp")
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", "PYTHONHOME", "PYTHONPATH")}
    proc = subprocess.run([str(run_ssp), str(ssp), "2", "plant.q_fe"], capture_output=True, text=True,
                          timeout=300, env=env)
    assert proc.returncode != 0
