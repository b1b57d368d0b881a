"""The control period of every built-in scenario with each controller, against the paper's rbf period, as
ratios measured in one session: which runs take the compiled engine, and what each costs a period.

Each case is one `rbfcontrol.simulate` run of `--duration` seconds; its figure is `loop_seconds / steps` (the
stepping alone, as `metrics.json` gives it) [µs a period]. The cases take turns, `--rounds` rounds, so that a spell
of load slows each alike; a case's ratio is the median over the rounds of its period ÷ the paper's rbf period in
the same round. The machine is shared and noisy: compare the ratios.

Usage: python benchmarks/bench_periods.py [--duration 3] [--rounds 3] [--out DIR] (a quick check: --duration 0.1
--rounds 1 --out /tmp/periods)
Writes periods.md and periods.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

import rbfcontrol

SCENARIOS = ("paper", "paper-tuned", "paper-robust", "fault-payload", "fault-noise", "fault-dropout", "excite",
             "paper-mismatch", "ur5-wall", "panda-wall", "panda-real")
CONTROLLERS = ("rbf", "pd", "exact", "nominal")
#: Slotine and Li's parametric controller (docs/parametric.md), on a 3-joint arm and the two redundant ones
PARAMETRIC_SCENARIOS = ("paper-tuned", "ur5-wall", "panda-wall")
#: a plant that is not the model against the same task on the model's own plant (issue: at most 1.5×)
PLANT_PAIRS = (("paper-mismatch", "paper-tuned"), ("panda-real", "panda-wall"))


def period_us(scenario: str, controller: str, duration_s: float) -> tuple[float, dict[str, object]]:
    """[µs] a period of one run, and its engine meta."""
    sc = rbfcontrol.Scenario.load(scenario).with_overrides(controller=controller, duration_s=duration_s)
    result = rbfcontrol.simulate(sc)
    return 1e6 * result.metrics["loop_seconds"] / len(result.log["t"]), result.meta["engine"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=3.0, help="[s] each run (default 3)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds (default 3)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    cases = [(s, c) for s in SCENARIOS for c in CONTROLLERS] + [(s, "parametric") for s in PARAMETRIC_SCENARIOS]
    period_us("paper", "rbf", 0.05)  # the kernels loaded
    figures: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    ratios: dict[tuple[str, str], list[float]] = {case: [] for case in cases}
    engines: dict[tuple[str, str], dict[str, object]] = {}
    for round_ in range(args.rounds):
        base, _ = period_us("paper", "rbf", args.duration)
        for case in cases:
            us, engines[case] = period_us(*case, args.duration)
            figures[case].append(us)
            ratios[case].append(us / base)
        print(f"round {round_ + 1} of {args.rounds} done", file=sys.stderr)
    rows, data = [], []
    for scenario, controller in cases:
        us, ratio = statistics.median(figures[scenario, controller]), statistics.median(ratios[scenario, controller])
        engine = engines[scenario, controller]
        path = str(engine["path"]) + (f" ({engine['key']})" if engine.get("key") else "")
        rows.append((scenario, controller, us, ratio, path))
        data.append({"scenario": scenario, "controller": controller, "period_us": us, "ratio": ratio,
                     "engine": engine})
    text = header("The control period of every scenario and controller")
    text += (f"Each case one `simulate` run of {args.duration:g} s; µs a period = `loop_seconds / steps` (the stepping "
             f"alone); the ratio to the paper's rbf period in the same round, median of {args.rounds} rounds. "
             f"`engine` is the path the run took (`Result.meta[\"engine\"]`: the compiled engine, or the reference "
             f"path and the scenario key that sent it there).\n\n")
    text += table(["scenario", "controller", "µs a period", "÷ paper rbf", "engine"], rows)
    pairs = []
    for changed, same in PLANT_PAIRS:
        for controller in CONTROLLERS:
            per_round = [a / b for a, b in zip(figures[changed, controller], figures[same, controller], strict=True)]
            pairs.append((f"{changed} ÷ {same}", controller, statistics.median(per_round)))
    text += ("\nA plant that is not the model (friction, drives, joint sensors, delay: docs/plant.md) against the "
             "same task on the model's own plant, each round's ratio, median over the rounds:\n\n")
    text += table(["scenarios", "controller", "period ratio"], pairs)
    text += ("\nThe compiled engine runs every controller, adaptive law and option: `excite`'s rbf is the `rls` law, "
             "its covariance update (180 × 180) every 10 periods inside the compiled step. `ur5-wall` and `panda-wall` "
             "have 6 and 7 joints: their posture task reads D and G every period (exact also C and J̇), their "
             "plant's RK4 step is a 7-body ABA four times, and their networks have more nodes.\n")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "periods.md").write_text(text)
    save_json("periods", {"duration_s": args.duration, "rounds": args.rounds, "cases": data,
                          "plant_pairs": [{"pair": p, "controller": c, "ratio": r} for p, c, r in pairs]}, args.out)
    print(text)


if __name__ == "__main__":
    main()
