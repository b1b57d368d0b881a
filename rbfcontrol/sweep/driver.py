"""Keeping an engine busy: up to ``engine.slots`` groups in flight, the next one asked for when a slot frees
(so a search asks its sampler as late as it can), rows handed on as each group finishes.

Groups whose worker died (:class:`~rbfcontrol.sweep.engines.WorkerLost` with ``retry``) are run again, each
alone, once the groups in flight have come back: a run that was only beside the one that killed its worker
loses nothing, and the one that did is a ``failed`` row if it kills its worker again.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from .engines import Engine, WorkerLost
from .groups import RunGroup
from .journal import Row
from .runner import lost_row

#: How long one wait for a finished group lasts before ``on_tick`` is called [s].
POLL_S = 0.5


def drive(engine: Engine, next_group: Callable[[], RunGroup | None], on_rows: Callable[[list[Row]], None], *,
          on_tick: Callable[[], None] | None = None, poll_s: float = POLL_S) -> None:
    """Run every group ``next_group`` gives (until it gives None), calling ``on_rows`` with each group's
    rows as they come back. KeyboardInterrupt goes through: the caller stops the engine."""
    in_flight: dict[Any, RunGroup] = {}
    lost: list[RunGroup] = []
    exhausted = False
    while True:
        while not exhausted and not lost and len(in_flight) < engine.slots:
            group = next_group()
            if group is None:
                exhausted = True
                break
            in_flight[engine.submit(group)] = group
        if not in_flight:
            if not lost:
                return
            runs = sum(len(group.tasks) for group in lost)
            warnings.warn(f"a worker process died: rerunning the {runs} run(s) in flight then, each alone",
                          RuntimeWarning, stacklevel=2)
            for group in lost:  # the pool is rebuilt for each; nothing else runs meanwhile
                on_rows(engine.run_alone(group))
            lost = []
            continue
        for handle in engine.wait(list(in_flight), poll_s):
            group = in_flight.pop(handle)
            try:
                rows = engine.rows(handle)
            except WorkerLost as err:
                if err.retry:
                    lost.append(group)
                else:
                    on_rows([lost_row(task, str(err)) for task in group.tasks])
                continue
            on_rows(rows)
        if on_tick is not None:
            on_tick()
