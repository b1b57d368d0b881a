"""A sweep of N runs of the `paper` scenario through `rbfcontrol sweep`, against the same N runs as N
separate `rbfcontrol simulate` processes, measured one after the other in one session on one machine.

Both sides run `--workers` processes at a time: the sweep with that many local worker processes, the
separate processes that many at a time (as `xargs -P`). Both write each run's `log.npz` and
`metrics.json` and no figure (the sweep with `--keep-logs --no-figures`; `simulate` with `--no-figures
--no-viewer`); the sweep's
runs are a grid over `simulation.seed`, which changes nothing in `paper` (it has no sensor noise), so both
sides simulate the same run N times. Whole wall times, start-up included, in `--rounds` rounds (each: the sweep,
then the separate processes); the figures are the medians of the rounds' (the ratio too: each round's ratio, then
their median). The machines are shared and noisy: a spell of load slows both sides of a round alike, so compare the
ratio, not the absolute times across runs.

Usage: python benchmarks/bench_sweep.py [--runs 64] [--duration 5] [--workers 2] [--rounds 3] [--out DIR]
Writes sweep.md and sweep.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

CLI = [sys.executable, "-m", "rbfcontrol.app.cli"]


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def sweep_seconds(tmp: Path, runs: int, duration_s: float, workers: int) -> float:
    spec = tmp / "paper_runs.toml"
    spec.write_text(f'scenario = "paper"\ncontroller = "rbf"\nduration = {duration_s}\n\n'
                    f'[grid]\n"simulation.seed" = {list(range(runs))}\n')
    return timed([*CLI, "sweep", str(spec), "--out", str(tmp / "sweep"), "--workers", str(workers), "--keep-logs",
                  "--no-figures", "--quiet"])


def processes_seconds(tmp: Path, runs: int, duration_s: float, workers: int) -> float:
    commands = [[*CLI, "simulate", "--scenario", "paper", "--duration", str(duration_s), "--out",
                 str(tmp / "simulate" / f"{i:03d}"), "--no-figures", "--no-viewer", "--quiet"] for i in range(runs)]
    start = time.perf_counter()
    with ThreadPoolExecutor(max_workers=workers) as pool:
        list(pool.map(lambda c: subprocess.run(c, check=True, stdout=subprocess.DEVNULL), commands))
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=64, help="runs on each side (default 64)")
    parser.add_argument("--duration", type=float, default=5.0, help="[s] each run (default 5)")
    parser.add_argument("--workers", type=int, default=2, help="processes at a time on each side (default 2)")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of both sides (default 3)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    rounds = []
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as folder:
        tmp = Path(folder)
        timed([*CLI, "simulate", "--scenario", "paper", "--duration", "0.05", "--out", str(tmp / "warm"),
               "--no-figures", "--no-viewer", "--quiet"])  # compiled kernels in the cache, files in the page cache
        for i in range(args.rounds):
            here = tmp / f"round{i}"
            here.mkdir()
            sweep_s = sweep_seconds(here, args.runs, args.duration, args.workers)
            processes_s = processes_seconds(here, args.runs, args.duration, args.workers)
            rounds.append((sweep_s, processes_s, sweep_s / processes_s))
    sweep_s, processes_s, ratio = (statistics.median(r[i] for r in rounds) for i in range(3))
    rows = [("rbfcontrol sweep (one command, local worker processes)", sweep_s, sweep_s / args.runs),
            ("rbfcontrol simulate, one process per run", processes_s, processes_s / args.runs)]
    text = header(f"A sweep of {args.runs} runs against {args.runs} processes")
    text += (f"{args.runs} runs of `paper`, {args.duration:g} s each, {args.workers} processes at a time on each "
             f"side; whole wall time, start-up included, no figures on either side; medians of {args.rounds} rounds "
             "(each: the sweep, then the processes).\n\n")
    text += table(["how", "wall time [s]", "per run [s]"], rows)
    text += (f"\nThe sweep takes {ratio:.2f} of the separate processes' time (the rounds: "
             f"{', '.join(f'{r[2]:.2f}' for r in rounds)}).\n")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "sweep.md").write_text(text)
    save_json("sweep", {"runs": args.runs, "duration_s": args.duration, "workers": args.workers,
                        "sweep_s": sweep_s, "processes_s": processes_s, "ratio": ratio,
                        "rounds": [{"sweep_s": a, "processes_s": b, "ratio": c} for a, b, c in rounds]}, args.out)
    print(text)


if __name__ == "__main__":
    main()
