"""Soak: the heaviest loop (``posture_tremor_mpc_network``) for a long simulated time,
recording to disk as ``tremorsim run`` does, with the process's resident memory sampled
while it steps and while the results are finalised.

Reports the RSS slope while stepping (MiB per 100 s simulated, least squares over the second
half of the run, after the warm-up), the peak while stepping, and what finalising adds to
that peak (a ratio within the same run; goal: finalise adds < 10 %).

    python benchmarks/soak.py [--stop-time 600] [--out runs/soak] [--json out.json]
"""
from __future__ import annotations

import os
import resource
import sys
import threading
import time
from pathlib import Path

import numpy as np

from benchmark_cli import benchmark_parser, write_json

GOAL_FINALISE_RATIO = 0.10
PAGE = os.sysconf("SC_PAGE_SIZE")


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE / 2**20


class Sampler(threading.Thread):
    """RSS every ``period`` s, tagged with the phase and the simulated time."""

    def __init__(self, cosim, period: float = 0.25):
        super().__init__(daemon=True)
        self.cosim, self.period = cosim, period
        self.phase, self.samples, self._done = "stepping", [], threading.Event()

    def run(self) -> None:
        while not self._done.wait(self.period):
            self.samples.append((self.phase, self.cosim.time, rss_mib()))

    def finish(self) -> None:
        self._done.set()
        self.join()


def soak(stop_time: float, out_dir: Path) -> dict:
    from orchestrator import recorder
    from orchestrator.master import CoSimulation
    from tremorsim.run import load_scenario

    scenario = load_scenario("posture_tremor_mpc_network")
    with CoSimulation(scenario, out_dir) as cosim:
        sampler = Sampler(cosim)
        original = recorder.Recorder.finalize
        peaks = {}

        def finalize(self, metadata):
            peaks["stepping"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            sampler.phase = "finalise"
            start = time.perf_counter()
            try:
                return original(self, metadata)
            finally:
                peaks["finalise_s"] = time.perf_counter() - start
                peaks["after"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

        recorder.Recorder.finalize = finalize
        sampler.start()
        try:
            result = cosim.run(stop_time=stop_time, progress=False)
        finally:
            sampler.finish()
            recorder.Recorder.finalize = original
    stepping = np.array([(t, rss) for phase, t, rss in sampler.samples if phase == "stepping"])
    late = stepping[stepping[:, 0] >= stepping[-1, 0] / 2]
    slope = float(np.polyfit(late[:, 0], late[:, 1], 1)[0]) * 100.0 if len(late) > 2 else float("nan")
    finalise = [rss for phase, _, rss in sampler.samples if phase == "finalise"]
    return {
        "scenario": scenario.name, "simulated_s": result.steps_done * scenario.step_size,
        "steps": result.steps_done, "wall_s": result.wall_time,
        "rss_start_mib": float(stepping[0, 1]), "rss_end_of_stepping_mib": float(stepping[-1, 1]),
        "rss_slope_mib_per_100s": slope,
        "peak_stepping_mib": peaks["stepping"], "peak_after_finalise_mib": peaks["after"],
        "finalise_sampled_max_mib": max(finalise) if finalise else None,
        "finalise_adds": peaks["after"] / peaks["stepping"] - 1.0, "finalise_s": peaks["finalise_s"],
        "results_csv_mib": (out_dir / "results.csv").stat().st_size / 2**20,
    }


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--stop-time", type=float, default=600.0, help="simulated s (default 600)")
    parser.add_argument("--out", default="runs/soak", help="run folder")
    args = parser.parse_args(argv)
    report = soak(args.stop_time, Path(args.out))
    for key, value in report.items():
        print(f"{key:28} {value:.4g}" if isinstance(value, float) else f"{key:28} {value}")
    verdict = "meets" if report["finalise_adds"] < GOAL_FINALISE_RATIO else "misses"
    print(f"finalise adds {report['finalise_adds']:.1%} to the stepping peak: {verdict} the "
          f"< {GOAL_FINALISE_RATIO:.0%} goal")
    write_json(args.json, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
