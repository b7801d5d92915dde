"""The plant FMU alone under FMPy: a released hand falls under gravity, then a constant
torque holds it (the README's first command until the scenarios land)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

HOLD_POSE = (0.0, -0.5)  # rad [RUD, FE]: where the constant torque holds the hand


@dataclass(frozen=True)
class PlantDemoResult:
    result_csv: Path
    figure: Path
    final_state: np.ndarray   # [q_rud, q_fe, dq_rud, dq_fe] at the end (rad, rad/s)
    hold_pose: tuple[float, float]
    holding_torque: np.ndarray  # N*m [rud, fe]


def run_plant_demo(fmu_path: Path, out_dir: Path, hand_preset: str = "cad",
                   release_time: float = 0.3, stop_time: float = 6.0,
                   step_size: float = 0.005) -> PlantDemoResult:
    """Simulate ``WristPlant.fmu`` with FMPy: zero torque until ``release_time`` (s), then
    the constant torque that balances gravity at ``HOLD_POSE``; write CSV and PNG."""
    from fmpy import simulate_fmu

    from wrist_model.hand import hand_preset as make_hand

    hand = make_hand(hand_preset)
    holding = hand.holding_torque(np.array(HOLD_POSE))
    # every input of the plant, so that FMPy has none to warn about
    inputs = [f"{channel}_{axis}" for channel in ("tau_exo", "tau_tremor", "dtau_tremor", "tau_user") for axis in ("rud", "fe")]
    signal = np.zeros(4, dtype=[("time", float)] + [(name, float) for name in inputs])
    signal["time"] = (0.0, release_time, release_time, stop_time)
    signal["tau_exo_rud"][2:] = holding[0]
    signal["tau_exo_fe"][2:] = holding[1]
    result = simulate_fmu(str(fmu_path), start_time=0.0, stop_time=stop_time, step_size=step_size,
                          output_interval=step_size, start_values={"hand_preset": hand_preset},
                          input=signal, output=["q_rud", "q_fe", "dq_rud", "dq_fe"])
    out_dir.mkdir(parents=True, exist_ok=True)
    csv = out_dir / "plant_demo.csv"
    np.savetxt(csv, np.column_stack([result[n] for n in result.dtype.names]), delimiter=",",
               header="time_s,q_rud_rad,q_fe_rad,dq_rud_rad_s,dq_fe_rad_s", comments="")
    figure = out_dir / "plant_demo.png"
    _plot(result, signal, figure, hand_preset)
    final = np.array([result[n][-1] for n in ("q_rud", "q_fe", "dq_rud", "dq_fe")])
    return PlantDemoResult(csv, figure, final, HOLD_POSE, holding)


def _plot(result, signal, path: Path, hand_preset: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_q, ax_u) = plt.subplots(2, 1, figsize=(8, 6), sharex=True,
                                     gridspec_kw={"height_ratios": [2, 1]})
    for name, color, target in (("q_rud", "tab:blue", HOLD_POSE[0]), ("q_fe", "tab:orange", HOLD_POSE[1])):
        ax_q.plot(result["time"], np.degrees(result[name]), color=color, label=name)
        ax_q.axhline(np.degrees(target), color=color, ls="--", lw=0.8)
    ax_q.set_ylabel("wrist angle (deg)\n+ radial / + extension")
    ax_q.set_title(f"WristPlant.fmu under FMPy, hand '{hand_preset}': released, then held by a "
                   "constant torque\n(dashed: the pose the torque balances)")
    ax_q.legend(loc="lower right")
    ax_q.grid(alpha=0.3)
    for name, color in (("tau_exo_rud", "tab:blue"), ("tau_exo_fe", "tab:orange")):
        ax_u.step(signal["time"], signal[name], where="post", color=color, label=name)
    ax_u.set_ylabel("torque (N·m)")
    ax_u.set_xlabel("time (s)")
    ax_u.legend(loc="lower right")
    ax_u.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
