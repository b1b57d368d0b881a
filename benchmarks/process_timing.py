"""Whole-process timings for benchmarks/bench_speed.py: what a user waits for, start-up included.

Each command runs as its own process, after one warm-up run (the compiled kernels' library or numba's cache,
the URDF cache and Python's bytecode written, the files in the page cache), ``REPEATS`` times, the commands
taking turns; its wall time and peak resident memory come from GNU time (``/usr/bin/time -f "%e %M"``), and
the table gives the median of the repeats. The baseline is benchmarks/plain_loop.py, the same scenario as a
plain NumPy + Pinocchio script, run in the same session: the ratios to it, not the absolute times, are what
the machine's load leaves comparable.

The processes run without PYTHONDONTWRITEBYTECODE (a sandbox may set it): a user's Python keeps the modules'
bytecode after their first import, and a run that recompiles every module of the package (and the few of its
dependencies that pip left uncompiled) each time measures the environment, not the command.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

REPEATS = 5
TIME = "/usr/bin/time"
ROOT = Path(__file__).resolve().parent.parent
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # module docstring


def _cli() -> list[str]:
    found = shutil.which("rbfcontrol", path=str(Path(sys.executable).parent))
    return [found] if found else [sys.executable, "-m", "rbfcontrol.app.cli"]


def commands(folder: Path) -> dict[str, list[str]]:
    """label: command line, in the order of the table."""
    cli = _cli()
    return {
        "plain NumPy + Pinocchio script (baseline)": [sys.executable, str(ROOT / "benchmarks" / "plain_loop.py"),
                                                      "--out", str(folder / "plain.npz")],
        "rbfcontrol simulate --no-figures --no-viewer": [*cli, "simulate", "--out", str(folder / "bare"),
                                                          "--no-figures", "--no-viewer", "--quiet", "--force"],
        "rbfcontrol simulate (figures and viewer page)": [*cli, "simulate", "--out", str(folder / "full"), "--quiet",
                                                           "--force"],
        # the same two with numba's just-in-time kernels instead of the compiled library (rbfcontrol/compiled.py)
        "RBFCONTROL_KERNELS=jit rbfcontrol simulate --no-figures --no-viewer": [
            "env", "RBFCONTROL_KERNELS=jit", *cli, "simulate", "--out", str(folder / "bare-jit"), "--no-figures",
            "--no-viewer", "--quiet", "--force"],
        "RBFCONTROL_KERNELS=jit rbfcontrol simulate (figures and viewer page)": [
            "env", "RBFCONTROL_KERNELS=jit", *cli, "simulate", "--out", str(folder / "full-jit"), "--quiet",
            "--force"],
    }


def imports() -> dict[str, list[str]]:
    return {"python -c 'import numpy, pinocchio'": [sys.executable, "-c", "import numpy, pinocchio"],
            "python -c 'import rbfcontrol; rbfcontrol.simulate'": [sys.executable, "-c",
                                                                   "import rbfcontrol; rbfcontrol.simulate"]}


def _once(cmd: list[str]) -> tuple[float, float]:
    """(wall [s], peak memory [MiB]) of one run of ``cmd``."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as out:
        done = subprocess.run([TIME, "-f", "%e %M", "-o", out.name, *cmd], capture_output=True, text=True,
                              check=False, cwd=ROOT, env=ENV)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({done.returncode}): {done.stderr[-400:]}")
        wall, kib = out.read().split()[-2:]
    return float(wall), float(kib) / 1024.0


def measure(cmds: dict[str, list[str]]) -> dict[str, dict[str, float]]:
    """Median wall [s] and peak memory [MiB] of each command (module docstring), warm-up first. The repeats are
    interleaved (round r runs every command once): a spell of load on a shared machine then slows every command
    alike instead of the one that happened to be running, and the ratios stay comparable."""
    for cmd in cmds.values():
        _once(cmd)
    runs: dict[str, list[tuple[float, float]]] = {label: [] for label in cmds}
    for _ in range(REPEATS):
        for label, cmd in cmds.items():
            runs[label].append(_once(cmd))
    out = {}
    for label, done in runs.items():
        walls, peaks = [w for w, _ in done], [m for _, m in done]
        out[label] = {"wall_s": float(np.median(walls)), "peak_mib": float(np.median(peaks)), "walls_s": walls}
        print(f"{label}: {out[label]['wall_s']:.2f} s, {out[label]['peak_mib']:.0f} MiB", flush=True)
    return out


def whole_process(folder: Path | None = None) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, float]]]:
    """The command table and the import table (module docstring)."""
    folder = folder or Path(tempfile.mkdtemp(prefix="rbf-speed-"))
    return measure(commands(folder)), measure(imports())
