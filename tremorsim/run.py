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
    """``orchestrator.scenario.load_scenario`` with the project's FMUs and scenarios; an
    override of the controller's nominal model also sets the estimator's that feeds it
    (``tremorsim.measured_loop.linked_overrides``)."""
    return _scenario.load_scenario(source, _linked(source, overrides), PROJECT, swaps, drop_missing)


def _linked(source, overrides: dict | None) -> dict | None:
    """``overrides`` with the estimator's nominal model following the controller's, for a
    TOML scenario (a file or a shipped name)."""
    if not overrides or isinstance(source, Scenario):
        return overrides
    import tomllib

    from tremorsim.measured_loop import linked_overrides

    try:
        path = _scenario.resolve_scenario_path(source, PROJECT)
        definition = tomllib.loads(path.read_text()) if path.suffix == ".toml" else {}
    except (_scenario.ScenarioError, OSError, tomllib.TOMLDecodeError):
        return overrides   # the loader reports it
    return linked_overrides(definition, overrides)


def run_scenario(source: str | Path | Scenario, out_dir: Path | None = None, stop_time: float | None = None,
                 realtime: float | None = None, progress: bool = True,
                 overrides: dict | None = None, swaps: dict | None = None,
                 drop_missing: bool = False) -> RunResult:
    """``orchestrator.run.run_scenario`` with the project's FMUs and scenarios."""
    return _run.run_scenario(source, out_dir, stop_time, realtime, progress, _linked(source, overrides),
                             PROJECT, swaps, drop_missing)



def run_metrics(scenario: str, run_dir: Path, overrides: dict, progress: bool = False):
    """Run shipped ``scenario`` into ``run_dir`` with ``overrides``: (RunMetrics, RunData)."""
    from orchestrator.recorder import load_run
    from tremorsim.metrics import compute_metrics

    result = run_scenario(scenario, run_dir, progress=progress, overrides=overrides)
    run = load_run(result.out_dir)
    return compute_metrics(run), run


def run_many(runs: dict, jobs: int = 1, progress: bool = False, log=print) -> dict:
    """``runs``: key -> (scenario, folder, overrides); each run's (RunMetrics, RunData),
    ``jobs`` at a time in worker processes (each FMU instance is its own, so runs are
    independent; 1: in this process, in order). Progress lines go to ``log`` as runs finish.
    The project's FMUs are built first: workers building the same FMU at once would load
    each other's half-written archives."""
    from cosim_common.fmu_build import build_fmu
    from tremorsim.catalog import default_fmu_dir, project_fmus

    for spec in project_fmus():
        if build_fmu(spec, default_fmu_dir()).rebuilt:
            log(f"built {spec.name}.fmu")
    if jobs <= 1:
        results = {}
        for key, (scenario, folder, overrides) in runs.items():
            log(f"running {scenario} -> {folder}")
            results[key] = run_metrics(scenario, folder, overrides, progress)
        return results
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # fresh interpreters: a forked worker inherits the locks of this process's threads (BLAS,
    # torch, a loaded FMU) held by no one, and a run in it waited on one for good
    with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(run_metrics, *spec): key for key, spec in runs.items()}
        results = {}
        for done, future in enumerate(as_completed(futures), 1):
            key = futures[future]
            results[key] = future.result()
            log(f"finished {runs[key][0]} -> {runs[key][1]} ({done}/{len(runs)})")
        return {key: results[key] for key in runs}
