"""Sweeps that run: a 2×2 grid on local worker processes and on a Dask local cluster gives the same rows
(and each row the metrics of its own ``simulate`` call), a diverging run is a stopped row and the sweep
goes on, the results tables and summary hold every run with units, ``--keep-logs`` writes each run's
files, and a Dask local cluster listens on 127.0.0.1 only.

Every run is 0.3 s of the paper's task. Worker processes cost a few seconds to start (they import
Pinocchio and the compiled kernels); the tests that need no process use the in-process engine.
"""

from __future__ import annotations

import csv
import json
import math
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import psutil
import pytest
from sweep_text import GRID_2X2, run_cli, write_spec

from rbfcontrol.app.sweep_run import write_run_files
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sweep.columns import metric_names
from rbfcontrol.sweep.dask_engine import LOCALHOST, DaskEngine
from rbfcontrol.sweep.engines import InlineEngine, LocalEngine
from rbfcontrol.sweep.journal import Journal, Row
from rbfcontrol.sweep.run import SweepOutcome, run_sweep
from rbfcontrol.sweep.spec import load_spec

#: Metrics that time the run (they differ between any two runs of the same scenario).
TIMINGS = ("wall_seconds", "loop_seconds")
#: Same scenario, same code, another process or engine: the metrics agree to this (the issue's 1e-12).
SAME_RTOL = 1e-12
#: A run of a batch (the grid's runs are batched) against its own ``simulate`` call: round-off apart
#: (``tests/test_batch.py``).
BATCH_RTOL = 1e-9


def _close(a: dict[str, object], b: dict[str, object], rtol: float = SAME_RTOL) -> bool:
    keys = set(a) | set(b)
    for key in keys - set(TIMINGS):
        x, y = a.get(key), b.get(key)
        if isinstance(x, float) and isinstance(y, float):
            if not math.isclose(x, y, rel_tol=rtol, abs_tol=1e-300):
                return False
        elif x != y:
            return False
    return True


@pytest.fixture(scope="module")
def grid_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, SweepOutcome]:
    """The 2×2 grid on two local worker processes (logs kept) and on a Dask local cluster of 2 workers."""
    tmp = tmp_path_factory.mktemp("grid")
    spec = load_spec(write_spec(tmp, GRID_2X2))
    local = run_sweep(spec, tmp / "local", make_engine=lambda writer: LocalEngine(2, writer), writer=write_run_files)
    dask = run_sweep(spec, tmp / "dask", make_engine=lambda writer: DaskEngine(local_workers=2, writer=writer))
    return {"local": local, "dask": dask}


def test_a_2x2_grid_runs_locally_and_on_a_dask_local_cluster_with_the_same_rows(
        grid_runs: dict[str, SweepOutcome]) -> None:
    local, dask = grid_runs["local"].rows, grid_runs["dask"].rows
    assert [r.run_id for r in local] == [r.run_id for r in dask] == [0, 1, 2, 3]
    assert [r.params for r in local] == [r.params for r in dask] == [
        {"controller.gamma": g, "controller.k": k} for g in (0.4, 40.0) for k in (150.0, 250.0)]
    assert all(r.status == "ok" and r.error == "" for r in local + dask)
    for a, b in zip(local, dask, strict=True):
        assert _close(a.metrics, b.metrics), (a.metrics, b.metrics)
    errors = {r.metrics["rms_impedance_error_m"] for r in local}
    assert len(errors) == 4  # each point ran its own gains


def test_each_row_holds_the_metrics_of_its_own_simulate_call(grid_runs: dict[str, SweepOutcome]) -> None:
    row = grid_runs["local"].rows[3]
    scenario = apply_overrides(Scenario.load("paper"), {"simulation.duration": 0.3, **row.params})
    assert scenario.adaptation.gamma == 40.0 and scenario.gains.k_n_s_m == 250.0
    assert _close(row.metrics, simulate(scenario).metrics, BATCH_RTOL)
    assert set(row.metrics) == set(metric_names())


def test_keep_logs_writes_each_runs_log_and_metrics(grid_runs: dict[str, SweepOutcome]) -> None:
    out = grid_runs["local"].out
    for row in grid_runs["local"].rows:
        folder = out / "runs" / f"{row.run_id:05d}"
        metrics = json.loads((folder / "metrics.json").read_text())
        assert _close({k: metrics[k] for k in row.metrics}, row.metrics)
        with np.load(folder / "log.npz") as log:
            assert log["t"].shape == (row.metrics["steps"],)
    assert not (grid_runs["dask"].out / "runs").exists()  # logs only when asked


def test_the_tables_hold_one_row_per_run_with_every_parameter_and_metric(grid_runs: dict[str, SweepOutcome]
                                                                         ) -> None:
    import pyarrow.parquet as pq

    out = grid_runs["local"].out
    table = pq.read_table(out / "results.parquet").to_pylist()
    expected = ["run_id", "controller.gamma", "controller.k", *metric_names(), "status", "error", "wall_time_s",
                "engine_path", "engine_key", "batch_size"]
    assert list(table[0]) == expected and len(table) == 4
    assert {(r["engine_path"], r["engine_key"]) for r in table} == {("compiled", "")}
    sizes = [r["batch_size"] for r in table]  # alone (1) or in batches: a batch of b is b rows
    assert all(size >= 1 and sizes.count(size) % size == 0 for size in sizes), sizes
    with (out / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for parquet_row, csv_row, row in zip(table, rows, grid_runs["local"].rows, strict=True):
        assert parquet_row["rms_impedance_error_m"] == float(csv_row["rms_impedance_error_m"]) \
            == row.metrics["rms_impedance_error_m"]
        assert parquet_row["controller.k"] == row.params["controller.k"] and parquet_row["status"] == "ok"
        assert parquet_row["wall_time_s"] > 0.0


def test_the_summary_ranks_the_runs_with_units_and_the_figure_is_written(grid_runs: dict[str, SweepOutcome]
                                                                         ) -> None:
    outcome = grid_runs["local"]
    text = (outcome.out / "summary.md").read_text()
    assert "| rank | run | controller.gamma [kg s²/m²] | controller.k [N s/m] | rms_impedance_error_m [m] |" in text
    best = min(outcome.rows, key=lambda r: r.metrics["rms_impedance_error_m"])
    assert outcome.best is not None and outcome.best.run_id == best.run_id
    assert f"| 1 | {best.run_id} |" in text
    assert (outcome.out / "summary.png").stat().st_size > 10_000


def test_no_figures_writes_the_tables_and_the_summary_without_the_figure(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_spec(tmp_path, GRID_2X2)
    status, out, err = run_cli([str(spec), "--out", str(tmp_path / "out"), "--workers", "0", "--no-figures"], capsys)
    assert status == 0, err
    assert (tmp_path / "out" / "summary.md").is_file() and (tmp_path / "out" / "results.csv").is_file()
    assert not (tmp_path / "out" / "summary.png").exists() and "summary.png" not in out


def test_a_diverging_run_is_a_stopped_row_and_the_sweep_goes_on(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    text = GRID_2X2.replace("[0.4, 40.0]", "[0.4, 1e9]").replace("[150.0, 250.0]", "[200.0]")
    spec = write_spec(tmp_path, text)
    status, out, err = run_cli([str(spec), "--out", str(tmp_path / "out"), "--workers", "1"], capsys)
    assert status == 0, err
    rows = {r.params["controller.gamma"]: r for r in Journal(tmp_path / "out").rows()}
    assert rows[0.4].status == "ok" and rows[0.4].metrics["steps"] == 300
    stopped = rows[1e9]
    assert stopped.status == "stopped" and stopped.error.startswith("stopped at t = ")
    assert "joint rate" in stopped.error or "weights" in stopped.error or "tracking" in stopped.error
    assert 0 < stopped.metrics["steps"] < 300  # the metrics of its log so far
    assert "2 runs (1 ok, 1 stopped)" in out
    summary = (tmp_path / "out" / "summary.md").read_text()
    assert "## Runs that did not complete (1)" in summary and "stopped at t = " in summary


def test_a_point_whose_path_is_infeasible_is_a_refused_row(tmp_path: Path) -> None:
    text = GRID_2X2.split("[grid]")[0].replace("duration = 0.3\n", "") + '[grid]\n"simulation.duration" = [0.3, 30.0]\n'
    outcome = run_sweep(load_spec(write_spec(tmp_path, text)), tmp_path / "out",
                        make_engine=lambda writer: InlineEngine(writer))
    by_duration = {r.params["simulation.duration"]: r for r in outcome.rows}
    assert by_duration[0.3].status == "ok"
    assert by_duration[30.0].status == "refused" and "edge of the workspace" in by_duration[30.0].error
    assert by_duration[30.0].metrics == {}


def test_a_dask_local_cluster_listens_on_127_0_0_1_only_and_has_no_dashboard() -> None:
    me = psutil.Process()

    def listening() -> set[tuple[int, str, int]]:
        found = set()
        for proc in [me, *me.children(recursive=True)]:
            try:
                conns = proc.net_connections(kind="inet")
            except psutil.NoSuchProcess:
                continue
            found |= {(proc.pid, c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN}
        return found

    before = listening()
    engine = DaskEngine(local_workers=2)
    try:
        sockets = listening() - before
        workers = engine.client.scheduler_info()["workers"]
        http = engine.client.dashboard_link  # the scheduler's HTTP server: health and metrics, no dashboard
        with pytest.raises(urllib.error.HTTPError) as page:
            urllib.request.urlopen(http, timeout=10)  # a loopback URL of our own cluster
        health = urllib.request.urlopen(http.replace("/status", "/health"), timeout=10).status
    finally:
        engine.close()
    assert http.startswith(f"http://{LOCALHOST}:") and page.value.code == 404 and health == 200
    assert engine.address.startswith(f"tcp://{LOCALHOST}:")
    assert len(workers) == 2 and all(address.startswith(f"tcp://{LOCALHOST}:") for address in workers)
    pids = {pid for pid, _, _ in sockets}
    assert len(pids) >= 3 and len(sockets) >= 3  # the scheduler here, and each worker process (nanny, worker)
    assert {ip for _, ip, _ in sockets} == {LOCALHOST}, sockets
    assert 8787 not in {port for _, _, port in sockets}  # nothing on the dashboard's default port either


def test_rows_of_an_inline_sweep_equal_those_of_worker_processes(tmp_path: Path,
                                                                 grid_runs: dict[str, SweepOutcome]) -> None:
    spec = load_spec(write_spec(tmp_path, GRID_2X2))
    inline = run_sweep(spec, tmp_path / "inline", make_engine=lambda writer: InlineEngine(writer)).rows
    for a, b in zip(inline, grid_runs["local"].rows, strict=True):
        assert a.params == b.params and _close(a.metrics, b.metrics)


def test_a_row_survives_a_round_trip_through_the_journal(tmp_path: Path) -> None:
    row = Row(run_id=3, params={"controller.gamma": 0.1 + 0.2, "trajectory.center": [1.0, 1.0, 0.0]},
              status="stopped", error="x", metrics={"rms_impedance_error_m": 1e-5, "final_rel_err_Gx": math.nan},
              wall_time_s=1.5)
    journal = Journal(tmp_path)
    journal.append(row)
    (back,) = journal.rows()
    assert back.params == row.params and back.metrics == {"rms_impedance_error_m": 1e-5, "final_rel_err_Gx": None}


def test_a_group_submitted_to_a_pool_a_dead_worker_broke_goes_back_and_is_rerun_alone() -> None:
    """The race a killed worker can start (tests/test_sweep_resume.py met it): the pool is broken before the future of
    the dead worker's group says so, and the driver submits the next group to it. ``LocalEngine.submit`` hands that
    group back as lost (``WorkerLost``, to be rerun) instead of raising, and the driver reruns it alone: its row is
    the run's own."""
    import os
    import warnings
    from concurrent.futures.process import BrokenProcessPool

    from rbfcontrol.sweep.driver import drive
    from rbfcontrol.sweep.engines import WorkerLost
    from rbfcontrol.sweep.groups import RunGroup
    from rbfcontrol.sweep.runner import RunTask

    scenario = Scenario.load("paper").with_overrides(duration_s=0.3)
    group = RunGroup(tasks=(RunTask(run_id=7, params={}, scenario=scenario),))
    engine = LocalEngine(1)

    def broken() -> None:  # the engine's pool, its one worker dead and the pool told so
        pool = engine._new_pool(1)
        with pytest.raises(BrokenProcessPool):
            pool.submit(os._exit, 1).result(timeout=120)
        engine._pool = pool

    broken()
    with pytest.raises(WorkerLost) as lost:
        engine.rows(engine.submit(group))
    assert lost.value.retry
    broken()
    rows: list[Row] = []
    groups = iter([group])
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        drive(engine, lambda: next(groups, None), rows.extend)
    engine.close()
    assert [str(w.message) for w in said] == [
        "a worker process died: rerunning the 1 run(s) in flight then, each alone"]
    assert [(r.run_id, r.status) for r in rows] == [(7, "ok")]
    own = simulate(scenario).metrics
    assert _close(rows[0].metrics, {k: own[k] for k in rows[0].metrics}), (rows[0].metrics, own)
