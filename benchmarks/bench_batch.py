"""Batches against single runs, in one process: the per-episode cost of B episodes run together
(`rbfcontrol.simulate_batch`, each episode a single run's loop on its own copy of the arm, on 1 or 2 threads),
against one `rbfcontrol.simulate` run of the same scenario, as ratios measured in the same session, at 3, 6 and 7
joints (`paper`, `ur5-wall`, `panda-wall`).

The episodes differ in their gain K (so that each computes its own run; the path is the same, planned once).
Two costs per episode:
- a control period: the batch's loops run to their end on its threads (`meta["batch_loop_seconds"]`: the periods
  and each loop's learned-vs-true log after them) over its episodes and periods, against the same for a single
  run's loop (`ClosedLoop.run()`, timed here);
- the whole run: `wall_seconds` (for a batch, its share), with the arm, the planning, the true matrices after
  the run, the metrics and the held-out learning errors.
Each round measures a single run and then the batch on each thread count; the report gives the medians over
`--repeats` rounds. The machine is shared and noisy: compare the ratios.

Usage: python benchmarks/bench_batch.py [--duration 1] [--sizes 16 64] [--threads 1 2] [--repeats 3] [--out DIR]
Writes batch.md and batch.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

import rbfcontrol
from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.overrides import apply_overrides

ARMS = (("paper", 3), ("ur5-wall", 6), ("panda-wall", 7))
#: K of episode i: the scenario's, then up by 0.5 % an episode
K_STEP = 0.005


def _loop_run_s(scenario: rbfcontrol.Scenario) -> float:
    """[s] a single run's loop run to its end (the periods and its learned-vs-true log), as a batch's episode
    runs it."""
    loop = build(scenario).loop()
    start = time.perf_counter()
    loop.run()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=1.0, help="[s] each episode (default 1: 1000 periods)")
    parser.add_argument("--sizes", type=int, nargs="+", default=[16, 64], help="batch sizes B (default 16 64)")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="threads (default 1 2)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds per arm and size (default 3)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    rows, data = [], []
    for name, joints in ARMS:
        base = apply_overrides(rbfcontrol.Scenario.load(name), {"simulation.duration": args.duration})
        warm = apply_overrides(base, {"simulation.duration": 0.05})
        rbfcontrol.simulate(warm)
        rbfcontrol.simulate_batch([warm, warm])  # the compiled kernels loaded on both sides
        steps = round(args.duration / base.dt_s)
        k = base.gains.k_n_s_m
        for size in args.sizes:
            episodes = [apply_overrides(base, {"controller.k": k * (1.0 + K_STEP * i)}) for i in range(size)]
            # each round: a single run (its loop, then its whole run), then the batch on each thread count, so that
            # a spell of load slows a round's both sides alike; the ratios are the medians of the rounds'
            rounds: dict[int, list[tuple[float, float, float, float]]] = {t: [] for t in args.threads}
            for _ in range(args.repeats):
                single_us = _loop_run_s(base) / steps * 1e6
                single_s = rbfcontrol.simulate(base).metrics["wall_seconds"]
                for threads in args.threads:
                    results = rbfcontrol.simulate_batch(episodes, threads=threads)
                    meta = results[0].meta
                    period_us = meta["batch_loop_seconds"] / (meta["batch_episodes"] * steps) * 1e6
                    whole_s = results[0].metrics["wall_seconds"]
                    rounds[threads].append((period_us, period_us / single_us, whole_s, whole_s / single_s))
            for threads, measured in rounds.items():
                period_us, period_ratio, whole_s, whole_ratio = (statistics.median(m[i] for m in measured)
                                                                 for i in range(4))
                rows.append((f"{name} ({joints})", size, threads, period_us, period_ratio, whole_s, whole_ratio))
                data.append({"scenario": name, "joints": joints, "B": size, "threads": threads,
                             "period_us": period_us, "period_ratio": period_ratio, "whole_s": whole_s,
                             "whole_ratio": whole_ratio, "rounds": measured})
                print(f"{name}, B = {size}, {threads} thread(s): {period_us:.3g} µs a period ({period_ratio:.3g}), "
                      f"{whole_s:.3g} s a run per episode ({whole_ratio:.3g})", file=sys.stderr)
    text = header("Batch simulation against single runs")
    text += (f"Episodes of each scenario (rbf, {args.duration:g} s, RK4), differing in K; per episode, against one "
             f"`simulate` run of the same scenario in the same process, in {args.repeats} rounds (each: the single "
             f"run, then the batch on each thread count); the figures are the medians of the rounds' (the ratios "
             f"too: each round's ratio, then their median).\n\n")
    text += table(["scenario (joints)", "B", "threads", "control period per episode [µs]", "against a single run",
                   "whole run per episode [s]", "against a single run"], rows)
    text += ("\n`control period` = the batch's loops run to their end (every episode's loop, each on its own copy of "
             "the arm, on the threads: rbfcontrol/sim/batch.py; the periods and the learned-vs-true log after them) "
             "over its episodes and periods; a single run is the same loop alone. Each episode is the single run's "
             "loop, so the ratio at 1 thread is the cost of running "
             "many (memory, caches); the compiled kernels release the GIL, so 2 threads divide it by up to 2. "
             "`whole run` adds the arm (built once, each episode a copy), the planning (once for a batch), the true "
             "matrices of the learned-vs-true log, the metrics and the held-out learning errors, which run in the "
             "threads' caller one episode after another.\n")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "batch.md").write_text(text)
    save_json("batch", {"duration_s": args.duration, "batches": data}, args.out)
    print(text)


if __name__ == "__main__":
    main()
