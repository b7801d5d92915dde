"""The DeviceBridge FMU against the device emulator in its own process on 127.0.0.1:
the same loop as with the in-process plant, and the documented faults (emulator killed,
answers lost, answers delayed beyond the watchdog): the run stops with fmi2Error or goes
on with the losses counted, and every step before is kept."""
import json
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from orchestrator.master import CosimulationFailed
from orchestrator.recorder import load_run
from tremorsim.run import run_scenario

PLANT = ["--set", "hand_preset=cad", "--set", "tremor_hold=first_order"]
STATE = ("plant.q_rud", "plant.q_fe", "plant.dq_rud", "plant.dq_fe")


class Emulator:
    """``tremorsim device-emulator`` as a child process on a free port, bounded in time."""

    def __init__(self, *options: str):
        # the device's watchdog: generous unless a test sets it (this machine may be shared)
        watchdog = [] if "--watchdog" in options else ["--watchdog", "10"]
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tremorsim.cli", "device-emulator", "--port", "0", "--idle-exit", "120",
             "--max-duration", "600", *PLANT, *watchdog, *options],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        first = self.process.stdout.readline()
        assert "listening on 127.0.0.1:" in first, first + self.process.stdout.read()
        self.port = int(first.split("127.0.0.1:")[1].split()[0])

    def stop(self) -> str:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        out, _ = self.process.communicate(timeout=10)
        return out


@pytest.fixture
def emulator():
    started = []

    def start(*options):
        started.append(Emulator(*options))
        return started[-1]

    yield start
    for process in started:
        process.stop()


def device_overrides(port: int, **bridge) -> dict:
    # offline comparison: a wall-clock QP budget would make the runs depend on the load, and
    # so would a tight watchdog on a machine shared by several jobs
    overrides = {"plant.device_port": port, "controller.time_budget": 10.0, "plant.watchdog": 5.0}
    overrides.update({f"plant.{k}": v for k, v in bridge.items()})
    return overrides


@pytest.fixture(scope="module")
def in_process_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("in_process")
    run_scenario("posture_tremor_mpc", out, stop_time=1.0, progress=False)
    return load_run(out)


def test_the_loop_through_the_device_equals_the_in_process_plant(emulator, in_process_run, tmp_path):
    """The emulator integrates the same plant core with the same held inputs: the recorded
    states equal the in-process run's exactly; the counters are outputs of every step."""
    device = emulator("--sessions", "1")
    run_scenario("posture_tremor_mpc_device", tmp_path, stop_time=1.0, progress=False,
                 overrides=device_overrides(device.port))
    run = load_run(tmp_path)
    for name in STATE + ("controller.tau_exo_rud", "controller.tau_exo_fe"):
        np.testing.assert_array_equal(run[name], in_process_run[name], err_msg=name)
    assert run["plant.device_time"][-1] > run["plant.device_time"][1] > 0.0
    assert np.all(run["plant.round_trip_time"][1:] > 0.0)
    summary = device.stop()
    assert "1 session(s), 200 command(s)" in summary


def test_lost_datagrams_are_resent_counted_and_change_nothing(emulator, in_process_run, tmp_path):
    """10 % of the datagrams lost either way: every loss costs one timeout and a resend, the
    device answers a resent step from its cache, so the states still equal the reference."""
    device = emulator("--loss", "0.1", "--seed", "4", "--sessions", "1")
    run_scenario("posture_tremor_mpc_device", tmp_path, stop_time=1.0, progress=False,
                 overrides=device_overrides(device.port, timeout=0.003))
    run = load_run(tmp_path)
    for name in STATE:
        np.testing.assert_array_equal(run[name], in_process_run[name], err_msg=name)
    lost = run["plant.lost_packets"]
    assert lost[-1] >= 10 and np.all(np.diff(lost) >= 0)


def _expect_stop(tmp_path, port, stop_time, **bridge) -> CosimulationFailed:
    with pytest.raises(CosimulationFailed) as info:
        run_scenario("posture_tremor_mpc_device", tmp_path, stop_time=stop_time, progress=False,
                     overrides=device_overrides(port, **bridge))
    return info.value


def test_answers_delayed_beyond_the_watchdog_stop_the_run_and_keep_every_step_before(emulator, tmp_path):
    device = emulator("--impair-after", "50", "--latency", "1.0")
    failure = _expect_stop(tmp_path, device.port, 1.0, watchdog=0.6, timeout=0.1)
    assert failure.result.steps_done == 50
    assert "plant: fmi2DoStep returned fmi2Error at t = 0.25 s" in str(failure)
    assert "within the watchdog of 0.6 s" in str(failure)
    run = load_run(tmp_path)
    assert len(run.time) == 50 and run.time[-1] == pytest.approx(0.245)
    assert json.loads((tmp_path / "run.json").read_text())["failure"]


def test_a_killed_emulator_stops_the_run_and_keeps_every_step_before(emulator, tmp_path):
    """SIGKILL once the run has recorded 100 steps (its journal grows by one row a step)."""
    from orchestrator.recorder import JOURNAL, JOURNAL_COLUMNS

    device = emulator()
    journal, stop = tmp_path / JOURNAL, threading.Event()

    def kill_mid_run():
        while not stop.wait(0.01):
            if journal.exists() and journal.stat().st_size > 0:
                row_bytes = 8 * len(json.loads((tmp_path / JOURNAL_COLUMNS).read_text()))
                if journal.stat().st_size >= 100 * row_bytes:
                    device.process.kill()
                    return

    killer = threading.Thread(target=kill_mid_run, daemon=True)
    killer.start()
    try:
        failure = _expect_stop(tmp_path, device.port, 60.0, watchdog=2.0)
    finally:
        stop.set()
        killer.join()
    steps = failure.result.steps_done
    assert 100 <= steps < 12000
    assert "no valid answer from the device" in str(failure)
    run = load_run(tmp_path)
    assert len(run.time) == steps and np.all(np.isfinite(run["plant.q_fe"]))


def test_a_pause_longer_than_the_device_watchdog_puts_it_in_its_safe_state(emulator):
    """The device's own watchdog: the host stops sending for longer than it; the device
    holds zero exo torque and lets the plant run on its clock, and says so in every
    answer, which the bridge turns into an error."""
    from device_bridge.bridge import BridgeSettings, DeviceBridgeCore, DeviceError

    device = emulator("--watchdog", "0.05")
    bridge = DeviceBridgeCore(BridgeSettings(device_port=device.port))
    try:
        bridge.connect(0.0)
        for k in range(5):
            bridge.make_step((k + 1) * 0.005, [0.0] * 8)
        time.sleep(0.3)
        with pytest.raises(DeviceError, match="safe state"):
            bridge.make_step(0.030, [0.0] * 8)
    finally:
        bridge.close()
    assert "no command for 0.05 s (watchdog), safe state" in device.stop()
