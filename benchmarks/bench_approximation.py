"""What can the RBF networks represent, and what do they learn online?

Offline: the GL networks are fitted by least squares (rbfcontrol.control.fitting) to Pinocchio's D_x, C_x, G_x on
states sampled in a tube around the paper's path (5 cm, ±0.2 m/s around the impedance path), and scored on
held-out states of the same tube: relative Frobenius error ‖M̂ - M‖/‖M‖, median and 95th percentile,
against node count and width rule. Online: the networks learned by the adaptive law in a `simulate` run
(paper and paper-tuned scenarios) are scored on the same held-out states.

Usage: python benchmarks/bench_approximation.py [--train N] [--test N] [--out DIR]
Writes approximation.md, approximation.json and approximation.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.control import fitting
from rbfcontrol.scenario.build import make_controller, make_robot, plan_run
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.sampling import tube_samples

NODE_COUNTS = (5, 10, 20, 40, 80, 160)
#: (label, centre rule, width rule, width b, width factor)
RULES = (
    ("textbook: line ±1.5, b = 10", "line", "fixed", 10.0, 1.0),
    ("line ±1.5, b from spacing ×2", "line", "spacing", 10.0, 2.0),
    ("path, b from spacing ×1", "path", "spacing", 10.0, 1.0),
    ("path, b from spacing ×2", "path", "spacing", 10.0, 2.0),
    ("path, b from spacing ×3", "path", "spacing", 10.0, 3.0),
)
TARGET_MEDIAN = 0.05  # the bar: under 5 % median relative error on D_x and G_x


def networks_for(scenario: Scenario, robot, run_plan, rule: tuple, nodes: int):  # type: ignore[no-untyped-def]
    _, centres, width_rule, width, factor = rule
    sc = dataclasses.replace(scenario, rbf=dataclasses.replace(scenario.rbf, centres=centres, nodes=nodes,
                                                               width_rule=width_rule, width=width,
                                                               width_factor=factor))
    return make_controller(sc, "rbf", robot, run_plan).networks


def summary(errors: dict[str, np.ndarray]) -> dict[str, tuple[float, float]]:
    return {k: (float(np.median(v)), float(np.percentile(v, 95))) for k, v in errors.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train", type=int, default=3000, help="training states (default 3000)")
    parser.add_argument("--test", type=int, default=1000, help="held-out states (default 1000)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    scenario = Scenario.load("paper-tuned")
    robot = make_robot(scenario)
    run_plan = plan_run(scenario, robot)
    train = tube_samples(robot, run_plan, args.train, seed=1)
    test = tube_samples(robot, run_plan, args.test, seed=2)

    results: dict[str, dict[int, dict[str, tuple[float, float]]]] = {}
    for rule in RULES:
        results[rule[0]] = {}
        for nodes in NODE_COUNTS:
            nets = networks_for(scenario, robot, run_plan, rule, nodes)
            fitting.fit(nets, train)
            results[rule[0]][nodes] = summary(fitting.relative_errors(nets, test))
            print(f"{rule[0]:<32s} {nodes:4d} nodes: " + ", ".join(
                f"{k} {v[0]:.2%}" for k, v in results[rule[0]][nodes].items()), flush=True)

    online, refs = {}, {}
    for name in ("paper", "paper-tuned"):
        sc = Scenario.load(name)
        rob = make_robot(sc)
        ctrl = make_controller(sc, "rbf", rob, plan_run(sc, rob))
        result = simulate(sc, ctrl, references=True)  # + capacity and least-squares ceiling of the run's data
        online[name] = summary(fitting.relative_errors(ctrl.networks, test))
        refs[name] = {f"{what}_{q}": result.metrics[f"{what}_rel_err_{q}"]
                      for what in ("heldout", "capacity", "ceiling") for q in ("Dx", "Cx_dx", "Gx")}
        print(f"online, {name}: " + ", ".join(f"{k} {v[0]:.2%}" for k, v in online[name].items()), refs[name],
              flush=True)

    # the smallest node count that reaches the bar on D_x and G_x, per rule
    reach = {}
    for label, per_nodes in results.items():
        ok = [n for n, s in per_nodes.items() if s["Dx"][0] < TARGET_MEDIAN and s["Gx"][0] < TARGET_MEDIAN]
        reach[label] = min(ok) if ok else None

    args.out.mkdir(parents=True, exist_ok=True)
    offline = {k: {str(n): s for n, s in v.items()} for k, v in results.items()}
    save_json("approximation", {"offline": offline, "online": online, "identification": refs,
                                "nodes_to_5pct": reach}, args.out)
    plot(results, online, args.out / "approximation.png")
    rows = [(label, nodes, *(f"{s[k][0]:.2%} / {s[k][1]:.2%}" for k in ("Dx", "Cx", "Gx")))
            for label, per_nodes in results.items() for nodes, s in per_nodes.items()]
    online_rows = [(f"online, `{name}` scenario, end of the 10 s run", *(f"{s[k][0]:.2%} / {s[k][1]:.2%}"
                                                                        for k in ("Dx", "Cx", "Gx")))
                   for name, s in online.items()]
    text = header("Approximation: what the RBF networks can represent, and what they learn online")
    text += (f"Held-out relative Frobenius error ‖M̂ − M‖/‖M‖ (median / 95th percentile) on {args.test} states in "
             f"a tube around the paper's path (±5 cm, ±0.2 m/s), least-squares fit on {args.train} others. "
             "Centres: `line` = the textbook's diagonal of the box ±1.5 rad (rad/s); `path` = farthest-point "
             "samples of the path's inverse kinematics. D_x, G_x take q; C_x takes z = [q; q̇].\n\n")
    text += table(("rule", "nodes", "D_x", "C_x", "G_x"), rows)
    text += "\nSmallest node count with a median under 5 % on both D_x and G_x: " + ", ".join(
        f"{label}: {n if n is not None else 'not reached'}" for label, n in reach.items()) + ".\n\n"
    text += "## Online (the paper's adaptive law, eq. 23), scored on the same held-out states\n\n"
    text += table(("run", "D_x", "C_x", "G_x"), online_rows)
    text += "\n## Can the run's own data identify the matrices?\n\n"
    text += ("The same networks fitted by least squares to each run's own input-output data (every logged period: "
             "the dynamics D_x ẍ + C_x ẋ + G_x = F_x − F_e with ẍ by finite differences; `ceiling`), and to exact "
             "matrices at states drawn around the visited region (`capacity`), scored on the run's held-out states "
             "(median relative error; `rbfcontrol simulate --capacity` gives the same numbers):\n\n")
    id_rows = [(f"`{name}`", *(f"{r[f'{what}_{q}']:.1%}" for q in ("Dx", "Cx_dx", "Gx")
                                for what in ("heldout", "ceiling", "capacity")))
               for name, r in refs.items()]
    text += table(("run", "D_x online", "ceiling", "capacity", "C_x ẋ online", "ceiling", "capacity",
                   "G_x online", "ceiling", "capacity"), id_rows)
    tuned = refs["paper-tuned"]
    text += (
        "\n**What the online networks learn, and what they do not.** The networks *can* represent the workspace "
        "matrices (the offline rows, and `capacity`). The adaptive law (23) does not find those weights: it only "
        "needs the combination D̂_x ẍ_r + Ĉ_x ẋ_r + Ĝ_x to make r small along the one path it sees. How much of "
        "D_x and G_x that one periodic path determines at all is the `ceiling` column: on `paper-tuned`, least "
        f"squares on all of the run's data reaches {tuned['ceiling_Dx']:.0%} on D_x and {tuned['ceiling_Gx']:.0%} on "
        f"G_x, against a capacity of {tuned['capacity_Dx']:.1%} and {tuned['capacity_Gx']:.1%}: "
        + ("the path's data do not separate D_x from G_x, whatever the law. "
           if max(tuned["ceiling_Dx"], tuned["ceiling_Gx"]) > 5 * max(tuned["capacity_Dx"], tuned["capacity_Gx"])
           else "the data would allow far more than the law extracts. ")
        + "An exciting reference and a least-squares law do identify them: `benchmarks/results/learning.md`.\n")
    text += f"\n![error against nodes](approximation.png)\n\nRun time: {time.perf_counter() - start:.0f} s.\n"
    (args.out / "approximation.md").write_text(text)
    print(f"wrote {args.out / 'approximation.md'}")
    return 0


def plot(results, online, path: Path) -> None:  # type: ignore[no-untyped-def]
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.5), sharey=True)
    for ax, key in zip(axes, ("Dx", "Cx", "Gx"), strict=True):
        for label, per_nodes in results.items():
            nodes = sorted(per_nodes)
            ax.loglog(nodes, [per_nodes[n][key][0] for n in nodes], marker="o", label=label)
        for name, style in (("paper", ":"), ("paper-tuned", "--")):
            ax.axhline(online[name][key][0], color="k", ls=style, lw=1, label=f"online, {name} (40 / 7 nodes)")
        ax.axhline(TARGET_MEDIAN, color="r", lw=0.8, alpha=0.6, label="5 %")
        ax.set_title(f"{key}: median held-out relative error")
        ax.set_xlabel("nodes")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("‖M̂ − M‖ / ‖M‖ [-]")
    axes[2].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
