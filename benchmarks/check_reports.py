"""List the reports of benchmarks/results/ that are stale: their recorded sources hash (the `- sources:` line
of the header, benchmarks/common.py) differs from the hash of the files they measure today, or they have none.

Usage: python benchmarks/check_reports.py   (exit status 1 when a report is stale)
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, SOURCES, sources_hash


def main() -> int:
    stale = []
    for name in sorted(SOURCES):
        report = RESULTS / f"{name}.md"
        if not report.exists():
            stale.append(f"{report.name}: missing (run benchmarks/bench_{name}.py)")
            continue
        found = re.search(r"^- sources: sha256 ([0-9a-f]{64})", report.read_text(encoding="utf-8"), re.MULTILINE)
        if found is None:
            stale.append(f"{report.name}: records no sources hash (written before they were recorded)")
        elif found.group(1) != sources_hash(name):
            stale.append(f"{report.name}: its sources changed since it was written ({', '.join(SOURCES[name])})")
    for line in stale:
        print(line)
    print("every report is up to date" if not stale else f"{len(stale)} stale report(s)")
    return 1 if stale else 0


if __name__ == "__main__":
    sys.exit(main())
