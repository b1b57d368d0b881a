"""A process that draws the figures beside the run (:class:`FigureWorkers`).

Forked when the ``simulate`` command starts (after NumPy, which both need, before this process imports
Pinocchio and builds the run), it imports matplotlib and parses the figures' mathtext labels
(:func:`rbfcontrol.app.plots.prime`: mathtext's grammar once for the two processes that draw) while this process
plans and runs the loop, until the job comes.
It draws nothing before: a warm-up figure (a log axis, the 3-D toolkit) cost 0.3 s more of CPU and saved the
figures nothing, and the worker's import takes about as long as this process's path to the job. The job is
sent as soon as the loop's log is complete (before the held-out errors and the metrics); the worker then forks
one child per further share of :data:`SHARES`, which shares matplotlib and the job with it (imported and
received once), and each draws its share while this process finishes the run and writes the viewer page. Where
helpers may not be forked (:func:`rbfcontrol.sim.overlap.can_fork`), for a log too long to send through a pipe
cheaply, or when a worker fails or is not done in time, the worker is ended and
:func:`rbfcontrol.app.run.write_outputs` draws the figures itself.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import shutil
import signal
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..sim.overlap import can_fork

if TYPE_CHECKING:  # (the simulate command imports NumPy before it forks the worker, which inherits it)
    import numpy as np

#: The figures of each drawing process (:data:`rbfcontrol.app.plots.FIGURES`), balanced by their drawing times: on
#: the paper's run figs. 3, 4 and 5 1.1 s, figs. 2 and 6 1.1-1.2 s (CPU, one core of the 2-core machine, in a
#: process that has drawn nothing before).
SHARES: tuple[tuple[str, ...], ...] = (("fig3", "fig4", "fig5"), ("fig2", "fig6"))
TIMEOUT_S = 300.0  # [s] for the worker to answer once the job is sent
#: Logs longer than this [steps] are drawn here: the job (log and matrices, ~600 B a step on 3 joints) would
#: be pickled through the pipe, where drawing here shares the arrays.
MAX_SENT_STEPS = 200_000
JOB_FILE = "job.pickle"  # in the scratch folder
PR_SET_PDEATHSIG = 1  # prctl(2)'s option: the signal a process gets when its parent ends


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


def _serve(conn: Any, shares: tuple[tuple[str, ...], ...]) -> None:
    """The worker: import matplotlib and parse the labels until the job's file comes, draw it
    (:func:`_draw_shares`), send the paths (None if drawing failed: this process draws them again and reports the
    error itself). It runs at this process's priority: the drawing is the command's longest path."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it ends the worker
    _die_with_parent()
    try:
        from . import plots  # the import is the work done while the run goes on

        plots.prime(stop=conn.poll)  # until the job comes (the rest are parsed where they are drawn)
        with open(conn.recv(), "rb") as job_in:
            job = pickle.load(job_in)
        answer = _draw_shares(job, shares)
    except Exception:
        answer = None
    try:
        conn.send(answer)
        conn.close()
    except Exception:  # the parent is gone or stopped listening
        pass


def _draw_shares(job: FigureJob, shares: Sequence[tuple[str, ...]]) -> list[str] | None:
    """Draw ``shares[0]`` here and each further share in a child forked now (it has matplotlib and the job
    already); the paths of all, or None if a child failed."""
    children = []
    for share in shares[1:]:
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: draw, send the paths, leave without the parent's clean-up
            status = 1
            try:
                _die_with_parent()  # the worker ended (timeout, Ctrl-C): this one too, before it writes a file
                os.close(read)
                with os.fdopen(write, "wb") as out:
                    pickle.dump([str(p) for p in job.draw(share)], out)
                status = 0
            finally:
                os._exit(status)
        os.close(write)
        children.append((pid, read))
    drawn: list[str] | None = [str(p) for p in job.draw(shares[0])] if shares else []
    for pid, read in children:
        with os.fdopen(read, "rb") as answer:
            data = answer.read()
        _, status = os.waitpid(pid, 0)
        if drawn is not None:
            drawn = drawn + pickle.loads(data) if status == 0 and data else None
    return drawn


def _die_with_parent() -> None:
    """Ask Linux (the only system :func:`can_fork` allows) to kill this process when its parent ends, however it
    ends: a drawing process outliving the command would write figures behind its back."""
    import ctypes

    parent = os.getppid()
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent ended before the request: end now
        os._exit(1)


class FigureWorkers:
    """The drawing worker (none where :func:`can_fork` says no). A context manager: leaving it ends the worker
    if it is still running."""

    def __init__(self, shares: Sequence[tuple[str, ...]] = SHARES) -> None:
        self._worker: tuple[Any, Any] | None = None
        self.started = False  #: the job was sent (:meth:`start`)
        #: (the folder the worker draws into, the job's own): a scratch folder of the system's, moved into the job's
        #: folder by :meth:`collect`; the job may be sent before the output folder has been cleared of the run
        #: it replaces (``Claim.clear_previous``), which would delete figures drawn there meanwhile.
        self._folders: tuple[Path, Path] | None = None
        if not can_fork():
            return
        import multiprocessing

        ctx = multiprocessing.get_context("fork")
        try:
            mine, theirs = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(theirs, tuple(shares)), daemon=True)
            self._worker = (proc, mine)
            proc.start()
            theirs.close()
        except OSError:  # no process or pipe to be had: the figures are drawn here
            self.close()

    def start(self, job: FigureJob) -> bool:
        """Send ``job`` to the worker (once: a second call only says whether it went); False (and the worker
        ended) if there is none, the log is longer than :data:`MAX_SENT_STEPS` or it cannot be reached: draw the
        figures here."""
        if self.started:
            return self._worker is not None
        self.started = True
        if self._worker is None or len(job.log.get("t", ())) > MAX_SENT_STEPS:
            self.close()
            return False
        try:  # the job through a file, its name through the pipe: the pipe's buffer would hold this process
            scratch = Path(tempfile.mkdtemp(prefix="rbfcontrol-figures-"))  # until the worker reads the job
            self._folders = (scratch, job.out_dir)
            with open(scratch / JOB_FILE, "wb") as out:
                pickle.dump(dataclasses.replace(job, out_dir=scratch), out, protocol=pickle.HIGHEST_PROTOCOL)
            self._worker[1].send(str(scratch / JOB_FILE))
        except Exception:
            self.close()
            return False
        return True

    def collect(self) -> list[Path] | None:
        """The paths the worker and its children drew, in :data:`SHARES` order; None, with the worker ended, when
        it failed or did not answer in :data:`TIMEOUT_S`."""
        if self._worker is None:
            return None
        conn = self._worker[1]
        try:
            paths = conn.recv() if conn.poll(TIMEOUT_S) else None
        except Exception:  # an end of file: the worker died
            paths = None
        drawn = None
        if paths is not None and self._folders is not None:
            try:
                target = self._folders[1]
                target.mkdir(parents=True, exist_ok=True)
                drawn = [Path(shutil.move(p, target / Path(p).name)) for p in paths]
            except OSError:  # this process draws them, and says why it cannot write them if it cannot
                drawn = None
        self.close()  # before this process draws the same files, if it must
        return drawn

    def close(self) -> None:
        """End the worker (it has answered, or its work is no longer wanted: nothing of its to keep). Its
        children end with it: they write to its pipes, and each is waited for by it."""
        if self._worker is not None:
            proc, conn = self._worker
            if proc.pid is not None:
                if proc.is_alive():
                    proc.kill()
                proc.join()
            conn.close()
        self._worker = None
        if self._folders is not None:
            shutil.rmtree(self._folders[0], ignore_errors=True)
            self._folders = None

    def __enter__(self) -> FigureWorkers:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
