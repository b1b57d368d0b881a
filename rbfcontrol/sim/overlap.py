"""Planning beside numba's start: where the kernels come from numba's just-in-time compiler
(:mod:`rbfcontrol.compiled`, ``jit`` mode or no compiled library), the first run of a process computes its plan
in a forked child while this process loads the loop's kernels (:class:`Forked`, :func:`load_loop_kernels`).

numba's first kernel module costs a process about a second (its import, its CPU target, the SciPy it checks
for), and planning a run costs about as much again (inverse kinematics along the path, in Python); both are
single-threaded Python, so on two cores they take the time of the longer instead of the sum. The child runs
the same code on a copy of the same objects (fork), so its plan is the one this process would compute, bit
for bit. It is only an accelerator: where :func:`can_fork` says no, when the fork or the child fails (bad
input included) or is not done in time, the caller plans itself, and raises what the plan raises. The compiled
library loads in about a millisecond: with it there is nothing to overlap."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable
from typing import Any, Generic, TypeVar

T = TypeVar("T")
#: The loop's kernel modules: loaded while the child plans (numba's just-in-time compiler).
LOOP_KERNELS = ("rbfcontrol.control.kernels", "rbfcontrol.model.kernels", "rbfcontrol.sim.kernels")


def can_fork() -> bool:
    """Whether helper processes may be forked here: on Linux (macOS lists fork, but a forked child that calls
    the system's BLAS may crash), with two cores or more (on one there is nothing to overlap), and not from a
    process that multiprocessing started itself (a sweep's worker, a daemonic process: they run one per core
    already, and a daemonic one may not have children), nor from one with other threads running (a live
    viewer's server: a lock one of them holds would stay held in the child)."""
    import multiprocessing  # with its sockets and pickling: loaded when a process may fork, not on import

    return (sys.platform.startswith("linux") and len(os.sched_getaffinity(0)) >= 2
            and multiprocessing.parent_process() is None and not multiprocessing.current_process().daemon
            and threading.active_count() == 1)


def kernels_loaded() -> bool:
    """Whether the loop's kernels cost this process nothing worth overlapping: they come from the compiled
    library, or their modules are loaded already."""
    from ..compiled import using_library  # (NumPy with it: this module is imported before, by the figures' worker)

    return using_library() or all(name in sys.modules for name in LOOP_KERNELS)


def load_loop_kernels() -> None:
    """Import the loop's kernel modules (compiled, or loaded from numba's cache, as they are imported)."""
    import importlib

    for name in LOOP_KERNELS:
        importlib.import_module(name)


def _child(fn: Callable[[], Any], conn: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the child
    try:
        answer = (fn(),)
    except BaseException:  # the parent computes it again and raises the error itself
        answer = None
    try:
        conn.send(answer)
        conn.close()
    except Exception:  # the parent is gone or stopped listening: nothing to tell
        pass


class Forked(Generic[T]):
    """``fn()`` computed in a forked child while this process goes on (module docstring). A context manager:
    leaving it ends the child if it is still running. ``timeout_s`` [s]: how long :meth:`result` waits."""

    def __init__(self, fn: Callable[[], T], timeout_s: float) -> None:
        self._proc: Any = None
        self._conn: Any = None
        self.timeout_s = timeout_s
        if not can_fork():
            return
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        try:
            self._conn, theirs = ctx.Pipe(duplex=False)
            self._proc = ctx.Process(target=_child, args=(fn, theirs), daemon=True)
            self._proc.start()
        except OSError:  # no process or pipe to be had (a pids limit, no memory, no descriptors)
            self.close()
            return
        theirs.close()  # the child's end: a child that dies is then an end of file here

    def result(self) -> tuple[T] | None:
        """``(fn(),)`` from the child, or None when there is none to give (compute it here)."""
        if self._proc is None:
            return None
        try:
            answer = self._conn.recv() if self._conn.poll(self.timeout_s) else None
        except Exception:  # an end of file (the child died), or what came cannot be read
            answer = None
        self.close()
        return answer

    def close(self) -> None:
        """End the child (it has answered, or its answer is no longer wanted)."""
        if self._proc is not None and self._proc.pid is not None:
            if self._proc.is_alive():
                self._proc.kill()
            self._proc.join()
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    def __enter__(self) -> Forked[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
