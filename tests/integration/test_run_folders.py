"""Run folders under faults: two runs into one folder, a killed run, SIGINT, a full disk
(simulated), hostile names, a diverging plant."""
from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from orchestrator.master import CosimulationFailed
from orchestrator.recorder import RunFolder, RunFolderError, load_run
from orchestrator.scenario import ScenarioError
from tremorsim.run import load_scenario, run_scenario


def test_a_second_run_into_a_busy_folder_is_refused_and_touches_nothing(tmp_path):
    first = RunFolder(tmp_path / "run").open({"scenario": "a"})
    (tmp_path / "run" / "results.journal").write_bytes(b"rows of the first run")
    with pytest.raises(RunFolderError) as info:
        RunFolder(tmp_path / "run").open({"scenario": "b"})
    assert info.value.errno == errno.EBUSY
    assert f"in use by another run (pid {os.getpid()}" in str(info.value) and "--out" in str(info.value)
    assert (tmp_path / "run" / "results.journal").read_bytes() == b"rows of the first run"
    assert json.loads((tmp_path / "run" / "run.json").read_text())["scenario"] == "a"
    first.close()
    RunFolder(tmp_path / "run").open({"scenario": "b"}).close()  # free again once released


def test_a_killed_run_leaves_a_run_json_that_says_so(tmp_path):
    """run.json is written at the start; a process that dies without a word leaves it at
    ``running``, and load_run, finding the lock free, reports the run as killed."""
    out = tmp_path / "killed"
    child = textwrap.dedent(f"""
        import os
        from orchestrator.recorder import Recorder, RunFolder
        RunFolder({str(out)!r}).open({{"scenario": "k"}})
        recorder = Recorder({str(out)!r}, ["time", "x"])
        for k in range(10):
            recorder.append([k * 0.005, float(k)])
        os.kill(os.getpid(), 9)
    """)
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, timeout=60)
    assert done.returncode == -signal.SIGKILL
    run = load_run(out)
    assert not run.finished and run.metadata["status"] == "killed" and len(run.time) == 10


def test_scenario_names_are_confined_to_a_folder_name(tmp_path):
    for name in ("../../x", "/etc/x", ".hidden", "a/b", ""):
        path = tmp_path / "s.toml"
        path.write_text(f'name = "{name}"\nstop_time = 1.0\n[fmus.plant]\nfmu = "WristPlant"\n')
        with pytest.raises(ScenarioError, match="name must be 1-100 letters"):
            load_scenario(path)


def test_integers_out_of_the_32_bit_range_are_refused():
    with pytest.raises(ScenarioError) as info:
        load_scenario("pd_posture", {"seed": 2**32, "controller.horizon": 2**31})
    message = str(info.value)
    assert "seed must be an integer in [0, 2147483647], got 4294967296" in message
    assert "horizon is a 32-bit Integer, in [-2147483648, 2147483647], got 2147483648" in message


def test_a_diverging_plant_stops_the_run_as_failed_naming_the_output(tmp_path):
    """3000 N*m on the hand once gave 398 NaN rows of 400 and ``completed: true``."""
    with pytest.raises(CosimulationFailed) as info:
        run_scenario("pd_posture", tmp_path / "div", stop_time=0.5, progress=False,
                     overrides={"plant.tau_user_fe": 3000.0})
    assert "plant: fmi2DoStep returned fmi2Error" in str(info.value)
    assert "dq_fe diverged at t = 0.005 s" in str(info.value)
    meta = json.loads((tmp_path / "div" / "run.json").read_text())
    assert meta["status"] == "failed" and not meta["completed"]


def test_a_full_disk_while_recording_is_a_failed_run_with_its_rows_kept(tmp_path, monkeypatch):
    from orchestrator import recorder

    real_append = recorder.Recorder.append

    def append(self, row):
        if self.rows == 50:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_append(self, row)

    monkeypatch.setattr(recorder.Recorder, "append", append)
    with pytest.raises(CosimulationFailed) as info:
        run_scenario("pd_posture", tmp_path / "full", stop_time=1.0, progress=False)
    assert "failed at t = 0.25 s: No space left on device" in str(info.value)
    run = load_run(tmp_path / "full")
    assert run.metadata["status"] == "failed" and len(run.time) == 50


@pytest.mark.slow
def test_sigint_stops_the_run_between_steps_and_keeps_the_rows(tmp_path):
    out = tmp_path / "sigint"
    tremorsim = [sys.executable, "-c", "import sys; from tremorsim.cli import main; sys.exit(main())"]
    child = subprocess.Popen([*tremorsim, "run", "pd_posture", "--stop-time", "2000", "--out", str(out), "--quiet"],
                             preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                             stderr=subprocess.PIPE, text=True)
    while not (out / "results.journal").exists() or (out / "results.journal").stat().st_size < 10_000:
        time.sleep(0.2)
    child.send_signal(signal.SIGINT)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 130 and "interrupted (SIGINT)" in err and "Traceback" not in err
    run = load_run(out)
    assert run.finished and run.metadata["status"] == "interrupted" and len(run.time) > 10
