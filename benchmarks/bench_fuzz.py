"""The long fuzz: every reader of the package against 10,000 mutants of its valid files.

The property and the mutations are the test suite's (tests/fuzz_harness.py, tests/fuzzing.py), at a
larger budget: for each reader (DH table, scenario, URDF, run log), COUNT mutants (byte-level and
structured, Hypothesis with fixed seeds, so a run is repeatable) must be read or refused with the
package's own error, never a foreign exception, a numerical warning, a hang or a crash; one in eight
also goes through the command line (exit status 2, one error line). The mutants are cut into chunks run
in parallel processes (one per core), each with its own worker process for the readers. A failing input
is saved in tests/fuzz_cases/found/ and listed in the report; a failure never stops the run.

Reported per reader: mutants run, the share that got past the file format (into the validation or
Pinocchio), accepted and refused counts, command-line runs, failures, and the wall time of its chunks;
then the failures found earlier and fixed at their source (tests/fuzz_cases/cases.toml).

Usage: python benchmarks/bench_fuzz.py [--count 10000] [--chunk 1000] [--jobs N] [--readers dh ...] [--seed S]
       [--out DIR]
Writes fuzz.md and fuzz.json into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import zlib
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from common import RESULTS, header, save_json, table
from fuzz_harness import MIN_PAST_FORMAT_SHARE, READERS, Stats, Worker, fuzz, regression_cases

BENCH_SEED = 20_000  # [-] added to a chunk's index: the suite's seeds are the readers' checksums


def run_chunk(name: str, index: int, count: int, base_seed: int) -> tuple[Stats, float]:
    """``count`` mutants of reader ``name`` with the chunk's own seed; the counts and the wall time [s]."""
    start = time.perf_counter()
    worker = Worker()
    try:
        stats = fuzz(worker, name, count, seed_value=base_seed + zlib.crc32(name.encode()) + index, strict=False)
    finally:
        worker.close()
    return stats, time.perf_counter() - start


def merge(name: str, parts: list[tuple[Stats, float]]) -> tuple[Stats, float]:
    total = Stats(name)
    for part, _ in parts:
        for key in ("count", "past_format", "accepted", "refused", "cli_runs"):
            setattr(total, key, getattr(total, key) + getattr(part, key))
        total.failures += part.failures
    total.failures = list(dict(total.failures).items())  # an input counted once however often it was drawn
    return total, sum(seconds for _, seconds in parts)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=10_000, help="mutants per reader (default 10000)")
    parser.add_argument("--chunk", type=int, default=1_000, help="mutants per parallel task (default 1000)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes (default: cores)")
    parser.add_argument("--readers", nargs="+", default=[n for n in READERS if not n.startswith("_")],
                        choices=[n for n in READERS if not n.startswith("_")], help="readers to fuzz (default: all)")
    parser.add_argument("--seed", type=int, default=BENCH_SEED,
                        help=f"base of the chunks' seeds (default {BENCH_SEED})")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()

    tasks = [(name, k, min(args.chunk, args.count - k * args.chunk)) for name in args.readers
             for k in range(-(-args.count // args.chunk))]
    start = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [(name, pool.submit(run_chunk, name, k, n, args.seed)) for name, k, n in tasks]
        done = {name: [f.result() for task, f in futures if task == name] for name in args.readers}
    wall_s = time.perf_counter() - start
    results = {name: merge(name, parts) for name, parts in done.items()}

    rows, payload = [], {"count_per_reader": args.count, "jobs": args.jobs, "wall_seconds": wall_s, "readers": {}}
    for name, (stats, seconds) in results.items():
        rows.append((name, stats.count, f"{stats.past_format_share:.1%}", stats.accepted, stats.refused, stats.cli_runs,
                     len(stats.failures), seconds))
        payload["readers"][name] = {**asdict(stats), "past_format_share": stats.past_format_share,
                                    "chunk_seconds": seconds}
    failures = [(name, Path(saved).relative_to(Path.cwd()) if Path(saved).is_relative_to(Path.cwd()) else saved, what)
                for name, (stats, _) in results.items() for saved, what in stats.failures]
    fixed = regression_cases()
    payload["fixed"] = [asdict(case) for case in fixed]

    text = header("Fuzzing every reader")
    text += (f"{args.count:,} mutants per reader, in chunks of {args.chunk:,} over {args.jobs} processes, each with "
             "its own worker process for the readers (a crash there is a failure, not the end of the run). "
             "Property: the reader returns or raises the package's own error; no foreign exception, numerical "
             "warning, hang or crash; one mutant in eight also through the command line (exit status 2, one "
             f"error line, no traceback). Wall time of the whole run: {wall_s:.0f} s.\n\n")
    text += table(("reader", "mutants", "past the file format", "accepted", "refused (own error)",
                   "command-line runs", "failures", "chunks' time [s]"), rows)
    low = [name for name, (stats, _) in results.items() if stats.past_format_share < MIN_PAST_FORMAT_SHARE]
    text += ("\nPast the file format: the mutant is a well-formed file of its format (TOML that parses, XML that is "
             "well-formed, an npz that opens with its meta JSON), so it tests the validation behind it; the floor "
             f"is {MIN_PAST_FORMAT_SHARE:.0%}"
             + (f", missed by {', '.join(low)}.\n" if low else ", met by every reader.\n"))
    text += "\n## Failures in this run\n\n"
    text += table(("reader", "saved input", "what broke"), failures) if failures else "None.\n"
    text += "\n## Failures found before, fixed at their source (replayed by the suite)\n\n"
    text += table(("reader", "case", "what broke", "what was fixed"),
                  [(c.reader, c.file, c.broke, c.fixed) for c in fixed])
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "fuzz.md").write_text(text, encoding="utf-8")
    save_json("fuzz", payload, args.out)
    print(text)


if __name__ == "__main__":
    main()
