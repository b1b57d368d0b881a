"""The batch simulator against single runs, in one process: the per-episode cost of a control period of B
episodes of `paper` stepped in lock-step (`rbfcontrol.simulate_batch`), B = 1, 16, 64, 256, against one
`rbfcontrol.simulate` run of the same scenario, as ratios measured in the same session.

The episodes differ in their adaptation gain Γ (so that their weights differ; the path is the same, planned
once). Two costs per episode:
- a control period: the stepping alone (`metrics["loop_seconds"]` over the periods; for a batch, the batch's
  stepping over its episodes), without planning and without the learned-vs-true log's true matrices, which
  both sides compute after the run;
- the whole run: `wall_seconds` (for a batch, its share), with the arm, the planning, the true matrices after
  the run, the metrics and the held-out learning errors.
A single run's numbers are the median of `--repeats` runs; each batch size runs `--repeats` times up to 16
episodes and once above (the median is reported). The machine is shared and noisy: compare the ratios.

Usage: python benchmarks/bench_batch.py [--duration 1] [--sizes 1 16 64 256] [--repeats 3] [--out DIR]
Writes batch.md and batch.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

import rbfcontrol
from rbfcontrol.scenario.overrides import apply_overrides

#: Γ of episode i (paper's 0.4, then up by 1 % an episode): every episode learns its own weights.
GAMMA_STEP = 0.004


def per_episode(results: list[rbfcontrol.Result]) -> tuple[float, float]:
    """(stepping per control period [µs], whole run [s]) per episode of one batch (or one run)."""
    first = results[0].metrics
    return first["loop_seconds"] / first["steps"] * 1e6, first["wall_seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1.0, help="[s] each episode (default 1: 1000 periods)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256], help="batch sizes B")
    parser.add_argument("--repeats", type=int, default=3, help="single runs, and batches of up to 16 (default 3)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    base = apply_overrides(rbfcontrol.Scenario.load("paper"), {"simulation.duration": args.duration})
    warm = apply_overrides(base, {"simulation.duration": 0.05})
    rbfcontrol.simulate(warm)
    rbfcontrol.simulate_batch([warm, warm])  # compiled kernels loaded on both sides
    singles = [per_episode([rbfcontrol.simulate(base)]) for _ in range(args.repeats)]
    single_us = statistics.median(s[0] for s in singles)
    single_s = statistics.median(s[1] for s in singles)
    rows, data = [], []
    for size in args.sizes:
        episodes = [apply_overrides(base, {"controller.gamma": 0.4 + GAMMA_STEP * i}) for i in range(size)]
        runs = [per_episode(rbfcontrol.simulate_batch(episodes)) for _ in range(args.repeats if size <= 16 else 1)]
        period_us, whole_s = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
        rows.append((size, period_us, period_us / single_us, whole_s, whole_s / single_s))
        data.append({"B": size, "period_us": period_us, "period_ratio": period_us / single_us, "whole_s": whole_s,
                     "whole_ratio": whole_s / single_s})
        print(f"B = {size}: {period_us:.3g} µs a period, {whole_s:.3g} s a run per episode", file=sys.stderr)
    steps = round(args.duration / base.dt_s)
    text = header("Batch simulation against single runs")
    text += (f"Episodes of `paper` (rbf, {args.duration:g} s = {steps} control periods, RK4), differing in Γ; "
             f"per episode, against one `simulate` run of the same scenario in the same process "
             f"(median of {args.repeats}: {single_us:.4g} µs a control period, {single_s:.4g} s a whole run).\n\n")
    text += table(["B", "control period per episode [µs]", "against a single run", "whole run per episode [s]",
                   "against a single run"], rows)
    text += ("\n`control period` = the stepping alone (measure, wall, impedance model, controller, adaptation, and "
             "each episode's RK4 step on the single run's C++ plant, all episodes in one compiled call: "
             "rbfcontrol/sim/engine/batch_kernels.py); the single run is the fused period on the same C++ plant "
             "(rbfcontrol/sim/engine/fused_period.py). `whole run` adds the arm, the planning (once for a batch), the "
             "true matrices of the learned-vs-true log (`rneaInParallel` for a batch), the metrics and the held-out "
             "learning errors.\n")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "batch.md").write_text(text)
    save_json("batch", {"duration_s": args.duration, "steps": steps, "single_period_us": single_us,
                        "single_whole_s": single_s, "batches": data}, args.out)
    print(text)


if __name__ == "__main__":
    main()
