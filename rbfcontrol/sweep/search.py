"""``[search]``: an Optuna study (TPE by default) over the spec's ranges, minimising one metric of
``metrics.json`` under optional constraints ``metric <= max``.

The study lives in ``out/study.optuna.jsonl`` (Optuna's journal storage), so a resumed search continues it
and reruns no finished trial. Trials are asked one at a time as engine slots free up and told as their runs
finish (the journal row first, then the study). A trial whose run completes but breaks a constraint, or
stops midway (diverges), is a row that counts as failed (``feasible = false``) and, for the sampler, a
complete but infeasible trial (Optuna's ``set_constraint``): the constraint ``unfinished`` is the share
of the run not simulated, so the sampler learns where runs diverge instead of sampling there again (a
FAIL trial would teach it nothing). A refused or failed run (no metrics) is a FAIL trial. A trial left
running by an interrupted session is marked failed and its parameters are asked again first.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeGuard

from ..errors import InputError
from .driver import drive
from .engines import Engine
from .groups import RunGroup
from .journal import Row
from .runner import RunTask
from .spec import Range, SweepSpec

STUDY_FILE = "study.optuna.jsonl"
STUDY_NAME = "rbfcontrol-sweep"
#: The sampler's constraint on a run that stopped midway: the share of its duration not simulated (> 0).
UNFINISHED = "unfinished"


def _optuna() -> Any:
    try:
        import optuna
    except ImportError as err:
        from ..errors import RbfControlError

        raise RbfControlError(f"a [search] needs Optuna ({err}): pip install 'rbfcontrol[sweep]'") from err
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def open_study(spec: SweepSpec, out: Path) -> Any:
    """The search's study in ``out`` (created, or loaded to continue it)."""
    optuna = _optuna()
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(out / STUDY_FILE)))
    sampler = optuna.samplers.TPESampler(seed=spec.sampler_seed) if spec.sampler == "tpe" \
        else optuna.samplers.RandomSampler(seed=spec.sampler_seed)
    return optuna.create_study(storage=storage, sampler=sampler, study_name=STUDY_NAME, direction="minimize",
                               load_if_exists=True)


def distributions(ranges: dict[str, Range]) -> dict[str, Any]:
    """Optuna's distribution of each range (log-uniform for ``scale = "log"``, whole numbers for
    ``integer``)."""
    optuna = _optuna()
    dist = optuna.distributions
    return {key: dist.IntDistribution(int(r.low), int(r.high), log=r.scale == "log") if r.integer
            else dist.FloatDistribution(r.low, r.high, log=r.scale == "log") for key, r in ranges.items()}


def constraint_values(row: Row, spec: SweepSpec) -> dict[str, float]:
    """``metric - max`` per constraint (<= 0: met); a metric the run does not have counts as broken by 1."""
    values = {}
    for name, bound in spec.constraints.items():
        got = row.metrics.get(name)
        values[name] = float(got) - bound if _finite(got) else 1.0
    return values


def unfinished(row: Row, duration_s: float) -> float:
    """The share of the run's duration not simulated: 0 for a complete run, up to 1."""
    if row.status == "ok":
        return 0.0
    simulated = row.metrics.get("sim_seconds")
    return max(0.0, 1.0 - float(simulated) / duration_s) if _finite(simulated) else 1.0


def objective(row: Row, spec: SweepSpec) -> float | None:
    """The metric to minimise, or None when the run did not complete (a FAIL trial)."""
    value = row.metrics.get(spec.minimize)
    return float(value) if row.status == "ok" and _finite(value) else None


def judge(row: Row, spec: SweepSpec) -> Row:
    """Set ``row.feasible`` (completed, and every constraint met) and say which constraint broke."""
    broken = [f"{name} = {row.metrics.get(name, 'missing'):.6g} > {spec.constraints[name]:g}"
              if _finite(row.metrics.get(name)) else f"{name} is missing"
              for name, excess in constraint_values(row, spec).items() if excess > 0.0]
    row.feasible = objective(row, spec) is not None and not broken
    if broken and row.status == "ok":
        row.error = "breaks the constraint " + "; ".join(broken)
    return row


def run_search(spec: SweepSpec, out: Path, engine: Engine, done: list[Row],
               on_rows: Callable[[list[Row]], None], *, log_dir: Callable[[int], str | None],
               on_tick: Callable[[], None] | None = None) -> None:
    """Run the search's remaining trials (``spec.count`` minus the ``done`` rows) on ``engine``; each
    finished trial's row goes to ``on_rows`` (the journal) before the study is told."""
    optuna = _optuna()
    study = open_study(spec, out)
    space = distributions(dict(spec.ranges))
    finished = {row.run_id: row for row in done}
    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        row = finished.get(trial.number)  # killed after its row was written, before the study was told
        value = objective(row, spec) if row is not None and row.feasible is not False else None
        if value is None:
            study.tell(trial.number, state=optuna.trial.TrialState.FAIL)
        else:
            study.tell(trial.number, value)
        if row is None:  # interrupted: its parameters are asked again first
            study.enqueue_trial(dict(trial.params))
    trials: dict[int, Any] = {}
    asked = 0
    remaining = spec.count - len(finished)

    def next_group() -> RunGroup | None:
        nonlocal asked
        while asked < remaining:
            trial = study.ask(space)
            asked += 1
            params = {key: trial.params[key] for key in spec.ranges}
            try:
                scenario = spec.run_scenario(params, label=f"trial {trial.number}")
            except InputError as err:  # e.g. a combination the schema refuses: a refused trial, the search goes on
                record([Row(run_id=trial.number, params=params, status="refused", error=str(err))], trial)
                continue
            trials[trial.number] = (trial, scenario.duration_s)
            return RunGroup((RunTask(trial.number, params, scenario, log_dir(trial.number)),))
        return None

    def record(rows: list[Row], refused: Any = None) -> None:
        for row in rows:
            judge(row, spec)
            on_rows([row])
            trial, duration_s = (refused, 1.0) if refused is not None else trials.pop(row.run_id)
            value = row.metrics.get(spec.minimize)
            if row.status not in ("ok", "stopped") or not _finite(value):
                study.tell(trial, state=optuna.trial.TrialState.FAIL)
                continue
            for name, excess in constraint_values(row, spec).items():
                trial.set_constraint(name, excess)
            trial.set_constraint(UNFINISHED, unfinished(row, duration_s))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", category=optuna.exceptions.ExperimentalWarning)
                study.tell(trial, float(value))

    drive(engine, next_group, record, on_tick=on_tick)


def _finite(value: Any) -> TypeGuard[float]:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
