"""Plant commands: ``tremorsim tawe-map`` (where the TAWE linkage is singular) and
``tremorsim device-emulator`` (the plant as a device on the loopback interface) and
``tremorsim validate-authors`` (the authors' saved runs replayed through the plant)."""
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
    p.add_argument("--out", default="runs/tawe_map.png", help="PNG path (default runs/tawe_map.png; .png is added when missing)")
    p.set_defaults(func=cmd_tawe_map)
    p = subparsers.add_parser(
        "validate-authors", help="replay the thesis authors' saved runs (their repository's Data/) through "
                                 "the plant: open-loop errors and inverse-dynamics residuals, split and serial wrist",
        epilog="examples:\n  tremorsim validate-authors ../Tremor-Suppressing-Exoskeleton\n"
               "  tremorsim validate-authors CHECKOUT --runs arm_no_trem --kinematics split --windows 5",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("path", help="a checkout of github.com/SubhamSS/Tremor-Suppressing-Exoskeleton")
    p.add_argument("--runs", nargs="+", default=None, help="run names (default: arm_no_trem and the four TAWE runs)")
    p.add_argument("--kinematics", nargs="+", default=["split", "serial"], choices=["split", "serial"],
                   help="wrist kinematics to replay with (default both)")
    p.add_argument("--windows", type=int, default=20, help="open-loop windows per run (default 20)")
    p.add_argument("--stride", type=int, default=10, help="inverse dynamics on every n-th interval (default 10)")
    p.set_defaults(func=cmd_validate_authors)

    from plant_exudyn.device_emulator import EmulatorSettings

    defaults = EmulatorSettings()
    p = subparsers.add_parser(
        "device-emulator", help="the plant as a real-time device on 127.0.0.1 (DeviceBridge protocol, "
        "docs/device_protocol.md), with optional latency, jitter and loss",
        epilog="examples:\n  tremorsim device-emulator --set tremor_hold=first_order &\n"
        "  tremorsim run posture_tremor_mpc_device --realtime\n"
        "  tremorsim device-emulator --port 0 --latency 0.0005 --jitter 0.0005 --loss 0.01 --sessions 1",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default=defaults.host, help="loopback address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=defaults.port, help=f"UDP port (default {defaults.port}; 0: any free)")
    for name, unit in (("watchdog", "s"), ("latency", "s"), ("jitter", "s"), ("loss", "probability"),
                       ("idle_exit", "s"), ("max_duration", "s")):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=float, default=getattr(defaults, name),
                       help=f"{_setting_text(EmulatorSettings, name)} ({unit}; default {getattr(defaults, name):g})")
    for name in ("impair_after", "exit_after", "sessions", "seed"):
        p.add_argument(f"--{name.replace('_', '-')}", dest=name, type=int, default=getattr(defaults, name),
                       help=f"{_setting_text(EmulatorSettings, name)} (default {getattr(defaults, name)})")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                   help="a plant setting (those of the WristPlant FMU's parameters), e.g. tremor_hold=first_order; repeatable")
    p.set_defaults(func=cmd_device_emulator)


def _setting_text(settings_class, name: str) -> str:
    import dataclasses

    return next(f.metadata["description"] for f in dataclasses.fields(settings_class) if f.name == name)


def cmd_device_emulator(args) -> int:
    import dataclasses
    import sys

    from cosim_common.cli_types import parse_override
    from plant_exudyn.device_emulator import DeviceEmulator, EmulatorSettings
    from plant_exudyn.settings import PlantSettings

    fields = {f.name for f in dataclasses.fields(PlantSettings)}
    plant = {}
    for text in args.set:
        name, value = parse_override(text)
        if name not in fields:
            raise ValueError(f"--set {name}: not a plant setting; known: {', '.join(sorted(fields))}")
        plant[name] = value
    settings = EmulatorSettings(**{f.name: getattr(args, f.name) for f in dataclasses.fields(EmulatorSettings)})
    emulator = DeviceEmulator(settings, PlantSettings(**plant))
    print(f"device emulator listening on {settings.host}:{emulator.port} (watchdog {settings.watchdog:g} s, "
          f"latency {settings.latency:g} s + [0, {settings.jitter:g}] s, loss {settings.loss:g})", flush=True)
    log = lambda line: print(line, flush=True)
    summary = emulator.serve(log)
    print(f"device emulator stopped: {summary.reason}; {summary.sessions} session(s), {summary.commands} "
          f"command(s), {summary.resends_answered} resend(s) answered, {summary.late_commands} late command(s), "
          f"{summary.watchdog_trips} watchdog trip(s), dropped {summary.dropped_in} in / {summary.dropped_out} "
          f"out, {summary.invalid} ignored", flush=True)
    sys.stdout.flush()
    return 3 if summary.reason.startswith("exit_after") else 0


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
    out = Path(args.out)
    if out.suffix.lower() != ".png":  # matplotlib would add the suffix itself: say the file it writes
        out = out.with_name(out.name + ".png")
    out = plot_singularity_map(rud, fe, sigma, args.hand, out)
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


def cmd_validate_authors(args) -> int:
    from plant_exudyn.authors_replay import FOREARM_RUNS, TAWE_RUNS, format_results, validate_authors

    runs = tuple(args.runs) if args.runs else FOREARM_RUNS + TAWE_RUNS
    results = validate_authors(Path(args.path), runs, tuple(args.kinematics), args.windows, args.stride,
                               progress=lambda r: print(format_results([r]).splitlines()[-1], flush=True))
    print(format_results(results))
    return 0
