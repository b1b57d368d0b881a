"""Processes that draw the figures beside the run (:class:`FigureWorkers`).

Forked before the closed loop starts, each imports matplotlib while the loop runs (the loop keeps one core
busy; on a machine of two or more the other is idle meanwhile), then waits. When the run is done, each draws
its share of the figures while this process writes the viewer page: the figures cost the command about
half their drawing time instead of their import and all of it. Where fork is not available, or a worker
fails or times out, :func:`rbfcontrol.app.run.write_outputs` draws the figures itself.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: The figures of each worker (:data:`rbfcontrol.app.plots.FIGURES`), balanced by their drawing times: on the
#: paper's run fig2 0.8 s, fig3 0.6 s, fig4 0.7 s, fig5 0.4 s, fig6 1.0 s (one core of the 2-core machine).
SHARES: tuple[tuple[str, ...], ...] = (("fig2", "fig3", "fig5"), ("fig4", "fig6"))
TIMEOUT_S = 300.0  # [s] for a worker to answer once the run is done
NICENESS = 10  # the workers' scheduling priority below this process's (os.nice)


@dataclass(frozen=True)
class FigureJob:
    """What the figures are drawn from (:func:`rbfcontrol.app.plots.write_figures`): plain arrays and
    numbers, sent to the workers through a pipe."""

    log: Mapping[str, np.ndarray]
    matrices: Mapping[str, np.ndarray]
    meta: Mapping[str, object]
    out_dir: Path
    wall_position_m: float | None
    ideal_peak_n: float | None

    def draw(self, only: Sequence[str] | None = None) -> list[Path]:
        from . import plots  # matplotlib takes a second to import

        return plots.write_figures(self.log, self.matrices, self.meta, self.out_dir,
                                   wall_position_m=self.wall_position_m, ideal_peak_n=self.ideal_peak_n, only=only)


def _serve(conn: Any, share: tuple[str, ...]) -> None:
    """A worker: import matplotlib, wait for the job (None: nothing to draw), draw ``share``, send the paths."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the workers
    os.nice(NICENESS)  # the loop first: the import and the drawing take the cores it leaves
    from . import plots  # noqa: F401  (the import is the work done while the loop runs)

    try:
        job = conn.recv()
    except (EOFError, OSError):
        return
    if job is not None:
        conn.send([str(p) for p in job.draw(share)])
    conn.close()


class FigureWorkers:
    """One forked process per share of :data:`SHARES` (none where fork is not available). A context manager:
    leaving it ends the workers still running."""

    def __init__(self, shares: Sequence[tuple[str, ...]] = SHARES) -> None:
        self._workers: list[tuple[Any, Any]] = []
        import multiprocessing  # with its sockets and pickling: loaded when a process is forked, not on import

        if "fork" not in multiprocessing.get_all_start_methods():
            return
        ctx = multiprocessing.get_context("fork")
        for share in shares:
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(theirs, share), daemon=True)
            proc.start()
            theirs.close()
            self._workers.append((proc, mine))

    def start(self, job: FigureJob) -> bool:
        """Send ``job`` to every worker; False if there are none or one cannot be reached (draw it here)."""
        if not self._workers:
            return False
        try:
            for _, conn in self._workers:
                conn.send(job)
        except (OSError, ValueError):
            return False
        return True

    def collect(self) -> list[Path] | None:
        """The paths the workers drew, in :data:`SHARES` order; None when one failed or timed out."""
        drawn: list[Path] = []
        for proc, conn in self._workers:
            try:
                paths = conn.recv() if conn.poll(TIMEOUT_S) else None
            except (EOFError, OSError):
                paths = None
            proc.join(timeout=TIMEOUT_S)
            if paths is None or proc.exitcode != 0:
                return None
            drawn += [Path(p) for p in paths]
        return drawn

    def close(self) -> None:
        for proc, conn in self._workers:
            if proc.is_alive():
                try:
                    conn.send(None)  # nothing to draw: the worker returns
                except (OSError, ValueError):
                    pass
                proc.join(timeout=1.0)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()
        self._workers = []

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
