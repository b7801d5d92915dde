"""Record the scenario regression references: ``python -m tests.data.scenarios.record_reference_metrics``.

Runs each headline scenario for ``STOP_TIME`` under the master with the project's FMUs and
writes its metrics (``tremorsim.metrics``: tracking, tremor-band RMS, torques, limit
violations, fallbacks; step times are left out, they measure the machine) to
``reference_metrics.json`` beside this file, which
``tests/regression/test_scenario_references.py`` compares against. Rerun it after a change
that is meant to move the closed-loop results, and say in the commit by how much.
"""
from __future__ import annotations

import json
import tempfile
from pathlib import Path

REFERENCE_FILE = Path(__file__).with_name("reference_metrics.json")
STOP_TIME = 3.0  # s: 1 s settling, then 2 s of metrics (10 periods of the slowest tremor)
HEADLINE_SCENARIOS = ("mpc_tracking", "posture_tremor_pd", "posture_tremor_mpc", "posture_tremor_mpc_bmflc",
                      "posture_tremor_mpc_network", "robustness_p95_male", "tracking_user_intent", "tawe_tracking",
                      "tawe_posture_tremor_mpc")
# the metrics compared, with their kind: angles (rad), torques (N*m) or counts
ANGLE_METRICS = ("tracking_rms", "tracking_max", "tremor_band_rms")
TORQUE_METRICS = ("torque_rms", "torque_peak")
COUNT_METRICS = ("samples_outside_rom", "samples_outside_torque_limits", "fallbacks")


def scenario_metrics(name: str, out_dir: Path) -> dict:
    """The compared metrics of shipped scenario ``name`` run for ``STOP_TIME`` into ``out_dir``."""
    from tremorsim.metrics import compute_metrics
    from orchestrator.recorder import load_run
    from tremorsim.run import run_scenario

    run_scenario(name, out_dir, stop_time=STOP_TIME, progress=False)
    metrics = compute_metrics(load_run(out_dir))
    return {key: getattr(metrics, key) for key in ANGLE_METRICS + TORQUE_METRICS + COUNT_METRICS}


def main() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        references = {name: scenario_metrics(name, Path(tmp) / name) for name in HEADLINE_SCENARIOS}
    REFERENCE_FILE.write_text(json.dumps({"stop_time": STOP_TIME, "scenarios": references}, indent=1) + "\n")
    print(f"{REFERENCE_FILE}: {len(references)} scenarios, {STOP_TIME:g} s each")


if __name__ == "__main__":
    main()
