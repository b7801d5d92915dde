"""Plots of recorded runs (``tremorsim plot``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from orchestrator.recorder import load_run
from orchestrator.scenario import glob_regex

ANGLE_UNITS = ("q_", "ref_q_", "dq_")


def plot_signals(run_dirs: list[Path], patterns: list[str], out: Path) -> Path:
    """One panel per signal pattern match, every run overlaid; angles shown in degrees."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = [load_run(d) for d in run_dirs]
    names: list[str] = []
    for pattern in patterns:
        regex = glob_regex(pattern)
        hits = [n for n in runs[0].signals if n != "time" and regex.match(n)]
        if not hits:
            raise KeyError(f"no recorded signal matches {pattern!r}; recorded: "
                           + ", ".join(n for n in runs[0].signals if n != "time"))
        names += [h for h in hits if h not in names]
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 2.2 * len(names) + 0.6), sharex=True, squeeze=False)
    for ax, name in zip(axes[:, 0], names):
        variable = name.split(".", 1)[1]
        in_degrees = variable.startswith(ANGLE_UNITS)
        for run in runs:
            values = run[name]
            ax.plot(run.time, np.degrees(values) if in_degrees else values,
                    label=run.path.name + ("" if run.finished else " (unfinished)"))
        unit = ("deg" if variable.startswith(("q_", "ref_q_")) else "deg/s") if in_degrees else \
            ("s" if variable.endswith("_time") else "")
        ax.set_ylabel(f"{name}\n({unit})" if unit else name, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
