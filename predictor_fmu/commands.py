"""``tremorsim predict-eval`` and ``tremorsim bmflc-study``: thin commands over
``predictor_fmu.evaluation`` and ``predictor_fmu.study`` (light imports only here)."""
from __future__ import annotations

import argparse
from pathlib import Path

SIGNAL_HELP = ("tremor record: a CSV file (time_s, tau_tremor_rud_Nm, tau_tremor_fe_Nm at the sample time) "
               "or a named signal: grid, three-component, drifting, parkinsonian, essential "
               "(default parkinsonian)")

PREDICT_EVAL_EPILOG = """examples:
  tremorsim predict-eval                                   thesis BMFLC on the synthetic Parkinsonian tremor
  tremorsim predict-eval --backend hold,bmflc,oracle       BMFLC between the trivial baseline and the upper bound
  tremorsim predict-eval --delay 0.02 --noise 0.01         a 20 ms sensor delay and 0.01 N.m of sensor noise
  tremorsim predict-eval --signal drifting --window 400 --stride 2 --reg 0.01
  tremorsim predict-eval --signal tremor.csv --backend none --out runs/none
  tremorsim predict-eval --replay --signal data/synthetic/S1.csv --window 400 --stride 2 --reg 0.01
"""
STUDY_EPILOG = """examples:
  tremorsim bmflc-study                                    one-at-a-time sweep around the thesis defaults
  tremorsim bmflc-study --signal three-component --window 150,300,400 --reg 50,1,0.01
  tremorsim bmflc-study --mode grid --window 200,400 --stride 1,2 --reg 0.01,1 --band 2-7,3-6.5
  tremorsim bmflc-study --replay --signal data/synthetic/S5.csv --reg 50,1,0.01
"""
DEFAULT_DELAY = 0.005  # s: TremorSourceSettings.tremor_delay's default (one step)
SWEEP_DEFAULTS = {"window": "60,100,200,300,400", "stride": "1,2,5,10", "components": "8,12,24",
                  "reg": "0.01,1,10,100", "weight": "0.1,10", "band": "3-6,2.5-6.5,1-8"}


def _add_record_options(parser) -> None:
    parser.add_argument("--signal", default="parkinsonian", help=SIGNAL_HELP)
    parser.add_argument("--duration", type=float, default=30.0, help="length of a named signal in s (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of a named signal (default 0)")
    parser.add_argument("--sample-time", type=float, default=0.005, help="sample time h in s (default 0.005)")
    parser.add_argument("--replay", action="store_true",
                        help="--signal is a subject recording (tremor_data: CSV + sidecar or .mat): score on the "
                        "tremor torque TremorSource replays from it (FE only, from 1 s into the record)")
    parser.add_argument("--delay", type=float, default=DEFAULT_DELAY,
                        help=f"sensor delay in s, a whole number of samples: the predictor sees the tremor this "
                        f"late and forecasts t + k h of the loop's clock (default {DEFAULT_DELAY:g}: the "
                        f"TremorSource's default; 0 forecasts k h after the newest sample)")
    parser.add_argument("--noise", type=float, default=0.0,
                        help="standard deviation of white sensor noise in N.m, seeded by --seed (default 0)")


def _record(args):
    from predictor_fmu.evaluation import SIGNALS, read_tremor_record, replayed_record, signal_record

    if args.replay:
        return replayed_record(Path(args.signal), args.sample_time)
    if args.signal in SIGNALS:
        return signal_record(args.signal, args.duration, args.sample_time, args.seed)
    return read_tremor_record(Path(args.signal), args.sample_time)


def cmd_predict_eval(args) -> int:
    from predictor_fmu.bmflc import BmflcSettings
    from predictor_fmu.evaluation import (backend_label, evaluate, format_scores, format_summary, plot_scores,
                                          write_scores_csv, write_summary_csv)
    from predictor_fmu.predictor import PredictorSettings

    backends = _backends(args.backend)
    record = _record(args)
    bmflc = BmflcSettings(args.window, args.stride, args.components, args.f_low, args.f_high, args.reg, args.weight)
    out = Path(args.out)
    print(f"the predictor sees the tremor {1e3 * args.delay:g} ms late"
          f"{f' with {args.noise:g} N.m noise' if args.noise else ''}; forecasts are scored at t + k h\n")
    scores_by_label, files = {}, []
    for backend in backends:
        settings = PredictorSettings(backend, record.sample_time, args.history or max(400, args.window), args.delay)
        scores = evaluate(record, settings, bmflc, progress=True, noise=args.noise, seed=args.seed)
        label = backend_label(settings, bmflc)
        scores_by_label[label] = scores
        print(f"{label} on {record.name} ({len(record.time)} samples, {scores.forecasts} forecasts scored)\n")
        print(format_scores(scores, record.sample_time))
        print(f"\nstep cost: median {1e6 * scores.step_time_median:.1f} us, "
              f"p99 {1e6 * scores.step_time_p99:.1f} us\n")
        name = "predict_eval.csv" if len(backends) == 1 else f"predict_eval_{backend}.csv"
        files.append(write_scores_csv(scores, record.sample_time, out / name))
    print(format_summary(scores_by_label, record.sample_time))
    files.append(write_summary_csv(scores_by_label, out / "predict_eval_summary.csv"))
    title = (next(iter(scores_by_label)) if len(backends) == 1 else ", ".join(backends)) + f" on {record.name}"
    files.append(plot_scores(scores_by_label, record.sample_time, title, out / "predict_eval.png"))
    print(f"\nwrote {', '.join(map(str, files))}")
    return 0


# the backends predict-eval can run without a model file (nn needs a checkpoint: not yet here)
EVALUATED_BACKENDS = ("none", "hold", "bmflc", "oracle")


def _backends(text: str) -> list[str]:
    backends = [item.strip() for item in text.split(",") if item.strip()]
    unknown = [b for b in backends if b not in EVALUATED_BACKENDS]
    if unknown or not backends or len(set(backends)) < len(backends):
        raise ValueError(f"--backend takes distinct comma-separated backends out of "
                         f"{', '.join(EVALUATED_BACKENDS)}, got {text!r}")
    return backends


def _list(kind):
    def parse(text: str):
        return [kind(item) for item in text.split(",") if item.strip()]
    return parse


def _bands(text: str):
    bands = []
    for item in text.split(","):
        low, _, high = item.partition("-")
        try:
            bands.append((float(low), float(high)))
        except ValueError:
            raise ValueError(f"--band: a band is LOW-HIGH in Hz (e.g. 2-7), got {item!r}") from None
    return bands


def cmd_bmflc_study(args) -> int:
    from predictor_fmu.bmflc import BmflcSettings
    from predictor_fmu.study import best_case, format_study, run_study, study_rows, study_settings, write_study_csv

    parsers = {"window": _list(int), "stride": _list(int), "components": _list(int), "reg": _list(float),
               "weight": _list(float), "band": _bands}
    texts = {name: getattr(args, name) for name in parsers if getattr(args, name) is not None}
    if not texts and args.mode == "grid":
        raise ValueError("--mode grid needs at least one of --window, --stride, --components, --reg, --weight, --band")
    try:
        given = {name: parsers[name](text) for name, text in (texts or SWEEP_DEFAULTS).items()}
    except ValueError as exc:
        raise ValueError(f"a study list is comma separated numbers: {exc}") from None
    record = _record(args)
    cases = study_settings(given, BmflcSettings(), args.mode)
    results = run_study(record, cases, tremor_delay=args.delay, noise=args.noise, seed=args.seed)
    rows = study_rows(results)
    ms = 1e3 * record.sample_time
    print(f"BMFLC study ({args.mode}) on {record.name}: {len(record.time)} samples seen {1e3 * args.delay:g} ms "
          f"late{f' with {args.noise:g} N.m noise' if args.noise else ''}; R^2 and RMSE are means over RUD and "
          f"FE at k = 1, 10, 20 ({ms:g}, {10 * ms:g}, {20 * ms:g} ms ahead) and over k = 1..20 pooled; "
          f"step = predictor make_step\n")
    print(format_study(rows))
    best = best_case(results)
    if best is not None:
        s = best.settings
        print(f"\nbest R2@20: M={s.window} Delta={s.stride} n={s.components} band {s.f_low:g}-{s.f_high:g} Hz "
              f"S={s.reg:g} U={s.weight:g}")
    print(f"wrote {write_study_csv(rows, Path(args.out) / 'bmflc_study.csv')}")
    return 0


def register_commands(subparsers) -> None:
    backends = ", ".join(EVALUATED_BACKENDS)
    fmt = argparse.RawDescriptionHelpFormatter
    p = subparsers.add_parser("predict-eval", help="score a tremor predictor's forecasts per horizon step",
                              description="RMSE, R^2 and Pearson r of the forecasts per horizon step k = 1..20, "
                              "and the 1-step-ahead error beside the full-horizon one, as tables, CSV files and a "
                              "plot. The oracle backend reads the true future: an upper bound only simulations "
                              "have.", epilog=PREDICT_EVAL_EPILOG, formatter_class=fmt)
    _add_record_options(p)
    p.add_argument("--backend", default="bmflc",
                   help=f"predictor backend, or several comma separated, out of {backends} (default bmflc)")
    p.add_argument("--window", type=int, default=150, help="BMFLC M, samples (default 150)")
    p.add_argument("--stride", type=int, default=5, help="BMFLC Delta (default 5)")
    p.add_argument("--components", type=int, default=16, help="BMFLC n (default 16)")
    p.add_argument("--f-low", type=float, default=2.0, help="BMFLC lowest frequency, Hz (default 2)")
    p.add_argument("--f-high", type=float, default=7.0, help="BMFLC highest frequency, Hz (default 7)")
    p.add_argument("--reg", type=float, default=50.0, help="BMFLC S = reg * I (default 50)")
    p.add_argument("--weight", type=float, default=1.0, help="BMFLC U = weight * I (default 1)")
    p.add_argument("--history", type=int, help="history buffer, samples (default max(400, window))")
    p.add_argument("--out", default="runs/predict-eval", help="output folder (default runs/predict-eval)")
    p.set_defaults(func=cmd_predict_eval)

    p = subparsers.add_parser("bmflc-study", help="BMFLC parametric study (thesis 3.2.4): error and step cost",
                              description="Forecast error and cost per step of BMFLC over M, Delta, n, S, U and "
                              "the band. Lists are comma separated; 'sweep' varies one at a time around the "
                              "thesis defaults (M=150, Delta=5, n=16, 2-7 Hz, S=50, U=1), 'grid' tries every "
                              "combination.", epilog=STUDY_EPILOG, formatter_class=fmt)
    _add_record_options(p)
    p.add_argument("--mode", default="sweep", choices=("sweep", "grid"), help="sweep (default) or grid")
    p.add_argument("--window", help=f"M values, samples (sweep default {SWEEP_DEFAULTS['window']})")
    p.add_argument("--stride", help=f"Delta values (sweep default {SWEEP_DEFAULTS['stride']})")
    p.add_argument("--components", help=f"n values (sweep default {SWEEP_DEFAULTS['components']})")
    p.add_argument("--reg", help=f"S values (sweep default {SWEEP_DEFAULTS['reg']})")
    p.add_argument("--weight", help=f"U values (sweep default {SWEEP_DEFAULTS['weight']})")
    p.add_argument("--band", help=f"bands LOW-HIGH Hz (sweep default {SWEEP_DEFAULTS['band']})")
    p.add_argument("--out", default="runs/bmflc-study", help="output folder (default runs/bmflc-study)")
    p.set_defaults(func=cmd_bmflc_study)
