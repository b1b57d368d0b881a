"""A plant that is not the model: pd, nominal, rbf and exact against each plant effect alone, then together, and a
sweep of the mass error.

The base is `paper-tuned` with the paper's law (`controller.law = "tracking"`), 10 s. The effects, at the values
of the issue's `paper-mismatch` scenario: the links 30 % heavier (`plant.mass_scale = 1.3`); viscous friction
0.5 N m s/rad and Coulomb friction 2 N m smoothed over 0.01 rad/s on every joint; one control period of delay
(`plant.delay = 1`). `nominal` runs exact's law on the controllers' model (the arm without the changes), `exact` on
the plant's own; neither compensates friction. Reported: the RMS impedance error |x_d − x| over the last 2 s, the
peak contact force and the saturated fraction (no torque limit here: 0), or when and why a run stopped.

Usage: python benchmarks/bench_mismatch.py [--duration 10] [--out DIR]
Writes mismatch.md, mismatch.json and mismatch.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.errors import SimulationError
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

CONTROLLERS = ("pd", "nominal", "rbf", "exact")
MASS = {"plant.mass_scale": 1.3}
FRICTION = {"plant.friction_viscous": 0.5, "plant.friction_coulomb": 2.0, "plant.friction_velocity": 0.01}
DELAY = {"plant.delay": 1}
EFFECTS = {"none": {}, "mass +30 %": MASS, "friction": FRICTION, "delay 1 period": DELAY,
           "mass and friction": {**MASS, **FRICTION}, "all together": {**MASS, **FRICTION, **DELAY}}
MASS_ERRORS = (0.0, 0.1, 0.3, 0.5)


def scenario(overrides: dict[str, object], duration_s: float) -> Scenario:
    return apply_overrides(Scenario.load("paper-tuned"), {"controller.law": "tracking", **overrides}
                           ).with_overrides(duration_s=duration_s)


def run(sc: Scenario, kind: str) -> dict[str, object]:
    """The run's figures, or where it stopped."""
    try:
        result: Result = simulate(sc, kind)
        status = "completed"
    except SimulationError as err:
        result, status = err.result, str(err)  # type: ignore[assignment]
    m = result.metrics
    last = m["rms_impedance_error_last_2s_m"] if status == "completed" else None
    return {"status": status, "rms_last_2s_mm": None if last is None else 1e3 * last, "peak_force_n": m["peak_force_N"],
            "saturated_fraction": m["saturated_fraction"]}


def _cell(value: object) -> object:
    return "stopped" if value is None else value


def figure(effects: dict[str, dict[str, dict[str, object]]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(9, 4.4))
    names = list(effects)
    width = 0.8 / len(CONTROLLERS)
    finite = [r["rms_last_2s_mm"] for by in effects.values() for r in by.values() if r["rms_last_2s_mm"] is not None]
    floor = 0.5 * min(finite)  # [mm] the axis' bottom, where a stopped run is marked
    for i, kind in enumerate(CONTROLLERS):
        values = [effects[name][kind]["rms_last_2s_mm"] for name in names]
        heights = [v if v is not None else np.nan for v in values]
        bars = ax.bar(np.arange(len(names)) + (i - 1.5) * width, heights, width, label=kind)
        for bar, value in zip(bars, values, strict=True):
            if value is None:
                ax.text(bar.get_x() + width / 2, floor * 1.1, "stopped", rotation=90, ha="center", va="bottom",
                        fontsize=7, color=bar.get_facecolor())
    ax.set_yscale("log")
    ax.set_ylim(bottom=floor)
    ax.set_xticks(np.arange(len(names)), names)
    ax.set_ylabel("RMS |x_d − x|, last 2 s [mm]")
    ax.set_title("paper-tuned, the paper's law: each plant effect the model lacks")
    ax.legend(ncol=len(CONTROLLERS), loc="upper center", bbox_to_anchor=(0.5, -0.12), frameon=False)
    ax.grid(True, axis="y", which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "mismatch.png", dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="[s] each run (default 10)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    effects = {name: {kind: run(scenario(extra, args.duration), kind) for kind in CONTROLLERS}
               for name, extra in EFFECTS.items()}
    sweep = {error: {kind: run(scenario({"plant.mass_scale": 1.0 + error}, args.duration), kind)
                     for kind in CONTROLLERS} for error in MASS_ERRORS}
    text = header("A plant that is not the model")
    text += (f"`paper-tuned` with the paper's law (`controller.law = \"tracking\"`), {args.duration:g} s a run; the "
             "plant's changes as the module docstring of `benchmarks/bench_mismatch.py` gives them. RMS impedance "
             "error over the last 2 s [mm] (\"stopped\": the run stopped, the status column below says why), peak "
             "contact force [N].\n\n")
    rows = [(name, *(_cell(effects[name][k]["rms_last_2s_mm"]) for k in CONTROLLERS),
             *(effects[name][k]["peak_force_n"] for k in CONTROLLERS)) for name in EFFECTS]
    text += table(["effect", *(f"{k} [mm]" for k in CONTROLLERS), *(f"{k} peak [N]" for k in CONTROLLERS)], rows)
    text += "\nThe mass error alone (the other effects off):\n\n"
    text += table(["mass error", *(f"{k} [mm]" for k in CONTROLLERS)],
                  [(f"{100 * e:g} %", *(_cell(sweep[e][k]["rms_last_2s_mm"]) for k in CONTROLLERS))
                   for e in MASS_ERRORS])
    stopped = [(name, kind, r["status"]) for name, by in effects.items() for kind, r in by.items()
               if r["status"] != "completed"]
    if stopped:
        text += "\nRuns that stopped:\n\n" + table(["effect", "controller", "status"], stopped)
    both = effects["mass and friction"]
    rbf, nominal = both["rbf"]["rms_last_2s_mm"], both["nominal"]["rms_last_2s_mm"]
    if isinstance(rbf, float) and isinstance(nominal, float):
        text += (f"\nWith the mass error and the friction, rbf ends at {rbf / nominal:.2f}× nominal's error: the "
                 "adaptation takes up the force the model lacks (the plant's heavier links and the friction), where "
                 "nominal keeps the model's. One period of delay is another matter: with paper-tuned's gains the "
                 "paper's law does not survive it, where the model-based laws do.\n")
    text += "\n![each effect](mismatch.png)\n"
    args.out.mkdir(parents=True, exist_ok=True)
    figure(effects, args.out)
    (args.out / "mismatch.md").write_text(text, encoding="utf-8")
    save_json("mismatch", {"duration_s": args.duration, "effects": effects,
                           "mass_sweep": {str(e): v for e, v in sweep.items()}}, args.out)
    print(text)


if __name__ == "__main__":
    main()
