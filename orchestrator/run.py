"""Run a scenario from start to end."""
from __future__ import annotations

from pathlib import Path

from orchestrator.master import CoSimulation, RunResult
from orchestrator.scenario import Catalogue, Scenario, load_scenario


def run_scenario(source: str | Path | Scenario, out_dir: Path | None = None, stop_time: float | None = None,
                 realtime: float | None = None, progress: bool = True,
                 overrides: dict | None = None, catalogue: Catalogue | None = None,
                 swaps: dict | None = None, drop_missing: bool = False) -> RunResult:
    """Load ``source`` (a path, or a name the ``catalogue`` resolves) with ``overrides``,
    ``swaps`` and ``drop_missing`` (see ``load_scenario``; a loaded ``Scenario`` is run as
    it is), run it and record into ``out_dir`` (default ``runs/<scenario name>``). Raises
    ScenarioError for a bad scenario and CosimulationFailed (with the partial result
    recorded) when an FMU fails."""
    scenario = (source if isinstance(source, Scenario)
                else load_scenario(source, overrides, catalogue, swaps, drop_missing))
    out_dir = Path(out_dir) if out_dir is not None else Path("runs") / scenario.name
    with CoSimulation(scenario, out_dir) as cosim:
        return cosim.run(stop_time=stop_time, realtime=realtime, progress=progress)
