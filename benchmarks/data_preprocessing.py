"""Preprocessing cost of one 60 s subject: raw record -> section-2.2 signals -> windows.

Times (median of ``--repeats``), each also as a ratio to two baselines measured in the same
run: loading the raw record from its CSV file, and one plain scipy ``sosfiltfilt`` pass of a
5th-order Butterworth over one sEMG channel. Goal: preprocessing of one 60 s
subject, all channels to windows, under 2 s.

    python benchmarks/data_preprocessing.py [--repeats 5] [--subject S1] [--json out.json]
"""
from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from benchmark_cli import benchmark_parser, write_json

GOAL_S = 2.0


def timed(function, repeats: int) -> float:
    """Median wall time (s) of ``function()`` over ``repeats`` calls after one warm-up."""
    function()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        function()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv=None) -> int:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per case (default 5)")
    parser.add_argument("--subject", default="S1", help="default synthetic subject (default S1)")
    args = parser.parse_args(argv)

    from scipy.signal import butter, sosfiltfilt

    from tremor_data.dataset import TremorDataset
    from tremor_data.formats import load_record
    from tremor_data.preprocessing import PreprocessSettings, preprocess
    from tremor_data.synthetic import default_subject, write_subject

    settings = default_subject(args.subject)
    with tempfile.TemporaryDirectory() as folder:
        path, _ = write_subject(settings, Path(folder))
        load_s = timed(lambda: load_record(path), args.repeats)
        record = load_record(path)
    sos = butter(5, 500.0, "lowpass", fs=record.emg_rate_hz, output="sos")
    filtfilt_s = timed(lambda: sosfiltfilt(sos, record.emg_flexor), args.repeats)

    def to_windows(rate_hz):
        dataset = TremorDataset(preprocess(record, PreprocessSettings(rate_hz=rate_hz)))
        return [dataset.split(name) for name in ("train", "validation", "test")]

    cases = {"preprocess to windows, 1 kHz": timed(lambda: to_windows(1000.0), args.repeats),
             "preprocess to windows, 200 Hz": timed(lambda: to_windows(200.0), args.repeats),
             "preprocess only, 1 kHz": timed(lambda: preprocess(record), args.repeats)}
    windows = sum(len(s) for s in to_windows(1000.0))

    print(f"subject {settings.subject}, {record.duration:.1f} s, sEMG {record.t_emg.size} samples x 2, "
          f"IMU {record.t_imu.size} samples; {windows} windows of 1.0 + 0.1 s at 1 kHz (stride 1 ms)\n")
    print(f"{'case':<34} {'median s':>9} {'/ load CSV':>11} {'/ 1 filtfilt':>13}")
    rows = {"load raw CSV (baseline)": load_s, "one sosfiltfilt pass (baseline)": filtfilt_s, **cases}
    results = {}
    for name, seconds in rows.items():
        results[name] = {"median_s": seconds, "ratio_to_load": seconds / load_s,
                         "ratio_to_filtfilt": seconds / filtfilt_s}
        print(f"{name:<34} {seconds:>9.4f} {seconds / load_s:>11.2f} {seconds / filtfilt_s:>13.1f}")
    goal_met = cases["preprocess to windows, 1 kHz"] < GOAL_S
    print(f"\ngoal: one 60 s subject, all channels to windows, under {GOAL_S:g} s: "
          f"{'met' if goal_met else 'NOT met'}")
    write_json(args.json, {"subject": settings.subject, "duration_s": record.duration,
                           "windows": windows, "results": results,
                           "goal_met": goal_met})
    return 0


if __name__ == "__main__":
    sys.exit(main())
