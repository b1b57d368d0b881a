"""Every controller on two plants: Pinocchio's (the default) and MuJoCo's (`[plant] engine = "mujoco"`), with the
spring wall of eq. (25) or MuJoCo's soft contact (`[environment] contact = "mujoco"`) at μ = 0 and μ = 0.5.

Scenarios `paper` and `panda-wall` (10 s each); controllers pd, nominal, exact, rbf (the scenario's) and parametric.
Per run: the RMS impedance error |x_d − x|, the peak |F_e|, the chattering (total variation of F_x per second) and the
loop's real-time factor (simulated seconds per second of the loop). The period ratio compares each MuJoCo plant with
the Pinocchio plant in the same run, for the same controller: the compiled engine, and its reference path (the
Pinocchio plant stepped from Python as the MuJoCo plant is).

Usage: python benchmarks/bench_plants.py [--duration S] [--out DIR]
Writes plants.md, plants.json and plants.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table
from tqdm import tqdm

from rbfcontrol.errors import SimulationError
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

SCENARIOS = ("paper", "panda-wall")
CONTROLLERS = ("pd", "nominal", "exact", "rbf", "parametric")
#: label -> (scenario overrides, engine of simulate)
PLANTS = {
    "Pinocchio, spring (compiled)": ({}, "auto"),
    "Pinocchio, spring (reference path)": ({}, "reference"),
    "MuJoCo, spring": ({"plant.engine": "mujoco"}, "auto"),
    "MuJoCo, contact μ = 0": ({"plant.engine": "mujoco", "environment.contact": "mujoco"}, "auto"),
    "MuJoCo, contact μ = 0.5": ({"plant.engine": "mujoco", "environment.contact": "mujoco",
                                 "environment.friction": 0.5}, "auto"),
}
BASE, SLOW = "Pinocchio, spring (compiled)", "Pinocchio, spring (reference path)"


def run(name: str, plant: str, controller: str, duration_s: float) -> tuple[Result, float | None]:
    """The run, and the time [s] at which it stopped (a divergence: its log up to there), or None."""
    overrides, engine = PLANTS[plant]
    scenario = apply_overrides(Scenario.load(name), overrides).with_overrides(duration_s=duration_s)
    try:
        return simulate(scenario, controller, engine=engine, log_true_matrices=False), None
    except SimulationError as err:
        assert isinstance(err.result, Result)
        return err.result, err.time_s


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="run length [s] (default 10)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    payload: dict[str, dict[str, dict[str, dict[str, float]]]] = {}
    forces: dict[str, np.ndarray] = {}
    cases = [(s, c, p) for s in SCENARIOS for c in CONTROLLERS for p in PLANTS]
    for name, controller, plant in tqdm(cases, desc="plants", unit="run"):
        result, stopped = run(name, plant, controller, args.duration)
        m = result.metrics
        simulated = args.duration if stopped is None else stopped
        payload.setdefault(name, {}).setdefault(controller, {})[plant] = {
            "rms_impedance_error_mm": m["rms_impedance_error_m"] * 1e3, "peak_force_N": m["peak_force_N"],
            "chattering_N_per_s": m["chattering_N_per_s"], "real_time_factor": simulated / m["loop_seconds"],
            "period_s": m["loop_seconds"] / max(len(result.log["t"]), 1), "stopped_s": stopped}
        if controller == "exact":
            forces[f"{name}|{plant}"] = np.linalg.norm(result.log["F_e"], axis=1)
            forces[f"{name}|{plant}|t"] = result.log["t"]
    args.out.mkdir(parents=True, exist_ok=True)
    ratios = {name: {c: {p: e[p]["period_s"] / e[BASE]["period_s"] for p in PLANTS} for c, e in by.items()}
              for name, by in payload.items()}
    slow = {name: {c: {p: e[p]["period_s"] / e[SLOW]["period_s"] for p in PLANTS} for c, e in by.items()}
            for name, by in payload.items()}
    force_gap = {name: _force_gap(forces, name) for name in SCENARIOS}
    save_json("plants", {"runs": payload, "period_ratio_to_compiled": ratios, "period_ratio_to_reference": slow,
                         "exact_force_gap": force_gap, "duration_s": args.duration}, args.out)
    plot(payload, forces, args.out / "plants.png")
    text = header("Two plants: Pinocchio and MuJoCo")
    text += (f"{args.duration:g} s per run. The MuJoCo plant is the plant's URDF read by MuJoCo's importer "
             "(docs/plants.md), stepped by the package's RK4 on MuJoCo's forward dynamics (in C++); its spring wall is "
             "eq. (25) at the tip MuJoCo places, its contact a sphere at the tip against a box, solref mapped from the "
             "state's inverse mass so that the force follows K_e.\n\n")
    for name in SCENARIOS:
        text += f"## {name}\n\n"
        rows = [(c, p, e["rms_impedance_error_mm"], e["peak_force_N"], e["chattering_N_per_s"],
                 e["real_time_factor"], ratios[name][c][p], slow[name][c][p],
                 "—" if e["stopped_s"] is None else f"{e['stopped_s']:.3f} s")
                for c in CONTROLLERS for p, e in payload[name][c].items()]
        text += table(("controller", "plant", "RMS |x_d − x| [mm]", "peak F_e [N]", "chattering [N/s]",
                       "real-time factor", "period ÷ Pinocchio compiled", "period ÷ Pinocchio reference path",
                       "stopped at"), rows)
        gap = force_gap[name]
        text += ("\nexact's |F_e| against the Pinocchio plant's, where that is above 20 N (largest relative gap): "
                 + ", ".join(f"{p} {g:.3%}" for p, g in gap.items()) + ".\n\n")
    worst_slow = max(r for by in slow.values() for per in by.values() for p, r in per.items()
                     if p.startswith("MuJoCo"))
    spring = max(r for by in ratios.values() for per in by.values() for p, r in per.items() if p == "MuJoCo, spring")
    contact = max(r for by in ratios.values() for per in by.values() for p, r in per.items()
                  if p.startswith("MuJoCo, contact"))
    text += (f"Reading: a MuJoCo period costs at most {spring:.2f}× the Pinocchio plant's with the spring wall and "
             f"{contact:.2f}× with MuJoCo's contact, compiled both (the issue's target is 3×): mujoco_step.cpp is the "
             "package's RK4 on MuJoCo's forward dynamics, called by the compiled period through its address as the "
             "Pinocchio plant's C++ step is; with the contact it maps the solref from the inverse mass at each stage "
             "(a mass-matrix factorisation more) and the period reads F_e from it (rbf_mujoco_contact). Against the "
             "Pinocchio plant's reference path (stepped from Python) a MuJoCo period costs at most "
             f"{worst_slow:.2f}×.\n")
    text += f"\n![plants](plants.png)\n\nRun time: {time.perf_counter() - start:.0f} s.\n"
    (args.out / "plants.md").write_text(text)
    print(f"wrote {args.out / 'plants.md'}")
    return 0


def _force_gap(forces: dict[str, np.ndarray], name: str) -> dict[str, float]:
    """The largest |F − F_Pinocchio| / F_Pinocchio of exact's runs where F_Pinocchio > 20 N, per MuJoCo plant."""
    ref, out = forces[f"{name}|{BASE}"], {}
    for plant in (p for p in PLANTS if p.startswith("MuJoCo")):
        mine = forces[f"{name}|{plant}"]
        rows = min(len(mine), len(ref))  # a run that stopped: its samples
        above = ref[:rows] > 20.0
        out[plant] = float(np.max(np.abs(mine[:rows][above] / ref[:rows][above] - 1.0))) if above.any() else np.nan
    return out


def plot(payload: dict[str, dict[str, dict[str, dict[str, float]]]], forces: dict[str, np.ndarray],
         path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    width = 0.8 / len(PLANTS)
    for col, name in enumerate(SCENARIOS):
        ax = axes[0, col]
        for i, plant in enumerate(PLANTS):
            values = [payload[name][c][plant]["rms_impedance_error_mm"] for c in CONTROLLERS]
            ax.bar(np.arange(len(CONTROLLERS)) + (i - (len(PLANTS) - 1) / 2) * width, values, width, label=plant)
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(CONTROLLERS)), CONTROLLERS)
        ax.set_ylabel("RMS |x_d − x| [mm]")
        ax.set_title(f"{name}: the impedance error on each plant")
        ax.grid(alpha=0.3, axis="y", which="both")
        ax = axes[1, col]
        for plant in PLANTS:
            ax.plot(forces[f"{name}|{plant}|t"], forces[f"{name}|{plant}"], lw=1, label=plant)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("|F_e| [N]")
        ax.set_title(f"{name}: exact's contact force")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Pinocchio's plant against MuJoCo's: spring wall, soft contact at μ = 0 and 0.5")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
