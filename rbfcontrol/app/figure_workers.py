"""Processes that draw the figures beside the run (:class:`FigureWorkers`).

Forked before the closed loop starts, each imports matplotlib while the loop runs (the loop keeps one core
busy; on a machine of two or more the other is idle meanwhile), then waits. When the run is done, each draws
its share of the figures while this process writes the viewer page: the figures cost the command about
half their drawing time instead of their import and all of it. Where helpers may not be forked
(:func:`rbfcontrol.sim.overlap.can_fork`), for a log too long to send through a pipe cheaply, or when a
worker fails or is not done in time, every worker is ended and :func:`rbfcontrol.app.run.write_outputs` draws
the figures itself.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..sim.overlap import can_fork

#: The figures of each worker (:data:`rbfcontrol.app.plots.FIGURES`), balanced by their drawing times: on the
#: paper's run fig2 0.8 s, fig3 0.6 s, fig4 0.7 s, fig5 0.4 s, fig6 1.0 s (one core of the 2-core machine).
SHARES: tuple[tuple[str, ...], ...] = (("fig2", "fig3", "fig5"), ("fig4", "fig6"))
TIMEOUT_S = 300.0  # [s] for the workers to answer once the run is done
NICENESS = 10  # the workers' scheduling priority below this process's (os.nice)
#: Logs longer than this [steps] are drawn here: the job (log and matrices, ~600 B a step on 3 joints) would
#: be pickled once per worker, where drawing here shares the arrays.
MAX_SENT_STEPS = 200_000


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
    """A worker: import matplotlib, wait for the job (None: nothing to draw), draw ``share``, send the paths
    (None if drawing failed: this process draws them again and reports the error itself)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the workers
    os.nice(NICENESS)  # the loop first: the import and the drawing take the cores it leaves
    try:
        from . import plots  # noqa: F401  (the import is the work done while the loop runs)

        job = conn.recv()
        answer = [str(p) for p in job.draw(share)] if job is not None else None
    except Exception:
        answer = None
    try:
        conn.send(answer)
        conn.close()
    except Exception:  # the parent is gone or stopped listening
        pass


class FigureWorkers:
    """One forked process per share of :data:`SHARES` (none where :func:`can_fork` says no). A context manager:
    leaving it ends the workers still running."""

    def __init__(self, shares: Sequence[tuple[str, ...]] = SHARES) -> None:
        self._workers: list[tuple[Any, Any]] = []
        if not can_fork():
            return
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        try:
            for share in shares:
                mine, theirs = ctx.Pipe()
                proc = ctx.Process(target=_serve, args=(theirs, share), daemon=True)
                self._workers.append((proc, mine))
                proc.start()
                theirs.close()
        except OSError:  # no process or pipe to be had: none at all, the figures are drawn here
            self.close()

    def start(self, job: FigureJob) -> bool:
        """Send ``job`` to every worker; False (and no worker left) if there are none, the log is longer than
        :data:`MAX_SENT_STEPS` or one cannot be reached: draw the figures here."""
        if not self._workers or len(job.log.get("t", ())) > MAX_SENT_STEPS:
            self.close()
            return False
        try:
            for _, conn in self._workers:
                conn.send(job)
        except Exception:
            self.close()
            return False
        return True

    def collect(self) -> list[Path] | None:
        """The paths the workers drew, in :data:`SHARES` order; None, with every worker ended, when one failed or
        did not answer in :data:`TIMEOUT_S`."""
        drawn: list[Path] = []
        for _, conn in self._workers:
            try:
                paths = conn.recv() if conn.poll(TIMEOUT_S) else None
            except Exception:  # an end of file: the worker died
                paths = None
            if paths is None:
                self.close()  # before this process draws the same files
                return None
            drawn += [Path(p) for p in paths]
        self.close()
        return drawn

    def close(self) -> None:
        """End the workers (they have answered, or their work is no longer wanted: nothing of theirs to keep)."""
        for proc, conn in self._workers:
            if proc.pid is not None:
                if proc.is_alive():
                    proc.kill()
                proc.join()
            conn.close()
        self._workers = []

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
