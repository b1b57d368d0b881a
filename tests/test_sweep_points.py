"""The pieces of a sweep on their own: grid and random points, run identity, run groups for a later batch
runner, the journal's cut-off last line, the metric names and units, the out folder's fingerprint, and
that importing the sweep loads none of its optional dependencies."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from sweep_text import GRID_2X2, SEARCH, write_spec

from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sweep.columns import header, metric_names, metric_unit
from rbfcontrol.sweep.groups import plan_groups
from rbfcontrol.sweep.journal import Journal, Row
from rbfcontrol.sweep.outdir import fingerprint
from rbfcontrol.sweep.points import grid_points, random_points, run_key
from rbfcontrol.sweep.runner import RunTask
from rbfcontrol.sweep.spec import Range, load_spec
from rbfcontrol.sweep.tables import write_tables

SEED = 7


def test_grid_points_are_the_cartesian_product_last_key_fastest() -> None:
    points = grid_points({"controller.gamma": (0.4, 4.0), "controller.k": (100.0, 200.0, 300.0)})
    assert points == [{"controller.gamma": g, "controller.k": k} for g in (0.4, 4.0) for k in (100.0, 200.0, 300.0)]


def test_random_points_are_seeded_draws_mapped_onto_their_ranges() -> None:
    ranges = {"controller.k": Range(100.0, 1000.0, "log"), "controller.lambda": Range(2.0, 20.0),
              "controller.rbf.nodes": Range(3.0, 9.0, integer=True)}
    points = random_points(ranges, 50, SEED)
    u = np.random.default_rng(SEED).random((50, 3))  # one point after the other, keys in order
    np.testing.assert_allclose([p["controller.k"] for p in points], 100.0 * 10.0 ** u[:, 0], rtol=1e-12)
    np.testing.assert_allclose([p["controller.lambda"] for p in points], 2.0 + 18.0 * u[:, 1], rtol=1e-12)
    assert [p["controller.rbf.nodes"] for p in points] == [math.floor(3 + 7 * x) for x in u[:, 2]]
    assert {p["controller.rbf.nodes"] for p in points} == set(range(3, 10))  # each whole number from 3 to 9
    assert all(isinstance(p["controller.rbf.nodes"], int) for p in points)


def test_the_first_points_of_a_larger_random_sample_are_the_smaller_sample() -> None:
    ranges = {"controller.gamma": Range(0.1, 100.0, "log"), "controller.k": Range(50.0, 500.0)}
    assert random_points(ranges, 12, SEED)[:5] == random_points(ranges, 5, SEED)


def test_a_run_is_identified_by_its_parameter_values_in_any_order() -> None:
    assert run_key({"a.b": 1.0, "c.d": [1, 2]}) == run_key({"c.d": [1, 2], "a.b": 1.0})
    assert run_key({"a.b": 0.1 + 0.2}) != run_key({"a.b": 0.3})


def test_runs_that_share_arm_reference_period_duration_and_networks_are_grouped(tmp_path: Path) -> None:
    paper = Scenario.load("paper")
    spec = load_spec(write_spec(tmp_path, GRID_2X2))
    tasks = [RunTask(i, p, spec.run_scenario(p)) for i, p in enumerate(grid_points(spec.grid))]
    other = {"simulation.duration": 0.2}  # another duration: another group
    tasks.append(RunTask(4, other, spec.run_scenario(other)))
    assert [len(g.tasks) for g in plan_groups(tasks)] == [1, 1, 1, 1, 1]  # max_batch = 1: each run alone
    groups = plan_groups(tasks, max_batch=3)
    assert [[t.run_id for t in g.tasks] for g in groups] == [[0, 1, 2], [3], [4]]
    assert [g.runner for g in groups] == ["batch", "single", "single"]
    spread = plan_groups(tasks, max_batch=3, workers=2)  # four runs of one key over two workers: two each
    assert [[t.run_id for t in g.tasks] for g in spread] == [[0, 1], [2, 3], [4]]
    assert groups[0].key == groups[1].key != groups[2].key
    assert groups[0].key is not None and groups[0].key.duration_s == 0.3 and groups[2].key is not None \
        and groups[2].key.duration_s == 0.2
    assert paper.dt_s == groups[0].key.dt_s


def test_the_journal_drops_a_cut_off_last_line_and_appends_after_it(tmp_path: Path) -> None:
    journal = Journal(tmp_path)
    journal.append(Row(run_id=0, params={"controller.k": 1.0}, status="ok"))
    with journal.path.open("a") as fh:
        fh.write('{"run_id": 1, "params": {"contr')  # the sweep was killed while writing
    assert [r.run_id for r in journal.rows()] == [0]
    journal.append(Row(run_id=2, params={"controller.k": 2.0}, status="ok"))
    assert [r.run_id for r in journal.rows()] == [0, 2]
    assert journal.path.read_text().count("\n") == 2


def test_a_broken_line_inside_the_journal_is_refused_naming_it(tmp_path: Path) -> None:
    journal = Journal(tmp_path)
    journal.path.write_text('{"run_id": 0, "params": {}, "status": "ok"}\nnot json\n{"run_id": 1}\n')
    with pytest.raises(Exception, match=r"journal\.jsonl: line 2 is not a row"):
        journal.rows()


def test_metric_names_are_the_keys_of_a_runs_metrics_with_their_units() -> None:
    result = simulate(Scenario.load("paper").with_overrides(duration_s=0.05))
    assert set(metric_names()) == set(result.metrics) - {"stopped"}  # the numbers; stopped is the row's status
    assert result.metrics["stopped"] is None  # as in metrics.json
    units = {name: metric_unit(name) for name in metric_names()}
    assert units["rms_impedance_error_m"] == "m" and units["peak_force_N"] == "N"
    assert units["chattering_N_per_s"] == "N/s" and units["wall_seconds"] == "s"
    assert units["final_err_Dx"] == "kg" and units["final_rel_err_Gx"] == "-" and units["steps"] == "-"
    assert header("controller.gamma") == "controller.gamma [kg s²/m²]" and header("wall_time_s") == "wall time [s]"


def test_the_fingerprint_ignores_the_count_but_not_what_defines_the_runs(tmp_path: Path) -> None:
    base = load_spec(write_spec(tmp_path, SEARCH))
    assert fingerprint(base) == fingerprint(base.with_size(count=30))
    other = load_spec(write_spec(tmp_path, SEARCH.replace("seed = 3", "seed = 4"), "other.toml"))
    assert fingerprint(base) != fingerprint(other)
    longer = base.with_size(duration_s=0.5)
    assert fingerprint(base) != fingerprint(longer) and math.isclose(longer.run_scenario({}).duration_s, 0.5)


def test_importing_the_sweep_loads_no_optional_dependency() -> None:
    code = ("import sys, rbfcontrol.sweep.run, rbfcontrol.app.sweep_run; "
            "print(sorted(m for m in ('dask', 'distributed', 'optuna', 'pyarrow', 'matplotlib') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "[]"


def test_list_and_mixed_parameters_are_list_and_text_columns(tmp_path: Path) -> None:
    import pyarrow.parquet as pq

    rows = [Row(run_id=i, params={"trajectory.center": [1.0, 1.0 + 0.05 * i, 0.0], "simulation.substeps": sub},
                status="ok", metrics={"rms_impedance_error_m": 1e-3 * (i + 1)}) for i, sub in enumerate((2, "auto"))]
    write_tables(rows, ["trajectory.center", "simulation.substeps"], tmp_path)
    table = pq.read_table(tmp_path / "results.parquet")
    assert table.column("trajectory.center").to_pylist() == [[1.0, 1.0, 0.0], [1.0, 1.05, 0.0]]
    assert table.column("simulation.substeps").to_pylist() == ["2", "auto"]
    lines = (tmp_path / "results.csv").read_text().splitlines()
    assert lines[1].startswith('0,"[1.0, 1.0, 0.0]",2,0.001,') and lines[2].startswith('1,"[1.0, 1.05, 0.0]",auto,')
