"""Run groups: the unit of work the engines hand to a worker, and the runners that execute one.

Runs that share the arm, the reference, the control period, the duration, the controller, the integrator
and the networks' shapes (:class:`BatchKey`) can be stepped in lock-step by a batch simulator, planned once;
:func:`plan_groups` gathers them, up to ``max_batch`` runs a group. Until a batch runner is registered in
:data:`RUNNERS`, every group holds one run (``max_batch = 1``) and :func:`run_singly` runs it with one
``simulate`` call; a batch runner takes a group and returns its rows in the same order.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Protocol

from ..scenario.scenario import Scenario
from .journal import Row
from .runner import RunTask, Writer, run_task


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
    """Runs handed to one worker call, and their shared :class:`BatchKey`."""

    tasks: tuple[RunTask, ...]
    key: BatchKey | None = None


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


def plan_groups(tasks: Iterable[RunTask], *, max_batch: int = 1) -> list[RunGroup]:
    """The tasks in groups of equal :class:`BatchKey`, at most ``max_batch`` runs each, in the order of each
    group's first task (so the runs start roughly in the plan's order)."""
    if max_batch < 1:
        raise ValueError(f"max_batch must be >= 1, got {max_batch}")
    tasks = list(tasks)
    order = {id(task): i for i, task in enumerate(tasks)}
    by_key: dict[BatchKey, list[RunTask]] = {}
    for task in tasks:
        by_key.setdefault(batch_key(task.scenario), []).append(task)
    groups = []
    for key, members in by_key.items():
        groups += [RunGroup(tuple(members[i:i + max_batch]), key) for i in range(0, len(members), max_batch)]
    return sorted(groups, key=lambda g: order[id(g.tasks[0])])


def run_singly(group: RunGroup, writer: Writer | None) -> list[Row]:
    """Each run of the group alone, with its own ``simulate`` call."""
    return [run_task(task, writer) for task in group.tasks]


#: Runner by name; a group of one run always goes to ``single``.
RUNNERS: dict[str, Runner] = {"single": run_singly}


def execute(group: RunGroup, writer: Writer | None = None, runner: str = "single") -> list[Row]:
    """What a worker calls: the group's rows (a module-level function, so it pickles by reference)."""
    if len(group.tasks) == 1:
        return run_singly(group, writer)
    return RUNNERS[runner](group, writer)


def _text(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=lambda x: x.tolist() if hasattr(x, "tolist") else repr(x))
