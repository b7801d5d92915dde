"""Plant commands: ``tremorsim tawe-map`` (where the TAWE linkage is singular)."""
from __future__ import annotations

import argparse
from pathlib import Path


def register_commands(subparsers) -> None:
    p = subparsers.add_parser(
        "tawe-map", help="figure: the TAWE closure Jacobian's smallest singular value over RUD x FE",
        epilog="examples:\n  tremorsim tawe-map\n  tremorsim tawe-map --hand mannequin --points 31 --out tawe_map.png",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hand", default="cad", help="hand preset (default cad)")
    p.add_argument("--points", type=int, default=21, help="grid points per axis (default 21)")
    p.add_argument("--out", default="runs/tawe_map.png", help="PNG path (default runs/tawe_map.png)")
    p.set_defaults(func=cmd_tawe_map)


def cmd_tawe_map(args) -> int:
    import numpy as np

    from plant_exudyn.settings import PlantSettings
    from wrist_model import hand_preset
    from wrist_model.tawe import singularity_map

    if args.points < 2:
        raise ValueError(f"--points must be >= 2, got {args.points}")
    stops = PlantSettings()
    rud = np.linspace(stops.stop_rud_lower, stops.stop_rud_upper, args.points)
    fe = np.linspace(stops.stop_fe_lower, stops.stop_fe_upper, args.points)
    sigma = singularity_map(hand_preset(args.hand), rud, fe)
    out = plot_singularity_map(rud, fe, sigma, args.hand, Path(args.out))
    i, j = np.unravel_index(np.argmin(sigma), sigma.shape)
    print(f"smallest singular value {sigma[i, j]:.4f} at q_rud = {rud[i]:+.3f} rad, q_fe = {fe[j]:+.3f} rad "
          f"(largest {sigma.max():.4f}); wrote {out}")
    return 0


def plot_singularity_map(rud, fe, sigma, hand: str, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 5))
    mesh = ax.pcolormesh(np.degrees(fe), np.degrees(rud), sigma, shading="auto", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="smallest singular value of dr/dw")
    ax.contour(np.degrees(fe), np.degrees(rud), sigma, colors="white", linewidths=0.5)
    ax.add_patch(plt.Rectangle((-75, -45), 150, 70, fill=False, ec="red", ls="--", label="thesis range of motion"))
    ax.set_xlabel("FE (deg, + extension)")
    ax.set_ylabel("RUD (deg, + radial)")
    ax.set_title(f"TAWE loop closure conditioning, hand '{hand}' (0 = singular)")
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
