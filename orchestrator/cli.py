"""``tremorsim``: the command line, one function per command over the Python API."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

EPILOG = """examples:
  tremorsim build                      build every stale FMU into fmus/
  tremorsim build --force WristPlant   rebuild one FMU
  tremorsim info WristPlant            list its variables (or give a path to any .fmu)
  tremorsim plant-demo --hand mannequin --out runs/plant-demo
"""


def cmd_build(args) -> int:
    from orchestrator.catalog import default_fmu_dir, fmu_spec, project_fmus
    from cosim_common.fmu_build import build_fmu

    dest = Path(args.dest) if args.dest else default_fmu_dir()
    specs = [fmu_spec(n) for n in args.names] if args.names else list(project_fmus())
    for spec in specs:
        result = build_fmu(spec, dest, force=args.force)
        state = "built" if result.rebuilt else "up to date"
        shim = "" if result.status_shim else "  (no status shim: errors reported as PythonFMU does)"
        print(f"{spec.name:<20} {state:<10} {result.path}{shim}")
    return 0


def resolve_fmu(name_or_path: str) -> Path:
    """A path to an .fmu, or the name of one of the project's FMUs (built on demand)."""
    path = Path(name_or_path)
    if path.suffix == ".fmu":
        if not path.exists():
            raise FileNotFoundError(f"no such FMU: {path}")
        return path
    from orchestrator.catalog import default_fmu_dir, fmu_spec
    from cosim_common.fmu_build import build_fmu

    return build_fmu(fmu_spec(name_or_path), default_fmu_dir()).path


def cmd_info(args) -> int:
    from orchestrator.fmu_info import fmu_variables, format_variables

    md, rows = fmu_variables(resolve_fmu(args.fmu))
    print(format_variables(md, rows))
    return 0


def cmd_plant_demo(args) -> int:
    from orchestrator.plant_demo import run_plant_demo

    fmu = resolve_fmu("WristPlant")
    result = run_plant_demo(fmu, Path(args.out), hand_preset=args.hand)
    q = result.final_state
    print(f"hand '{args.hand}': released at 0 rad, held from 0.3 s by tau_exo = "
          f"[{result.holding_torque[0]:+.4f}, {result.holding_torque[1]:+.4f}] N*m "
          f"(balances gravity at q = [{result.hold_pose[0]:+.3f}, {result.hold_pose[1]:+.3f}] rad)")
    print(f"final state: q_rud = {q[0]:+.4f} rad, q_fe = {q[1]:+.4f} rad, "
          f"dq_rud = {q[2]:+.2e} rad/s, dq_fe = {q[3]:+.2e} rad/s")
    print(f"wrote {result.figure} and {result.result_csv}")
    return 0


# Packages that add their own commands: each module has ``register_commands(subparsers)``,
# which adds argparse sub-parsers (light imports only) whose ``func`` takes ``args``.
COMMAND_MODULES: tuple[str, ...] = ()


def make_parser() -> argparse.ArgumentParser:
    from wrist_model.hand import HAND_PRESETS

    parser = argparse.ArgumentParser(
        prog="tremorsim", description="tremor-cosim: co-simulation of tremor-suppressing wrist "
        "exoskeletons (Exudyn plant, MPC, tremor predictor as FMI 2.0 FMUs).",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build the project's FMUs (only what changed)", epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    p.add_argument("--dest", help="output folder (default: fmus/ of the checkout)")
    p.add_argument("--force", action="store_true", help="rebuild even when up to date")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("info", help="list an FMU's variables with causality, unit and start",
                       epilog="example: tremorsim info fmus/WristPlant.fmu")
    p.add_argument("fmu", help="path to an .fmu, or a project FMU name such as WristPlant")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("plant-demo", help="the plant FMU alone: falling hand, then held",
                       epilog="example: tremorsim plant-demo --hand p95_male --out runs/p95")
    p.add_argument("--hand", default="cad", choices=HAND_PRESETS, help="hand preset (default cad)")
    p.add_argument("--out", default="runs/plant-demo", help="output folder (default runs/plant-demo)")
    p.set_defaults(func=cmd_plant_demo)

    import importlib

    for module in COMMAND_MODULES:
        importlib.import_module(module).register_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from cosim_common.fmu_build import FmuBuildError

    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except (KeyError, FileNotFoundError, ValueError, FmuBuildError) as exc:
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        print(f"tremorsim {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
