"""An interrupted sweep keeps its finished rows and ``--resume`` reruns none of them: the sweep's process
killed (SIGKILL) or interrupted (Ctrl-C) midway, and one of its worker processes killed under a run.

Each sweep runs in a subprocess (``python -m rbfcontrol.app.cli sweep``) so that it can be killed; the test
waits for the journal to hold some rows, then strikes. Bounds on the waits turn a hang into a failure.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from signals import default_sigint
from sweep_text import write_spec

from rbfcontrol.sweep.journal import Journal
from rbfcontrol.sweep.points import run_key

RUNS = 8
#: 8 runs of 2 s on one worker: several seconds of work, so the strike lands midway (runs of 0.5 s took a worker
#: about 0.3 s each once the kernels loaded in a millisecond: a busy machine's strike could land after the last).
SPEC = f"""\
scenario = "paper"
duration = 2.0

[grid]
"controller.gamma" = {[0.4 * 2**i for i in range(RUNS)]}
"""
#: Runs stepped together per worker call: rows come back in pairs, so that a strike still lands midway (a batch in
#: flight is lost with its process, and rerun on --resume).
BATCH = 2
WAIT_S = 240.0  # bound on any wait for the sweep (worker start-up is slow on a busy machine)
POLL_S = 0.05


def _start(spec: Path, out: Path, *flags: str) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rbfcontrol.app.cli", "sweep", str(spec), "--out", str(out),
                             "--quiet", *flags], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)


def _wait_rows(out: Path, proc: subprocess.Popen[str], at_least: int) -> int:
    deadline = time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        rows = len(Journal(out).rows()) if (out / "journal.jsonl").exists() else 0
        if rows >= at_least:
            return rows
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended before {at_least} rows: {proc.communicate()}")
        time.sleep(POLL_S)
    proc.kill()
    pytest.fail(f"no {at_least} rows within {WAIT_S} s")


def _resume_and_check(spec: Path, out: Path, kept: list[str]) -> None:
    """Resume; every run is then in the journal exactly once, and the kept lines are unchanged."""
    done = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "sweep", str(spec), "--out", str(out),
                           "--quiet", "--resume", "--workers", "1"], capture_output=True, text=True,
                          timeout=WAIT_S, check=False)
    assert done.returncode == 0, done.stderr
    lines = (out / "journal.jsonl").read_text().splitlines()
    assert lines[:len(kept)] == kept  # the finished rows were not written again
    keys = [run_key(json.loads(line)["params"]) for line in lines]
    assert len(keys) == len(set(keys)) == RUNS  # no run twice, none missing
    assert all(json.loads(line)["status"] == "ok" for line in lines)


def _kept_lines(out: Path) -> list[str]:
    text = (out / "journal.jsonl").read_text()
    return text.splitlines() if text.endswith("\n") else text.splitlines()[:-1]


def test_a_killed_sweep_resumed_reruns_no_finished_row(tmp_path: Path) -> None:
    spec, out = write_spec(tmp_path, SPEC), tmp_path / "out"
    proc = _start(spec, out, "--workers", "1", "--batch", str(BATCH))
    _wait_rows(out, proc, 2)
    workers = psutil.Process(proc.pid).children(recursive=True)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=WAIT_S)
    kept = _kept_lines(out)
    assert 2 <= len(kept) < RUNS, "the kill must land midway"
    _gone, alive = psutil.wait_procs(workers, timeout=30)  # the workers leave with the sweep's process
    assert alive == []
    _resume_and_check(spec, out, kept)


def test_an_interrupted_sweep_says_so_keeps_its_rows_and_resumes(tmp_path: Path) -> None:
    spec, out = write_spec(tmp_path, SPEC), tmp_path / "out"
    proc = _start(spec, out, "--workers", "1", "--batch", str(BATCH))
    _wait_rows(out, proc, 2)
    workers = psutil.Process(proc.pid).children(recursive=True)
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    _stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 130, stderr
    kept = _kept_lines(out)
    assert 2 <= len(kept) < RUNS
    assert stderr.strip() == (f"rbfcontrol: interrupted: {len(kept)} of {RUNS} runs are in {out}/; the same command "
                              "with --resume runs the rest")
    assert (out / "results.parquet").exists() and (out / "summary.md").exists()  # rebuilt from the rows kept
    _gone, alive = psutil.wait_procs(workers, timeout=30)
    assert alive == []
    _resume_and_check(spec, out, kept)


def test_a_killed_worker_loses_nothing_but_time(tmp_path: Path) -> None:
    spec, out = write_spec(tmp_path, SPEC), tmp_path / "out"
    proc = _start(spec, out, "--workers", "2", "--batch", str(BATCH))
    _wait_rows(out, proc, 1)
    victims = [p for p in psutil.Process(proc.pid).children() if "spawn_main" in " ".join(p.cmdline())]
    assert len(victims) == 2, "the sweep has its two worker processes"
    os.kill(victims[0].pid, signal.SIGKILL)
    _stdout, stderr = proc.communicate(timeout=WAIT_S)
    assert proc.returncode == 0, stderr
    assert "rbfcontrol: warning: a worker process died: rerunning the" in stderr
    rows = Journal(out).rows()
    keys = [run_key(r.params) for r in rows]
    assert len(keys) == len(set(keys)) == RUNS
    assert all(r.status == "ok" for r in rows)  # the runs beside it and its own were rerun
