"""Every sweep spec in ``examples/*.toml`` validates as it is, says in its header how to run it, and runs at
a small size: 0.2 s a run, the first two values of each grid key, two trials of a search (each run in this
process). ``tests/test_examples.py`` runs the Python examples."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from rbfcontrol.sweep.engines import InlineEngine
from rbfcontrol.sweep.run import run_sweep
from rbfcontrol.sweep.spec import check_values, load_spec

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
SPECS = sorted(p.name for p in EXAMPLES.glob("*.toml"))
SMALL_S = 0.2  # [s] each run
SMALL_VALUES = 2  # values of each grid key
SMALL_TRIALS = 2


def test_the_examples_hold_a_grid_over_the_adaptation_gains_and_a_search() -> None:
    assert "sweep_adaptation_gains.toml" in SPECS and "search_gains.toml" in SPECS
    grid = load_spec(EXAMPLES / "sweep_adaptation_gains.toml")
    assert grid.kind == "grid" and set(grid.keys) == {"controller.gamma", "controller.m", "controller.n"}
    search = load_spec(EXAMPLES / "search_gains.toml")
    assert search.kind == "search" and search.count >= 50 and search.scenario == "paper-tuned"


@pytest.mark.parametrize("name", SPECS)
def test_example_spec_says_how_to_run_it(name: str) -> None:
    header = [line for line in (EXAMPLES / name).read_text().splitlines() if line.startswith("#")]
    assert any(f"rbfcontrol sweep examples/{name}" in line for line in header), header


@pytest.mark.parametrize("name", SPECS)
def test_example_spec_validates_and_runs_small(name: str, tmp_path: Path) -> None:
    spec = load_spec(EXAMPLES / name)
    if spec.kind == "grid":
        grid = {key: values[:SMALL_VALUES] for key, values in spec.grid.items()}
        spec = dataclasses.replace(spec, grid=grid, count=math.prod(len(v) for v in grid.values()))
        check_values(spec)
        spec = spec.with_size(duration_s=SMALL_S)
    else:
        spec = spec.with_size(duration_s=SMALL_S, count=SMALL_TRIALS)
    outcome = run_sweep(spec, tmp_path / "out", make_engine=lambda writer: InlineEngine(writer))
    assert len(outcome.rows) == spec.count
    assert all(row.status in ("ok", "stopped") for row in outcome.rows), [r.error for r in outcome.rows]
    assert all(row.metrics["sim_seconds"] <= SMALL_S + 1e-12 for row in outcome.rows)
    for file in ("results.parquet", "results.csv", "summary.md"):
        assert (tmp_path / "out" / file).is_file(), file
