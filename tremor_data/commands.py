"""``tremorsim data ...``: synthetic subjects, record information, spectrograms (a thin
layer over ``tremor_data``; heavy imports happen inside the commands)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from cosim_common.cli_types import positive

DATA_EPILOG = """examples:
  tremorsim data synth                          5 default subjects, 60 s each, into data/synthetic/
  tremorsim data synth --subjects S2 --duration 20 --out /tmp/s2
  tremorsim data synth --format mat             the dataset's MATLAB column layout instead of CSV
  tremorsim data synth --config subjects.json   own subjects, e.g. [{"subject": "S1", "fe_amplitude_deg": 4},
                                                {"subject": "E7", "condition": "essential", "tremor_frequency_hz": 8}]
  tremorsim data info data/synthetic/S1.csv     rates, duration, dominant tremor frequencies
  tremorsim data info recordings/P07.mat --json
  tremorsim data spectrogram data/synthetic/S1.csv --out runs/S1_spectrogram.png
"""


def cmd_synth(args) -> int:
    import math
    from dataclasses import replace

    from tqdm import tqdm
    from tremor_data.synthetic import DEFAULT_SUBJECTS, default_subject, subjects_from_file, write_subject

    if args.config:
        subjects = subjects_from_file(Path(args.config))
    else:
        subjects = [default_subject(n) for n in args.subjects] if args.subjects else list(DEFAULT_SUBJECTS)
    if args.duration is not None:
        subjects = [replace(s, duration_s=args.duration) for s in subjects]
    out = Path(args.out)
    several = len(subjects) > 1
    # one bar over the subjects; a bar over the hand simulation only where one subject is long
    for s in tqdm(subjects, desc="subjects", unit="subject", disable=args.quiet or not several):
        path, truth = write_subject(s, out, fmt=args.format,
                                    progress=not args.quiet and (not several or s.duration_s > 120))
        tqdm.write(f"{s.subject} ({s.condition}): {s.tremor_frequency_hz:g} Hz, FE "
                   f"{math.degrees(truth.fe_amplitude_rad):.2f} deg, delay {s.electromechanical_delay_s * 1e3:.0f} ms"
                   f" -> {path} (+ {path.with_suffix('.json').name}, {s.subject}.truth.npz)")
    return 0


def _load_processed(record_path: str, rate_hz: float):
    from tremor_data.formats import load_record
    from tremor_data.preprocessing import PreprocessSettings, preprocess

    record = load_record(Path(record_path))
    return record, preprocess(record, PreprocessSettings(rate_hz=rate_hz))


def _truth_if_any(record_path: str):
    from tremor_data.synthetic import load_truth, truth_path

    return load_truth(record_path) if truth_path(Path(record_path)).exists() else None


def cmd_info(args) -> int:
    from tremor_data.report import format_summary, record_summary

    record, processed = _load_processed(args.record, args.rate)
    summary = record_summary(record, processed, _truth_if_any(args.record))
    print(json.dumps(summary, indent=2) if args.json else format_summary(summary))
    return 0


def cmd_spectrogram(args) -> int:
    from tremor_data.report import plot_spectrograms

    _, processed = _load_processed(args.record, args.rate)
    out = Path(args.out) if args.out else Path(Path(args.record).stem + "_spectrogram.png")
    print(f"wrote {plot_spectrograms(processed, out, args.max_frequency, args.segment)}")
    return 0


def register_commands(subparsers) -> None:
    raw = argparse.RawDescriptionHelpFormatter
    data = subparsers.add_parser("data", help="tremor recordings: synthetic subjects, info, spectrograms",
                                 epilog=DATA_EPILOG, formatter_class=raw)
    sub = data.add_subparsers(dest="data_command", required=True)

    p = sub.add_parser("synth", help="write synthetic subjects in the dataset's layout, with ground truth",
                       epilog=DATA_EPILOG, formatter_class=raw)
    p.add_argument("--out", default="data/synthetic", help="output folder (default data/synthetic)")
    choice = p.add_mutually_exclusive_group()
    choice.add_argument("--subjects", nargs="+", metavar="NAME", help="default subjects to write (S1..S5; default all)")
    choice.add_argument("--config", metavar="JSON", help="a JSON list of subjects, each an object of "
                        "SubjectSettings fields (a default subject's name as 'subject' starts from it)")
    p.add_argument("--duration", type=positive(), help="seconds per subject (default 60)")
    p.add_argument("--format", choices=("csv", "mat"), default="csv",
                   help="csv (plain format + JSON sidecar, default) or mat (the dataset's column layout)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_synth)

    for name, func, text in (("info", cmd_info, "rates, duration and dominant tremor frequency per channel"),
                             ("spectrogram", cmd_spectrogram, "spectrograms of the EMG envelopes and "
                              "the FE angle as one PNG (thesis Fig. 2.2)")):
        p = sub.add_parser(name, help=text, epilog=DATA_EPILOG, formatter_class=raw)
        p.add_argument("record", help="NAME.csv (with NAME.json) or NAME.mat")
        p.add_argument("--rate", type=positive(), default=1000.0, help="processing rate in Hz (default 1000)")
        if name == "info":
            p.add_argument("--json", action="store_true", help="print the summary as JSON")
        else:
            p.add_argument("--out", help="PNG path (default NAME_spectrogram.png in the current folder)")
            p.add_argument("--max-frequency", type=positive(), default=15.0, help="top of the plot in Hz (default 15)")
            p.add_argument("--segment", type=positive(), default=2.0, help="STFT window in s (default 2)")
        p.set_defaults(func=func)
