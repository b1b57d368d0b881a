"""``run_sweep``: a validated spec's runs on an engine, into an output folder.

1. the folder is checked (:mod:`.outdir`: another sweep's results are never mixed in) and the journal of a
   resumed sweep read: its runs are not run again;
2. the engine starts (local worker processes, Dask), and the remaining runs go to it in groups
   (:func:`.groups.plan_groups`): the runs that can share a batch, stepped together by the batch simulator;
   a search asks Optuna for each trial instead (:mod:`.search`), and runs each alone;
3. each finished run's row is appended to the journal at once, and the progress bar moves;
4. at the end, or when interrupted, ``results.parquet``, ``results.csv``, ``summary.md`` and ``summary.png``
   are rebuilt from the journal.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..errors import InputError
from .driver import drive
from .engines import Engine, LocalEngine
from .figure import write_figure
from .groups import MAX_BATCH, RunGroup, plan_groups
from .journal import Journal, Row
from .outdir import prepare_out
from .points import run_key, sweep_points
from .progress import Progress, failed
from .runner import RunTask, Writer
from .search import run_search
from .spec import SweepSpec
from .summary import ranked, write_summary
from .tables import latest, write_tables

RUNS_DIR = "runs"  # per-run log.npz and metrics.json, with --keep-logs
#: Runs planned into groups at a time (:func:`.groups.plan_groups`): bounds the scenarios held in memory.
PLAN_CHUNK = 512


@dataclass
class SweepOutcome:
    """What a sweep left in ``out``: one row per run of the spec (``rows``), how many ran in this session,
    whether it continued an earlier one, the files written and the best run by the spec's metric."""

    out: Path
    rows: list[Row]
    ran: int
    resumed: bool
    paths: list[Path] = field(default_factory=list)
    best: Row | None = None


def local_engine(writer: Writer | None) -> Engine:
    """The default engine: one local worker process per core."""
    return LocalEngine(None, writer)


def run_sweep(spec: SweepSpec, out: str | Path, *, resume: bool = False,
              make_engine: Callable[[Writer | None], Engine] = local_engine, writer: Writer | None = None,
              progress: bool = False, max_batch: int = MAX_BATCH, threads: int = 1, figure: bool = True
              ) -> SweepOutcome:
    """Run the sweep (module docstring).

    Args:
        spec: a validated spec (:func:`rbfcontrol.sweep.spec.load_spec`).
        out: the output folder.
        resume: continue the sweep whose results are in ``out`` (else such a folder is refused).
        make_engine: builds the engine, given ``writer``; started after the folder is checked.
        writer: writes each run's ``log.npz`` and ``metrics.json`` into ``out/runs/<id>/`` (``--keep-logs``).
        progress: show the progress bar on stderr.
        max_batch: runs stepped together in one batch at most (1: every run alone); the same rows either way.
        threads: the threads each worker's batch steps its runs on.
        figure: draw the sweep's figure (``--no-figures``: not).

    Raises:
        InputError: ``out`` holds another sweep's results, or this one's without ``resume``.
        KeyboardInterrupt: after the workers are stopped and the tables rebuilt from the finished rows.
    """
    out = Path(out)
    resumed = prepare_out(out, spec, resume=resume)
    journal = Journal(out)
    done = in_plan(spec, journal.rows()) if resumed else []
    bar = Progress(spec.count, done=len(done), failed_before=sum(map(failed, done)), enabled=progress)
    ran = 0

    def on_rows(rows: list[Row]) -> None:
        nonlocal ran
        for row in rows:
            journal.append(row)
            bar.update(row)
            ran += 1

    def log_dir(run_id: int) -> str | None:
        return str(out / RUNS_DIR / f"{run_id:05d}") if writer is not None else None

    engine: Engine | None = None
    interrupted = False
    try:
        engine = make_engine(writer)
        if spec.kind == "search":
            run_search(spec, out, engine, done, on_rows, log_dir=log_dir, on_tick=bar.refresh)
        else:
            groups = _groups(spec, done, on_rows, log_dir, max_batch=max_batch, workers=engine.slots,
                             threads=threads)
            drive(engine, lambda: next(groups, None), on_rows, on_tick=bar.refresh)
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if engine is not None:  # else nothing ran: the folder stays as it was
            engine.close(cancel=interrupted)
            rows = in_plan(spec, journal.rows())
            paths = finish(spec, rows, out, figure=figure)
    best = ranked(rows, spec.minimize)
    return SweepOutcome(out=out, rows=latest(rows), ran=ran, resumed=resumed, paths=paths,
                        best=best[0] if best else None)


def _groups(spec: SweepSpec, done: list[Row], on_rows: Callable[[list[Row]], None],
            log_dir: Callable[[int], str | None], *, max_batch: int, workers: int, threads: int = 1
            ) -> Iterator[RunGroup]:
    """The groups of the runs still to do, planned :data:`PLAN_CHUNK` runs at a time as the engine asks
    (a large grid's scenarios are not all held at once), each chunk's batches spread over ``workers``. A point
    whose scenario the schema refuses is a ``refused`` row when its turn comes."""
    finished = {run_key(row.params) for row in done}
    chunk: list[RunTask] = []
    for run_id, params in enumerate(sweep_points(spec)):
        if run_key(params) in finished:
            continue
        try:
            scenario = spec.run_scenario(params, label=f"run {run_id}")
        except InputError as err:
            on_rows([Row(run_id=run_id, params=params, status="refused", error=str(err))])
            continue
        chunk.append(RunTask(run_id, params, scenario, log_dir(run_id)))
        if len(chunk) == PLAN_CHUNK:
            yield from plan_groups(chunk, max_batch=max_batch, workers=workers, threads=threads)
            chunk = []
    yield from plan_groups(chunk, max_batch=max_batch, workers=workers, threads=threads)


def in_plan(spec: SweepSpec, rows: list[Row]) -> list[Row]:
    """The journal's rows that belong to the spec's runs, numbered by the spec's points (a grid resumed with
    more values keeps its rows, under their new numbers). A search's rows are its trials."""
    if spec.kind == "search":
        return latest(rows)
    index = {run_key(p): i for i, p in enumerate(sweep_points(spec))}
    mine = {index[run_key(r.params)]: r for r in rows if run_key(r.params) in index}
    return [replace(mine[i], run_id=i) for i in sorted(mine)]


def finish(spec: SweepSpec, rows: list[Row], out: Path, *, figure: bool = True) -> list[Path]:
    """Rebuild the tables, the summary and (``figure``) the figure from the rows."""
    paths = write_tables(rows, spec.keys, out)
    paths.append(write_summary(spec, rows, out))
    drawn = write_figure(spec, rows, out) if figure else None
    return paths + ([drawn] if drawn is not None else [])
