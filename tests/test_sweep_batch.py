"""Sweeps through the batch simulator: the runs that share a batch key go to one ``simulate_batch`` call, and the
rows are those of the same sweep run one ``simulate`` call a run (``max_batch = 1``, the same-run reference):
the same ids, parameters, statuses and error texts (a diverging run's too), and metrics to round-off."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from sweep_text import GRID_2X2, run_cli, write_spec

from rbfcontrol.app.sweep_run import write_run_files
from rbfcontrol.sweep import groups
from rbfcontrol.sweep.engines import InlineEngine
from rbfcontrol.sweep.journal import Journal, Row
from rbfcontrol.sweep.run import run_sweep
from rbfcontrol.sweep.spec import load_spec

TIMINGS = ("wall_seconds", "loop_seconds")
#: [-] a batched run's metrics against its single run's: the batch's own kinematics and its true matrices from
#: RNEA agree with Pinocchio's frame Jacobian and CRBA to round-off (``tests/test_batch.py``)
BATCH_RTOL = 1e-9
#: A grid with a diverging point (Γ = 1e9 stops within the 0.3 s) beside three that complete.
GRID_WITH_A_DIVERGING_RUN = GRID_2X2.replace("[0.4, 40.0]", "[0.4, 40.0, 1e9]").replace("[150.0, 250.0]",
                                                                                           "[200.0]")


def _same_row(a: Row, b: Row) -> bool:
    if (a.run_id, a.params, a.status, a.error, set(a.metrics)) != (b.run_id, b.params, b.status, b.error,
                                                                    set(b.metrics)):
        return False
    for key in set(a.metrics) - set(TIMINGS):
        x, y = a.metrics[key], b.metrics[key]
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=BATCH_RTOL, abs_tol=1e-12):
                return False
        elif x != y:
            return False
    return True


def test_a_sweeps_rows_are_the_same_with_and_without_batching(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    spec = load_spec(write_spec(tmp_path, GRID_WITH_A_DIVERGING_RUN))
    calls: list[int] = []
    batched_runner = groups.RUNNERS["batch"]

    def counting(group: groups.RunGroup, writer: object) -> list[Row]:
        calls.append(len(group.tasks))
        return batched_runner(group, writer)  # type: ignore[arg-type]

    monkeypatch.setitem(groups.RUNNERS, "batch", counting)
    alone = run_sweep(spec, tmp_path / "alone", make_engine=InlineEngine, max_batch=1)
    assert calls == []  # max_batch = 1: every run alone
    batched = run_sweep(spec, tmp_path / "batched", make_engine=InlineEngine)
    assert calls == [3]  # one worker: the three runs of one key in one batch
    assert [r.status for r in batched.rows] == ["ok", "ok", "stopped"]
    assert batched.rows[2].error.startswith("stopped at t = ")
    for a, b in zip(batched.rows, alone.rows, strict=True):
        assert _same_row(a, b), (a, b)
    assert len({r.metrics["rms_impedance_error_m"] for r in batched.rows}) == 3  # each ran its own gains


def test_a_batched_sweep_keeps_each_runs_logs_when_asked(tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, GRID_2X2))
    outcome = run_sweep(spec, tmp_path / "out", make_engine=lambda writer: InlineEngine(writer),
                        writer=write_run_files)
    assert [r.status for r in outcome.rows] == ["ok"] * 4
    for run_id in range(4):
        folder = tmp_path / "out" / "runs" / f"{run_id:05d}"
        assert (folder / "log.npz").is_file() and (folder / "metrics.json").is_file()


def test_a_batch_size_below_one_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_spec(tmp_path, GRID_2X2)
    status, _, err = run_cli([str(spec), "--out", str(tmp_path / "out"), "--batch", "0"], capsys)
    assert status == 2
    assert err.strip() == "rbfcontrol: error: --batch: must be >= 1 (1: every run alone), got 0"
    assert not (tmp_path / "out" / "journal.jsonl").exists()
    assert Journal(tmp_path / "out").rows() == []
