"""A batch: many closed loops run at once on threads (:func:`run_loops`), each loop a single run's own.

An episode of a batch is a :class:`rbfcontrol.sim.loop.ClosedLoop` like any other, on its own copy of the arm
(:meth:`rbfcontrol.model.robot.Robot.copy`: its own Pinocchio data, and its own model for a payload to change) with
its own plant, controller and sensor: the same engine, compiled or reference, as the run alone, and so the same
log to the last bit. The compiled engine's kernels release the GIL (rbfcontrol/compiled.py), so episodes on ``T``
threads step side by side on T cores; what a loop does in Python between its stretches of periods holds the GIL.
What a batch shares is its set-up, done once by the caller (:mod:`rbfcontrol.scenario.batch`: the arm, the plan
of each distinct path, the networks' layers).

Ctrl-C stops every episode where it is, each with the single run's "interrupted at t = ..." and its log so far.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Sequence
from concurrent.futures import FIRST_EXCEPTION, ThreadPoolExecutor, wait

from .guards import InterruptFlag
from .loop import ClosedLoop, LoopRun


def default_threads() -> int:
    """The cores this process may run on (its CPU affinity where the platform has one)."""
    affinity = getattr(os, "sched_getaffinity", None)
    return max(1, len(affinity(0)) if affinity is not None else os.cpu_count() or 1)


def run_loops(loops: Sequence[ClosedLoop], threads: int | None = None) -> list[LoopRun]:
    """Run every loop to its end on ``threads`` threads (None: :func:`default_threads`, at most one a loop) and
    return their runs in order. An exception other than a run's stop (which is in its LoopRun) is raised once
    every thread has finished."""
    if threads is not None and threads < 1:
        raise ValueError(f"threads must be >= 1, got {threads}")
    count = min(len(loops), threads or default_threads())
    if count <= 1:
        return [loop.run() for loop in loops]
    stop = threading.Event()
    with InterruptFlag() as interrupt, ThreadPoolExecutor(count, thread_name_prefix="rbfcontrol-episode") as pool:
        futures = [pool.submit(loop.run, stop=stop) for loop in loops]
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=0.05, return_when=FIRST_EXCEPTION)
            if interrupt.raised or any(f.exception() is not None for f in done):
                stop.set()  # each episode stops at its next stretch, keeping its log
    return [f.result() for f in futures]
