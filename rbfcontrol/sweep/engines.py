"""Where the runs execute: local worker processes (the default, one per core), or this process alone. The
Dask engine is in :mod:`.dask_engine`. Each engine takes :class:`~rbfcontrol.sweep.groups.RunGroup` s and
gives back their rows; :func:`rbfcontrol.sweep.driver.drive` keeps ``slots`` groups in flight.

Local workers are a :class:`concurrent.futures.ProcessPoolExecutor` of spawned processes. Each worker
leaves the terminal's process group, so that Ctrl-C reaches the sweep alone (which then stops the workers:
a run interrupted inside a worker would come back as a finished ``stopped`` row), and exits when the sweep's
process is gone. A worker that dies (killed, out of memory, crashed in a library) breaks the whole pool:
the groups then in flight are handed back as lost (:class:`WorkerLost`), the driver reruns each one alone
(:meth:`LocalEngine.run_alone`), and only a run that kills its worker again is a ``failed`` row.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from collections.abc import Collection
from concurrent import futures
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Protocol

from ..sim.batch import default_threads
from .groups import RunGroup, execute
from .journal import Row
from .runner import Writer, lost_row

#: How often a worker checks that the sweep's process is still there [s].
PARENT_POLL_S = 1.0
LOST = "its worker process died (killed, out of memory, or crashed in a library)"


class WorkerLost(Exception):
    """A group's worker process died before it returned. ``retry``: the group may be rerun alone (a local
    pool breaks as a whole, so the lost groups include innocent ones); else its runs are ``failed`` rows."""

    def __init__(self, message: str, *, retry: bool = True) -> None:
        self.retry = retry
        super().__init__(message)


class Engine(Protocol):
    """What the driver needs of an engine."""

    @property
    def slots(self) -> int:
        """How many groups to keep in flight."""
        ...

    def submit(self, group: RunGroup) -> Any: ...

    def wait(self, handles: Collection[Any], timeout_s: float) -> set[Any]:
        """The handles that are done (at least one, unless ``timeout_s`` [s] passed first)."""
        ...

    def rows(self, handle: Any) -> list[Row]:
        """The rows of a done handle; raises :class:`WorkerLost` if its worker died."""
        ...

    def run_alone(self, group: RunGroup) -> list[Row]:
        """Run a lost group with nothing beside it: its rows, or ``failed`` rows if it is lost again."""
        ...

    def close(self, *, cancel: bool = False) -> None:
        """Release the workers (``cancel``: without waiting for the runs in flight)."""
        ...


class InlineEngine:
    """Runs each group in this process, one at a time (``workers = 0``: for debugging, and for the Python
    API where worker start-up would cost more than the runs)."""

    slots = 1

    def __init__(self, writer: Writer | None = None) -> None:
        self.writer = writer

    def submit(self, group: RunGroup) -> _Pending:
        return _Pending(group)

    def wait(self, handles: Collection[Any], timeout_s: float) -> set[Any]:
        return set(handles)

    def rows(self, handle: _Pending) -> list[Row]:
        rows = execute(handle.group, self.writer)
        if any(r.status == "stopped" and r.error.startswith("interrupted") for r in rows):
            raise KeyboardInterrupt  # Ctrl-C stopped the loop in this process: the sweep stops, the run is unfinished
        return rows

    def run_alone(self, group: RunGroup) -> list[Row]:
        return self.rows(_Pending(group))

    def close(self, *, cancel: bool = False) -> None:
        pass


class _Pending:
    """A group the inline engine will run when asked for its rows (hashed by identity)."""

    def __init__(self, group: RunGroup) -> None:
        self.group = group


class LocalEngine:
    """``workers`` local worker processes (module docstring)."""

    def __init__(self, workers: int | None = None, writer: Writer | None = None) -> None:
        self.workers = workers or default_threads()  # one a core
        self.writer = writer
        self._pool: futures.ProcessPoolExecutor | None = None

    @property
    def slots(self) -> int:
        return self.workers

    def _new_pool(self, workers: int) -> futures.ProcessPoolExecutor:
        return futures.ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                           initializer=_worker_start, initargs=(os.getpid(),))

    def submit(self, group: RunGroup) -> futures.Future[list[Row]]:
        if self._pool is None:
            self._pool = self._new_pool(self.workers)
        try:
            return self._pool.submit(execute, group, self.writer)
        except BrokenProcessPool as err:  # a worker died since the last wait, and its group's future does not say
            lost: futures.Future[list[Row]] = futures.Future()  # so yet: this group goes back with it (rows: lost)
            lost.set_exception(err)
            return lost

    def wait(self, handles: Collection[Any], timeout_s: float) -> set[Any]:
        done, _ = futures.wait(handles, timeout=timeout_s, return_when=futures.FIRST_COMPLETED)
        return set(done)

    def rows(self, handle: futures.Future[list[Row]]) -> list[Row]:
        try:
            return handle.result()
        except BrokenProcessPool as err:
            self._drop_pool()
            raise WorkerLost(str(err)) from err

    def run_alone(self, group: RunGroup) -> list[Row]:
        pool = self._new_pool(1)
        try:
            return pool.submit(execute, group, self.writer).result()
        except BrokenProcessPool:
            return [lost_row(task, LOST) for task in group.tasks]
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self, *, cancel: bool = False) -> None:
        if self._pool is None:
            return
        if cancel:
            _terminate(self._pool)
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None

    def _drop_pool(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = None


def _terminate(pool: futures.ProcessPoolExecutor) -> None:
    """Stop a pool's workers now (Python 3.14 has ``terminate_workers``; before it, the pool's processes)."""
    terminate = getattr(pool, "terminate_workers", None)
    if terminate is not None:
        terminate()
        return
    for process in list(getattr(pool, "_processes", {}).values()):
        process.terminate()


def _worker_start(parent_pid: int) -> None:
    """A worker's set-up: out of the terminal's process group (Ctrl-C is the sweep's to handle), and gone
    when the sweep's process is."""
    os.setpgrp()
    threading.Thread(target=_exit_with_parent, args=(parent_pid,), daemon=True, name="exit-with-parent").start()


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)
