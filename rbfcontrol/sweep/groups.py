"""Run groups: the unit of work the engines hand to a worker, and the runners that execute one.

Runs that share the arm, the reference, the control period, the duration, the controller, the integrator
and the networks' shapes (:class:`BatchKey`) run together through the batch simulator
(:func:`rbfcontrol.scenario.batch.simulate_batch`: each its own loop, on threads), set up once: :func:`plan_groups`
gathers them, up to
``max_batch`` runs a group, spread over the engine's workers, and :func:`run_batched` runs such a group. A group
of one run (or every group, with ``max_batch = 1``) goes to :func:`run_singly`, one ``simulate`` call a run.
Either way a run's row is the one :func:`~rbfcontrol.sweep.runner.outcome_row` makes of its outcome.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

from ..scenario.scenario import Scenario
from .journal import Row
from .runner import RunTask, Writer, outcome_row, run_task

#: Runs per group at most (:func:`plan_groups`): a worker's batch, and the rows an interruption may lose with it.
MAX_BATCH = 64


@dataclass(frozen=True)
class BatchKey:
    """What runs must share to be stepped together (each field as canonical text)."""

    robot: str
    reference: str
    dt_s: float
    duration_s: float
    controller: str
    integrator: str
    networks: str


@dataclass(frozen=True)
class RunGroup:
    """Runs handed to one worker call, their shared :class:`BatchKey` and the name of their runner in
    :data:`RUNNERS`."""

    tasks: tuple[RunTask, ...]
    key: BatchKey | None = None
    runner: str = "single"
    threads: int = 1  #: the threads a batch's runs step on in the worker (rbfcontrol.sim.batch.run_loops)


class Runner(Protocol):
    """Executes a group in a worker: one row per task, in the group's order."""

    def __call__(self, group: RunGroup, writer: Writer | None) -> list[Row]: ...


def batch_key(scenario: Scenario) -> BatchKey:
    """The :class:`BatchKey` of a run's scenario."""
    rbf = scenario.rbf
    shapes = {"centres": rbf.centres, "nodes": rbf.nodes,
              "centres_q": None if rbf.centres_q is None else list(rbf.centres_q.shape),
              "centres_z": None if rbf.centres_z is None else list(rbf.centres_z.shape)}
    return BatchKey(robot=_text(scenario.robot), reference=repr(scenario.trajectory), dt_s=scenario.dt_s,
                    duration_s=scenario.duration_s, controller=scenario.controller, integrator=scenario.integrator,
                    networks=_text(shapes) if scenario.controller == "rbf" else "")


def plan_groups(tasks: Iterable[RunTask], *, max_batch: int = 1, workers: int = 1, threads: int = 1
                ) -> list[RunGroup]:
    """The tasks in groups of equal :class:`BatchKey`, in the order of each group's first task (so the runs start
    roughly in the plan's order): the runs of a key split evenly over ``workers`` groups (so that every worker has
    a batch), each of at most ``max_batch`` runs. Groups of more than one run go to the ``batch`` runner, on
    ``threads`` threads."""
    if max_batch < 1:
        raise ValueError(f"max_batch must be >= 1, got {max_batch}")
    tasks = list(tasks)
    order = {id(task): i for i, task in enumerate(tasks)}
    by_key: dict[BatchKey, list[RunTask]] = {}
    for task in tasks:
        by_key.setdefault(batch_key(task.scenario), []).append(task)
    groups = []
    for key, members in by_key.items():
        size = max(1, min(max_batch, math.ceil(len(members) / max(1, workers))))
        for i in range(0, len(members), size):
            part = tuple(members[i:i + size])
            groups.append(RunGroup(part, key, "batch" if len(part) > 1 else "single", threads))
    return sorted(groups, key=lambda g: order[id(g.tasks[0])])


def run_singly(group: RunGroup, writer: Writer | None) -> list[Row]:
    """Each run of the group alone, with its own ``simulate`` call."""
    return [run_task(task, writer) for task in group.tasks]


def run_batched(group: RunGroup, writer: Writer | None) -> list[Row]:
    """The group's runs through the batch simulator (:func:`rbfcontrol.scenario.batch.batch_outcomes`: their set-up
    shared, their loops on the group's threads); each row's wall time is its share of the group's.
    Should the batch itself fail unexpectedly, each run is run again alone and gets its own row."""
    from ..scenario.batch import batch_outcomes  # the kernels load in the worker, with its first batch

    start = time.perf_counter()
    try:
        outcomes = batch_outcomes([task.scenario for task in group.tasks], threads=group.threads)
    except Exception:  # not one run's error (those are outcomes): no row may be lost to it
        return run_singly(group, writer)
    share = (time.perf_counter() - start) / len(group.tasks)
    return [outcome_row(task, outcome, share, writer) for task, outcome in zip(group.tasks, outcomes, strict=True)]


#: Runner by name; a group of one run always goes to ``single``.
RUNNERS: dict[str, Runner] = {"single": run_singly, "batch": run_batched}


def execute(group: RunGroup, writer: Writer | None = None, runner: str | None = None) -> list[Row]:
    """What a worker calls: the group's rows, by ``runner`` or the group's own (a module-level function, so it
    pickles by reference)."""
    if len(group.tasks) == 1:
        return run_singly(group, writer)
    return RUNNERS[runner or group.runner](group, writer)


def _text(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=lambda x: x.tolist() if hasattr(x, "tolist") else repr(x))
