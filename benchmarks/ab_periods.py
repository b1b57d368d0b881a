"""A/B of the control period: this checkout against another revision, in alternating processes on one machine.

The other revision is exported with ``git archive`` into a temporary folder and imported from there
(``PYTHONPATH``), with this checkout's virtual environment; its kernels' library is built once, into the usual
cache (its sources give it a key of its own). Each round runs every case once in each revision, the two taking
turns, so that a spell of load slows both alike; a case's figure is ``loop_seconds / steps`` of one
``simulate`` run [µs a period], its ratio the median over the rounds of new ÷ old.

Run:

    .venv/bin/python benchmarks/ab_periods.py 333deec
    .venv/bin/python benchmarks/ab_periods.py 333deec --rounds 8 --duration 3 --out /tmp/ab.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: (scenario, controller): the baseline table of the "one engine" issue
CASES = (("paper", "rbf"), ("paper-tuned", "rbf"), ("paper", "pd"), ("paper", "exact"), ("paper-robust", "rbf"),
         ("fault-payload", "rbf"), ("fault-noise", "rbf"), ("fault-dropout", "rbf"), ("excite", "rbf"),
         ("ur5-wall", "rbf"), ("panda-wall", "rbf"))
#: one case's run in a process of its own: prints µs a period
CHILD = """
import sys
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
sc = Scenario.load(sys.argv[1]).with_overrides(controller=sys.argv[2], duration_s=float(sys.argv[3]))
r = simulate(sc, log_true_matrices=True)
print(1e6 * r.metrics["loop_seconds"] / len(r.log["t"]))
"""


def export(revision: str, into: Path) -> Path:
    """The package of ``revision`` exported into ``into`` (``git archive``)."""
    data = subprocess.run(["git", "archive", revision, "rbfcontrol"], cwd=ROOT, capture_output=True, check=True).stdout
    with tarfile.open(fileobj=BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    return into


def period_us(path: Path, scenario: str, controller: str, duration_s: float) -> float:
    env = {**os.environ, "PYTHONPATH": str(path)}
    done = subprocess.run([sys.executable, "-c", CHILD, scenario, controller, str(duration_s)], env=env,
                          capture_output=True, text=True, timeout=600, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{scenario}/{controller} at {path}: {done.stderr.strip().splitlines()[-1:]}")
    return float(done.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("revision", help="the revision to compare with (a commit, tag or branch)")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--duration", type=float, default=3.0, help="simulated seconds a run [s] (default 3)")
    parser.add_argument("--out", type=Path, help="also write the figures as JSON here")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rbfcontrol-ab-") as tmp:
        old = export(args.revision, Path(tmp))
        for scenario, controller in CASES[:1]:  # builds the other revision's kernels' library once, untimed
            period_us(old, scenario, controller, 0.1)
        figures: dict[str, dict[str, list[float]]] = {f"{s}/{c}": {"old": [], "new": []} for s, c in CASES}
        for round_ in range(args.rounds):
            for scenario, controller in CASES:
                key = f"{scenario}/{controller}"
                order = (("old", old), ("new", ROOT)) if round_ % 2 == 0 else (("new", ROOT), ("old", old))
                for side, path in order:
                    figures[key][side].append(period_us(path, scenario, controller, args.duration))
            print(f"round {round_ + 1} of {args.rounds} done", file=sys.stderr)
    print(f"| case | {args.revision} [µs a period] | this checkout [µs a period] | new ÷ old (median of "
          f"{args.rounds} rounds) |")
    print("| --- | --- | --- | --- |")
    out = {}
    for key, sides in figures.items():
        ratio = statistics.median(n / o for n, o in zip(sides["new"], sides["old"], strict=True))
        out[key] = {"old_us": statistics.median(sides["old"]), "new_us": statistics.median(sides["new"]),
                    "ratio": ratio}
        print(f"| {key} | {out[key]['old_us']:.1f} | {out[key]['new_us']:.1f} | {ratio:.2f} |")
    if args.out is not None:
        args.out.write_text(json.dumps({"revision": args.revision, "rounds": args.rounds,
                                        "duration_s": args.duration, "cases": out}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
