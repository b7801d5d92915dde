"""Load and run scenarios with the project's catalogue: the API behind ``tremorsim run``.

``fmu = "WristPlant"`` names a project FMU (built on demand) and a bare scenario name a
shipped scenario (``tremorsim scenarios``); paths work as in ``orchestrator.scenario``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from orchestrator import run as _run
from orchestrator import scenario as _scenario
from orchestrator.master import RunResult
from orchestrator.scenario import Scenario
from tremorsim.catalog import PROJECT


def load_scenario(source: str | Path, overrides: dict[str, Any] | None = None,
                  swaps: dict[str, str] | None = None, drop_missing: bool = False) -> Scenario:
    """``orchestrator.scenario.load_scenario`` with the project's FMUs and scenarios."""
    return _scenario.load_scenario(source, overrides, PROJECT, swaps, drop_missing)


def run_scenario(source: str | Path | Scenario, out_dir: Path | None = None, stop_time: float | None = None,
                 realtime: float | None = None, progress: bool = True,
                 overrides: dict | None = None, swaps: dict | None = None,
                 drop_missing: bool = False) -> RunResult:
    """``orchestrator.run.run_scenario`` with the project's FMUs and scenarios."""
    return _run.run_scenario(source, out_dir, stop_time, realtime, progress, overrides, PROJECT,
                             swaps, drop_missing)
