"""Studies over shipped scenarios: the suppression ratio against the sensor delay
(``tremorsim delay-sweep``, issue [timing])."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

SWEEP_BACKENDS = {"hold": "posture_tremor_mpc_hold", "bmflc": "posture_tremor_mpc_bmflc",
                  "network": "posture_tremor_mpc_network"}
REFERENCE_RUNS = {"gravity FF": "posture_tremor_gravity_ff", "MPC alone": "posture_tremor_mpc",
                  "oracle (upper bound)": "posture_tremor_mpc_oracle"}


@dataclass(frozen=True)
class DelaySweep:
    delays: tuple[float, ...]                        # s
    ratios: dict[str, list[tuple[float, float]]]     # backend -> per delay, [RUD, FE] band RMS / gravity FF
    references: dict[str, tuple[float, float]]       # MPC alone, oracle: the same ratio
    figure: Path
    table: str


def delay_sweep(out_dir: Path, delays=(0.005, 0.01, 0.02, 0.04), overrides: dict | None = None,
                progress: bool = True, log=print) -> DelaySweep:
    """Run MPC + hold / BMFLC / network at each sensor delay (s) on the shipped posture
    scenarios (``overrides`` e.g. replay a subject), and the delay-free references."""
    from orchestrator.metrics import compute_metrics
    from orchestrator.recorder import load_run
    from orchestrator.run import run_scenario

    out_dir = Path(out_dir)
    overrides = dict(overrides or {})

    def run(scenario: str, folder: str, extra: dict) -> object:
        log(f"running {scenario} {extra or ''}".rstrip())
        result = run_scenario(scenario, out_dir / folder, progress=progress, overrides={**overrides, **extra})
        return compute_metrics(load_run(result.out_dir))

    base = run(REFERENCE_RUNS["gravity FF"], "gravity_ff", {})

    def ratio(metrics) -> tuple[float, float]:
        return tuple(m / b for m, b in zip(metrics.tremor_band_rms, base.tremor_band_rms))

    references = {label: ratio(run(scenario, label.split()[0].lower(), {}))
                  for label, scenario in REFERENCE_RUNS.items() if label != "gravity FF"}
    ratios = {backend: [ratio(run(scenario, f"{backend}_{round(d * 1e3)}ms",
                                  {"tremor.tremor_delay": d, "predictor.tremor_delay": d}))
                        for d in delays]
              for backend, scenario in SWEEP_BACKENDS.items()}
    figure = _plot(delays, ratios, references, out_dir / "delay_sweep.png")
    lines = ["tremor-band RMS over gravity feed-forward only, RUD / FE (below 1: suppressed)",
             f"{'delay (ms)':<22}" + "".join(f"{d * 1e3:>14g}" for d in delays)]
    lines += [f"{'MPC + ' + b:<22}" + "".join(f"{r[0]:>7.3f}/{r[1]:<6.3f}" for r in rows) for b, rows in ratios.items()]
    lines += [f"{label:<22}{r[0]:>7.3f}/{r[1]:<6.3f} (any delay)" for label, r in references.items()]
    return DelaySweep(tuple(delays), ratios, references, figure, "\n".join(lines))


def _plot(delays, ratios, references, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=False)
    ms = [d * 1e3 for d in delays]
    for col, (ax, axis) in enumerate(zip(axes, ("RUD", "FE"))):
        for backend, rows in ratios.items():
            ax.plot(ms, [r[col] for r in rows], "o-", label=f"MPC + {backend}")
        for (label, r), style in zip(references.items(), ("k--", "k:")):
            ax.axhline(r[col], color="k", ls=style[1:], lw=1, label=label)
        ax.set_xscale("log")
        ax.set_xticks(ms)
        ax.set_xticklabels([f"{m:g}" for m in ms])
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("sensor delay of the observed tremor (ms)")
        ax.set_ylabel(f"{axis} tremor-band RMS / gravity FF only")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle("Suppression against the sensor delay (lower is better)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
