"""The paper's wall task on every arm of example-robot-data with 6 or 7 revolute joints and a fixed base, each from
a scenario that names only the arm (`extends = "panda-wall"`, `[robot] example_robot_data = "NAME"`), fitted to the
arm by `rbfcontrol fit-task` (issue 34), then run with the exact, pd and rbf controllers.

Per arm and controller: the RMS impedance error |x_d − x| [mm], the peak |F_e| [N] and the loop's speed (simulated
seconds per second of the loop). Targets (issue 34): exact below 1 mm, rbf below pd. An arm that cannot be fitted or
run, or misses a target, is a known gap with its one line.

The model loader chooses each arm's tool frame and locks the joints off its chain (docs/arms.md): the source
sets nothing else, and the report gives the frame fit-task wrote.

Usage: python benchmarks/bench_arms.py [--duration S] [--out DIR] [--arms NAME ...]
Writes arms.md and arms.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.errors import RbfControlError
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.fit_task import fit_task, write_fit
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

ARMS = ("ur3", "ur3_limited", "ur5", "ur5_limited", "ur10", "ur10_limited", "panda", "kinova", "z1", "xarm7",
        "talos_arm", "bravo7_gripper", "bravo7_no_ee", "tiago_no_hand")
CONTROLLERS = ("exact", "pd", "rbf")
EXACT_BOUND_MM = 1.0  # [mm] issue 34's target for exact


def source_text(arm: str) -> str:
    """The source scenario: the arm only."""
    return f'extends = "panda-wall"\n\n[robot]\nexample_robot_data = "{arm}"\n'


def one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def bench_arm(arm: str, folder: Path, duration_s: float | None) -> dict[str, Any]:
    """fit-task, then the three controllers' runs of the fitted file; the entry of arms.json."""
    source = folder / f"{arm}.toml"
    source.write_text(source_text(arm))
    entry: dict[str, Any] = {}
    start = time.perf_counter()
    try:
        fit = fit_task(str(source))
    except RbfControlError as err:
        return entry | {"gap": f"fit-task: {one_line(err)}"}
    fitted = folder / f"{arm}-fit.toml"
    write_fit(fit, str(source), fitted)
    entry |= {"fit_s": time.perf_counter() - start, "ee_frame": fit.frame, "center_m": fit.center_m.tolist(),
              "scale": fit.scale, "wall_position_m": fit.wall_position_m, "contact_share": fit.contact_share,
              "depth_mm": 1e3 * fit.depth_m, "tried": fit.tried, "runs": {}}
    scenario = Scenario.load(fitted)
    entry["locked_joints"] = sorted(make_robot(scenario).default_locked)  # off the chain: the loader's default
    if duration_s is not None:
        scenario = scenario.with_overrides(duration_s=duration_s)
    entry["duration_s"] = scenario.duration_s
    for controller in CONTROLLERS:
        try:
            result = simulate(scenario, controller, log_true_matrices=False)
        except RbfControlError as err:
            return entry | {"gap": f"{controller}: {one_line(err)}"}
        m = result.metrics
        entry["runs"][controller] = {"rms_impedance_error_mm": 1e3 * m["rms_impedance_error_m"],
                                     "peak_force_N": m["peak_force_N"],
                                     "real_time_factor": scenario.duration_s / m["loop_seconds"],
                                     "engine": str(result.meta.get("engine", {}).get("path", "?"))}
    runs = entry["runs"]
    misses = []
    if not runs["exact"]["rms_impedance_error_mm"] < EXACT_BOUND_MM:
        misses.append(f"exact's RMS error {runs['exact']['rms_impedance_error_mm']:.3g} mm ≥ {EXACT_BOUND_MM:g} mm")
    if not runs["rbf"]["rms_impedance_error_mm"] < runs["pd"]["rms_impedance_error_mm"]:
        misses.append("rbf's RMS error is not below pd's")
    if misses:
        entry["gap"] = "; ".join(misses)
    return entry


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--arms", nargs="+", default=list(ARMS), choices=ARMS, metavar="NAME")
    args = parser.parse_args()
    start = time.perf_counter()
    payload: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for arm in args.arms:
            payload[arm] = bench_arm(arm, Path(tmp), args.duration)
            print(f"{arm}: {payload[arm].get('gap', 'ok')}", flush=True)
    elapsed = time.perf_counter() - start
    save_json("arms", {"arms": payload, "duration_s": args.duration, "run_time_s": elapsed}, args.out)
    text = header("Every fixed-base 6- and 7-joint arm of example-robot-data: the wall task fitted by fit-task")
    text += ("Each arm from a source that names only it (`extends = \"panda-wall\"`, `[robot] example_robot_data`), "
             "fitted by `rbfcontrol fit-task` (the spiral moved and scaled into the arm's workspace with a 5° joint "
             "margin and cond(J) ≤ max_condition / 10, the wall moved with it, the tool frame chosen), then run. "
             f"Targets: exact < {EXACT_BOUND_MM:g} mm RMS, rbf < pd.\n\n")
    rows = [(arm, e.get("ee_frame"), e.get("scale"), c, r["rms_impedance_error_mm"], r["peak_force_N"],
             r["real_time_factor"], r["engine"])
            for arm, e in payload.items() for c, r in e.get("runs", {}).items()]
    text += table(("arm", "ee_frame (fit-task)", "scale", "controller", "RMS |x_d − x| [mm]", "peak F_e [N]",
                   "loop speed [× real time]", "engine"), rows)
    text += "\n## The fitted tasks\n\n"
    text += table(("arm", "centre [m]", "wall position [m]", "in contact", "depth past the wall [mm]",
                   "candidates screened", "fit-task [s]", "locked by default (off the chain)"),
                  [(arm, str([round(c, 3) for c in e["center_m"]]), e["wall_position_m"],
                    f"{100 * e['contact_share']:.1f} %", e["depth_mm"], e["tried"], e["fit_s"],
                    ", ".join(e["locked_joints"]) or "—") for arm, e in payload.items() if "center_m" in e])
    gaps = {arm: e["gap"] for arm, e in payload.items() if "gap" in e}
    text += "\n## Known gaps\n\n" + ("".join(f"- **{arm}**: {why}\n" for arm, why in gaps.items()) or "None.\n")
    text += (f"\n{len(payload) - len(gaps)} of {len(payload)} arms meet both targets. ur3 of example-robot-data "
             "loads the UR5's URDF (its loader's `urdf_filename`): its rows are the UR5's.\n")
    text += f"\nRun time: {elapsed:.0f} s.\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "arms.md").write_text(text)
    print(f"wrote {args.out / 'arms.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
