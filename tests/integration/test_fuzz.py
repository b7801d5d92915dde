"""The fuzz harness (tests/fuzz_harness.py) on the project's FMUs: a sample by default, every
case under ``slow``. Each case runs in its own process; see the harness for the outcomes."""
from __future__ import annotations

import pytest

from tests.fuzz_harness import fuzz, generate_cases, run_case

FMUS = ("WristPlant", "MPCController", "TremorPredictor", "TremorSource", "ReferenceTrajectory", "UserIntent")
BAD = ("hang", "crash", "abort at exit", "silent non-finite", "error, no message")

# (FMU, case label): each once crashed, aborted or was accepted silently
SAMPLE = (
    ("UserIntent", "exit without enter"),
    ("UserIntent", "enter twice"),
    ("UserIntent", "step after terminate"),
    ("UserIntent", "get FMU state"),
    ("TremorSource", "NaN step"),
    ("ReferenceTrajectory", "zero step"),
    ("TremorPredictor", "time jump"),
    ("MPCController", "unknown Integer"),
    ("WristPlant", "parameter hand_preset='%s%n%x%x'"),
)


@pytest.fixture(scope="module")
def fmu_paths(project_fmu):
    return {name: str(project_fmu(name)) for name in FMUS}


def test_sampled_hostile_calls_are_refused_with_a_message(fmu_paths):
    cases = {(name, c.label): c for name in {n for n, _ in SAMPLE} for c in generate_cases(fmu_paths[name])}
    chosen = [cases[key] for key in SAMPLE]
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        outcomes = list(pool.map(lambda c: run_case(c, timeout=120), chosen))
    problems = [(key, outcome, details.get("calls", details)) for key, (outcome, details) in zip(SAMPLE, outcomes)
                if outcome != "error + message"]
    assert problems == []


@pytest.mark.slow
def test_full_fuzz_has_no_crash_abort_hang_or_silent_non_finite(fmu_paths):
    cases = [case for name in FMUS for case in generate_cases(fmu_paths[name])]
    table = fuzz(cases, timeout=120)
    assert {fmu: {o: counts[o] for o in BAD if counts[o]} for fmu, counts in table.items()} == \
        {fmu: {} for fmu in table}
