"""Planning beside numba's start: the first run of a process computes its plan in a forked child while this
process loads the loop's compiled kernels (:class:`Forked`, :func:`load_loop_kernels`).

numba's first kernel module costs a process about a second (its import, its CPU target, the SciPy it checks
for), and planning a run costs about as much again (inverse kinematics along the path, in Python); both are
single-threaded Python, so on two cores they take the time of the longer instead of the sum. The child runs
the same code on a copy of the same objects (fork), so its plan is the one this process would compute, bit
for bit. It is only an accelerator: off Linux, on one core, in a daemonic process (a sweep's worker,
which may not have children), when the child fails (bad input included) or is not done in time, the caller
plans itself, and raises what the plan raises.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from typing import Any, Generic, TypeVar

T = TypeVar("T")
TIMEOUT_S = 600.0  # [s] for the child's answer: longer than any plan of a valid scenario
#: The loop's compiled kernels (numba): loaded while the child plans.
LOOP_KERNELS = ("rbfcontrol.control.kernels", "rbfcontrol.model.kernels", "rbfcontrol.sim.kernels")


def kernels_loaded() -> bool:
    """Whether this process has the loop's kernels already (then there is nothing to overlap)."""
    return all(name in sys.modules for name in LOOP_KERNELS)


def load_loop_kernels() -> None:
    """Import the loop's kernel modules (compiled, or loaded from numba's cache, as they are imported)."""
    import importlib

    for name in LOOP_KERNELS:
        importlib.import_module(name)


def _child(fn: Callable[[], Any], conn: Any) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the child
    try:
        value = fn()
    except BaseException:  # the parent computes it again and raises the error itself
        conn.send(None)
    else:
        conn.send((value,))
    conn.close()


class Forked(Generic[T]):
    """``fn()`` computed in a forked child while this process goes on (module docstring). A context manager:
    leaving it ends the child if it is still running."""

    def __init__(self, fn: Callable[[], T]) -> None:
        self._proc: Any = None
        self._conn: Any = None
        import multiprocessing  # with its sockets and pickling: loaded when a process is forked, not on import

        if (not sys.platform.startswith("linux") or multiprocessing.current_process().daemon
                or len(os.sched_getaffinity(0)) < 2):
            return  # (macOS lists fork, but a forked child that calls the system's BLAS may crash; one core: no gain)
        ctx = multiprocessing.get_context("fork")
        self._conn, theirs = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=_child, args=(fn, theirs), daemon=True)
        self._proc.start()
        theirs.close()

    def result(self) -> tuple[T] | None:
        """``(fn(),)`` from the child, or None when there is none to give (compute it here)."""
        if self._proc is None:
            return None
        try:
            answer = self._conn.recv() if self._conn.poll(TIMEOUT_S) else None
        except (EOFError, OSError):
            answer = None
        self.close()
        return answer

    def close(self) -> None:
        if self._proc is None:
            return
        self._proc.join(timeout=0.5)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()
        self._proc = None

    def __enter__(self) -> Forked[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
