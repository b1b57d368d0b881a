"""``[search]``: Optuna trials over ranges find a better metric than the first trial, a constraint broken is
a row that counts as failed (and an infeasible trial for the sampler), a diverging trial likewise, and a
resumed search continues its study: no finished trial is run again, an interrupted one is.

The runs are 0.3 s of the paper's task in this process (the in-process engine): what is tested here is the
search, not the engines (``test_sweep_runs.py``)."""

from __future__ import annotations

import math
from pathlib import Path

import optuna
import pytest
from sweep_text import SEARCH, write_spec

from rbfcontrol.sweep.engines import InlineEngine
from rbfcontrol.sweep.journal import Journal
from rbfcontrol.sweep.run import SweepOutcome, run_sweep
from rbfcontrol.sweep.search import UNFINISHED, distributions, open_study
from rbfcontrol.sweep.spec import load_spec

METRIC = "rms_impedance_error_m"


def _inline(writer: object) -> InlineEngine:
    return InlineEngine(None)


def _search(tmp_path: Path, text: str = SEARCH, *, trials: int | None = None, resume: bool = False,
            out: str = "out") -> SweepOutcome:
    spec = load_spec(write_spec(tmp_path, text))
    if trials is not None:
        spec = spec.with_size(count=trials)
    return run_sweep(spec, tmp_path / out, resume=resume, make_engine=_inline)


def test_a_search_finds_a_better_metric_than_its_first_trial(tmp_path: Path) -> None:
    outcome = _search(tmp_path)
    rows = outcome.rows
    assert [r.run_id for r in rows] == list(range(8))
    first = rows[0]
    assert first.status == "ok"
    assert outcome.best is not None and outcome.best.metrics[METRIC] < first.metrics[METRIC]
    assert outcome.best.metrics[METRIC] == min(r.metrics[METRIC] for r in rows if r.feasible)
    assert all(50.0 <= r.params["controller.k"] <= 400.0 and 2.0 <= r.params["controller.lambda"] <= 20.0
               for r in rows)
    study = open_study(load_spec(write_spec(tmp_path, SEARCH)), tmp_path / "out")
    complete = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(study.trials) == 8 and len(complete) == sum(r.status in ("ok", "stopped") for r in rows)
    for trial in complete:  # the study holds the rows' values: it is what the sampler learns from
        assert trial.value == rows[trial.number].metrics[METRIC]
        assert trial.params == rows[trial.number].params


def test_a_search_resumed_with_more_trials_reruns_no_finished_trial(tmp_path: Path) -> None:
    _search(tmp_path, trials=3)
    before = (tmp_path / "out" / "journal.jsonl").read_text().splitlines()
    outcome = _search(tmp_path, trials=5, resume=True)
    after = (tmp_path / "out" / "journal.jsonl").read_text().splitlines()
    assert after[:3] == before and len(after) == 5 and outcome.ran == 2 and outcome.resumed
    assert [r.run_id for r in outcome.rows] == [0, 1, 2, 3, 4]


def test_a_trial_left_running_by_an_interrupted_search_is_asked_again(tmp_path: Path) -> None:
    _search(tmp_path, trials=2)
    spec = load_spec(write_spec(tmp_path, SEARCH))
    study = open_study(spec, tmp_path / "out")
    orphan = study.ask(distributions(dict(spec.ranges)))  # asked, never told: the session was killed
    params = dict(orphan.params)
    outcome = _search(tmp_path, trials=3, resume=True)
    study = open_study(spec, tmp_path / "out")
    assert study.trials[orphan.number].state == optuna.trial.TrialState.FAIL
    assert len(outcome.rows) == 3 and outcome.ran == 1
    assert outcome.rows[-1].params == params  # the interrupted trial's point, run now
    assert len(Journal(tmp_path / "out").rows()) == 3


def test_a_constraint_that_no_run_meets_makes_every_row_infeasible(tmp_path: Path) -> None:
    text = SEARCH.replace("[search]", '[search]\nconstraints = { "peak_force_N" = 100.0 }')  # the wall gives 127 N
    outcome = _search(tmp_path, text, trials=3)
    assert all(r.feasible is False for r in outcome.rows) and outcome.best is None
    for row in outcome.rows:
        if row.status == "ok":
            assert row.error == f"breaks the constraint peak_force_N = {row.metrics['peak_force_N']:.6g} > 100"
    study = open_study(load_spec(write_spec(tmp_path, text)), tmp_path / "out")
    for trial in study.get_trials(states=(optuna.trial.TrialState.COMPLETE,)):
        assert trial.constraints["peak_force_N"] == pytest.approx(outcome.rows[trial.number].metrics["peak_force_N"]
                                                                  - 100.0, rel=1e-12)
    assert "No run completed within the constraints." in (tmp_path / "out" / "summary.md").read_text()


def test_a_diverging_trial_counts_as_failed_and_as_unfinished_for_the_sampler(tmp_path: Path) -> None:
    text = SEARCH.replace('"controller.k" = { low = 50.0, high = 400.0, scale = "log" }',
                          '"controller.gamma" = { low = 1e9, high = 2e9 }')  # every trial diverges
    outcome = _search(tmp_path, text, trials=2)
    assert [r.status for r in outcome.rows] == ["stopped", "stopped"] and outcome.best is None
    assert all(r.feasible is False and r.error.startswith("stopped at t = ") for r in outcome.rows)
    study = open_study(load_spec(write_spec(tmp_path, text)), tmp_path / "out")
    for trial in study.trials:
        row = outcome.rows[trial.number]
        assert trial.state == optuna.trial.TrialState.COMPLETE
        assert trial.constraints[UNFINISHED] == pytest.approx(1.0 - row.metrics["sim_seconds"] / 0.3, rel=1e-12)
        assert 0.0 < trial.constraints[UNFINISHED] <= 1.0 and math.isfinite(trial.value)
