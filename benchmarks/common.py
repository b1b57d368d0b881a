"""Shared pieces of the benchmark scripts: provenance header, Markdown tables, output folder."""

from __future__ import annotations

import hashlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Sequence
from datetime import UTC, datetime
from pathlib import Path

RESULTS = Path(__file__).with_name("results")


def machine() -> str:
    """CPU model and core count, Python and library versions, git commit."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numpy
    import pinocchio

    import rbfcontrol

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                check=False, cwd=Path(__file__).parent).stdout.strip()
    except OSError:
        commit = "?"
    return (f"{cpu}, {os.cpu_count()} cores · Python {platform.python_version()} · rbfcontrol "
            f"{rbfcontrol.__version__} (git {commit or '?'}) · pinocchio {pinocchio.__version__} · "
            f"numpy {numpy.__version__}")


#: What each report measures: its script and the code it times (folders: every file under them). A report
#: records the SHA-256 of these files; `bash benchmarks/run_all.sh --check` lists the reports whose sources
#: changed since (benchmarks/check_reports.py).
SOURCES = {
    "approximation": ("benchmarks/bench_approximation.py", "rbfcontrol/control", "rbfcontrol/model", "rbfcontrol/sim",
                      "rbfcontrol/scenario"),
    "controllers": ("benchmarks/bench_controllers.py", "rbfcontrol/control", "rbfcontrol/model", "rbfcontrol/sim",
                    "rbfcontrol/scenario"),
    "faults": ("benchmarks/bench_faults.py", "rbfcontrol/control", "rbfcontrol/model", "rbfcontrol/sim",
               "rbfcontrol/scenario"),
    "learning": ("benchmarks/bench_learning.py", "benchmarks/learning_arms.py", "rbfcontrol/control",
                 "rbfcontrol/model", "rbfcontrol/sim", "rbfcontrol/scenario"),
    "speed": ("benchmarks/bench_speed.py", "benchmarks/process_timing.py", "benchmarks/plain_loop.py",
              "benchmarks/rtb_plant.py", "rbfcontrol"),
    "sweep": ("benchmarks/bench_sweep.py", "rbfcontrol"),
    "batch": ("benchmarks/bench_batch.py", "rbfcontrol"),
    "mismatch": ("benchmarks/bench_mismatch.py", "rbfcontrol/control", "rbfcontrol/model", "rbfcontrol/sim",
                 "rbfcontrol/scenario"),
    "fuzz": ("benchmarks/bench_fuzz.py", "rbfcontrol"),
    "periods": ("benchmarks/bench_periods.py", "rbfcontrol"),
    "plants": ("benchmarks/bench_plants.py", "rbfcontrol"),
    "arms": ("benchmarks/bench_arms.py", "rbfcontrol"),
}
ROOT = Path(__file__).resolve().parent.parent


def source_files(name: str) -> list[Path]:
    """The files report ``name`` measures (:data:`SOURCES`), sorted."""
    files: list[Path] = []
    for entry in SOURCES[name]:
        path = ROOT / entry
        files += sorted(p for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts) \
            if path.is_dir() else [path]
    return files


def sources_hash(name: str) -> str:
    """SHA-256 of the report's source files (their paths and contents)."""
    digest = hashlib.sha256()
    for path in source_files(name):
        digest.update(path.relative_to(ROOT).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def report_name() -> str:
    """The report the running script writes: ``bench_speed.py`` -> ``speed``."""
    return Path(sys.argv[0]).stem.removeprefix("bench_")


def header(title: str) -> str:
    """The provenance block every report starts with: command, machine (with the commit), date, and the
    hash of the sources it measured."""
    command = "python " + " ".join([Path(sys.argv[0]).as_posix(), *sys.argv[1:]])
    when = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    name = report_name()
    sources = f"- sources: sha256 {sources_hash(name)} of {', '.join(SOURCES[name])}\n" if name in SOURCES else ""
    return f"# {title}\n\n- command: `{command}`\n- machine: {machine()}\n- date: {when}\n{sources}\n"


def table(columns: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A Markdown table; floats with 4 significant digits, None as an em dash."""
    def cell(value: object) -> str:
        if value is None:
            return "—"
        if isinstance(value, float):
            return f"{value:.4g}"
        return str(value).replace("|", "\\|")  # a literal | would split the cell

    lines = ["| " + " | ".join(columns) + " |", "| " + " | ".join("---" for _ in columns) + " |"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def save_json(name: str, payload: object, out: Path = RESULTS) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
    return path
