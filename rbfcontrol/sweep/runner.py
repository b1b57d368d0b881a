"""One run of a sweep, as a worker process runs it: the run's scenario (already overridden and validated)
through :func:`rbfcontrol.scenario.simulation.simulate` (no figures, no viewer), made into a
:class:`~rbfcontrol.sweep.journal.Row` whatever happens.

A run that stops midway (diverged, near-singular: :class:`~rbfcontrol.errors.SimulationError`) is a
``stopped`` row with the metrics of its log so far; a run whose scenario or path is refused before it steps
(any other :class:`~rbfcontrol.errors.RbfControlError`) is ``refused``; any other exception is ``failed``.
The sweep goes on in every case.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import RbfControlError, SimulationError
from ..scenario.scenario import Scenario
from ..scenario.simulation import Result, simulate
from .journal import Row

#: Writes a run's files (``log.npz``, ``metrics.json``) into a folder: given by the face that asks for
#: ``--keep-logs`` (``rbfcontrol.app.outputs``), so that the sweep does not depend on the application layer.
#: A module-level function, so that it pickles to worker processes by reference.
Writer = Callable[[Result, Path], object]


@dataclass(frozen=True)
class RunTask:
    """One run: its id, its parameters (dotted scenario key -> value), its validated scenario and, with
    ``--keep-logs``, the folder for its ``log.npz`` and ``metrics.json``."""

    run_id: int
    params: Mapping[str, Any]
    scenario: Scenario = field(repr=False)
    log_dir: str | None = None


def run_task(task: RunTask, writer: Writer | None = None) -> Row:
    """Simulate one run and return its row (module docstring); with ``writer`` and ``task.log_dir`` its
    files are written, a stopped run's too."""
    start = time.perf_counter()
    outcome: Result | BaseException
    try:
        outcome = simulate(task.scenario)
    except Exception as err:  # one run's unexpected error is its row: the other runs go on
        outcome = err
    return outcome_row(task, outcome, time.perf_counter() - start, writer)


def outcome_row(task: RunTask, outcome: Result | BaseException, wall_s: float, writer: Writer | None = None) -> Row:
    """The row of a run that gave ``outcome`` in ``wall_s`` [s]: its Result (``ok``, or ``stopped`` when the
    Result says so), or the error it raised (module docstring); the same row whether the run ran alone or in
    a batch (:func:`rbfcontrol.scenario.batch.batch_outcomes`)."""
    result: Result | None = None
    if isinstance(outcome, Result):
        result = outcome
        status, error = ("stopped", outcome.stopped) if outcome.stopped else ("ok", "")
    elif isinstance(outcome, SimulationError):
        result = outcome.result if isinstance(outcome.result, Result) else None
        status, error = "stopped", str(outcome)
    elif isinstance(outcome, RbfControlError):
        status, error = "refused", str(outcome)
    else:
        status, error = "failed", f"{type(outcome).__name__}: {outcome}"
    if writer is not None and task.log_dir is not None and result is not None:
        try:
            writer(result, Path(task.log_dir))
        except OSError as err:
            error = f"{error}; " if error else ""
            error += f"its log was not written to {task.log_dir} ({err.strerror})"
    # the numbers (``stopped``, a text, is the row's status and error)
    metrics = {k: v for k, v in result.metrics.items() if k != "stopped"} if result is not None else {}
    engine: dict[str, Any] = {}
    if result is not None and isinstance(result.meta.get("engine"), dict):
        path = result.meta["engine"]
        engine = {"path": path.get("path"), "key": path.get("key"),
                  "batch_size": int(result.meta.get("batch_episodes", 1))}
    return Row(run_id=task.run_id, params=dict(task.params), status=status, error=error, metrics=metrics,
               wall_time_s=wall_s, engine=engine)


def lost_row(task: RunTask, why: str) -> Row:
    """The row of a run whose worker process died under it (killed, out of memory, crashed in a library)."""
    return Row(run_id=task.run_id, params=dict(task.params), status="failed", error=why)
