"""The pacer's schedule, catch-up policies and statistics on a scripted clock, against
schedules worked out by hand."""
import pytest

from orchestrator import pacing
from orchestrator.pacing import Pacer, RealtimeOptions

MS = 1e-3


class ScriptedClock:
    """perf_counter and sleep of a clock that only moves when told (sleep wakes exactly)."""

    def __init__(self):
        self.now = 0.0

    def perf_counter(self):
        self.now += 1e-7  # reading the clock takes 0.1 us, so the spin loop ends
        return self.now

    def sleep(self, seconds):
        self.now += seconds


def paced(monkeypatch, policy, works_ms, period_ms=5.0, wait="sleep"):
    clock = ScriptedClock()
    monkeypatch.setattr(pacing, "time", clock)
    pacer = Pacer(period_ms * MS, RealtimeOptions(1.0, policy, wait=wait))
    pacer.start()
    starts = []
    for work in works_ms:
        start = clock.perf_counter()
        starts.append(start)
        clock.now += work * MS
        pacer.finish_step(start)
    return pacer.report(), starts


def test_skip_counts_one_long_step_once_and_moves_the_schedule(monkeypatch):
    report, starts = paced(monkeypatch, "skip", [1, 1, 12, 1, 1])
    assert report.deadline_misses == 1
    assert report.lateness["max"] == pytest.approx(7 * MS, abs=1e-6)   # released at 10, due 15, ended 22
    assert report.schedule_slip == pytest.approx(7 * MS, abs=1e-6)
    assert starts[3] == pytest.approx(22 * MS, abs=1e-6)               # at once after the miss
    assert starts[4] == pytest.approx(27 * MS, abs=1e-6)               # then every 5 ms from there


def test_run_late_keeps_the_schedule_and_runs_late_steps_back_to_back(monkeypatch):
    report, starts = paced(monkeypatch, "run-late", [1, 1, 12, 1, 1])
    # step 2 due 15 ends 22 (7 late); step 3 released 15, due 20, runs 22-23 (3 late);
    # step 4 released 20, due 25, runs 23-24: on time; step 5 starts on the schedule at 25
    assert report.deadline_misses == 2
    assert report.lateness["max"] == pytest.approx(7 * MS, abs=1e-6)
    assert starts[3] == pytest.approx(22 * MS, abs=1e-6) and starts[4] == pytest.approx(23 * MS, abs=1e-6)
    assert report.schedule_slip == 0.0


def test_step_time_and_wake_up_jitter_are_measured_per_step(monkeypatch):
    report, starts = paced(monkeypatch, "skip", [1, 2, 3, 4])
    assert report.deadline_misses == 0 and report.lateness["max"] == 0.0
    assert report.step_time["max"] == pytest.approx(4 * MS, abs=1e-6)
    assert report.step_time["p50"] == pytest.approx(2.5 * MS, abs=1e-6)
    assert 0.0 <= report.wakeup_jitter["max"] < 1e-6       # the scripted sleep wakes exactly
    assert starts == pytest.approx([0, 5 * MS, 10 * MS, 15 * MS], abs=1e-6)


def test_spinning_keeps_the_same_schedule_without_sleeping(monkeypatch):
    slept = []
    monkeypatch.setattr(ScriptedClock, "sleep", lambda self, seconds: slept.append(seconds))
    report, starts = paced(monkeypatch, "skip", [1, 2, 3, 4], wait="spin")
    assert not slept
    assert report.deadline_misses == 0
    assert starts == pytest.approx([0, 5 * MS, 10 * MS, 15 * MS], abs=1e-6)
    assert 0.0 <= report.wakeup_jitter["max"] < 1e-6


@pytest.mark.parametrize("options, words", [
    (RealtimeOptions(0.0), "realtime factor must be a finite number > 0, got 0.0"),
    (RealtimeOptions(-2.0), "got -2.0"),
    (RealtimeOptions(1.0, "catch-up"), "catch_up must be one of skip, run-late"),
    (RealtimeOptions(1.0, priority=0), "priority must be an integer in [1, 99]"),
    (RealtimeOptions(1.0, pin_cpu=4096), "pin_cpu must be one of the CPUs"),
    (RealtimeOptions(1.0, wait="yield"), "wait must be one of sleep, spin, got 'yield'"),
])
def test_bad_options_are_refused_naming_the_field(options, words):
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        options.validate_or_raise()


def test_the_set_up_is_frozen_for_the_garbage_collector_during_the_run_and_only_then():
    import gc

    made_before = [object() for _ in range(3)]   # a container the collector tracks
    pacer = Pacer(5 * MS, RealtimeOptions(1.0))
    pacer.claim_cpu()
    try:
        assert gc.get_freeze_count() > 0
        assert all(obj is not made_before for obj in gc.get_objects())   # out of every generation
        assert any("gc.freeze" in line for line in pacer.setup)
    finally:
        pacer.release_cpu()
    assert gc.get_freeze_count() == 0
    assert any(obj is made_before for obj in gc.get_objects())
