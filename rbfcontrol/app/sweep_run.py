"""``rbfcontrol sweep SPEC.toml``: a sweep spec → its runs on local worker processes or a Dask cluster → the
results folder (``results.parquet``, ``results.csv``, ``summary.md``, ``summary.png``, the journal).

The face of :mod:`rbfcontrol.sweep`: it picks the engine from the flags, gives the runs a writer for
``--keep-logs`` (the same ``log.npz`` and ``metrics.json`` as ``rbfcontrol simulate``) and prints the outcome.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ..errors import InputError
from ..scenario.overrides import key_unit
from ..scenario.simulation import Result
from ..sim.batch import default_threads
from ..sweep.columns import metric_unit
from ..sweep.engines import Engine, InlineEngine, LocalEngine
from ..sweep.groups import MAX_BATCH
from ..sweep.journal import Journal
from ..sweep.run import SweepOutcome, run_sweep
from ..sweep.runner import Writer
from ..sweep.spec import load_spec
from ..sweep.summary import ranked
from .outputs import write_log, write_metrics
from .run import DEFAULT_RESULTS, _check_out_dir

EXIT_INTERRUPTED = 130


def write_run_files(result: Result, out: Path) -> None:
    """A run's ``log.npz`` and ``metrics.json`` (``--keep-logs``); runs in the worker processes."""
    write_log(result, out)
    write_metrics(result, out)


def engine_factory(*, scheduler: str | None, dask_local: int | None, workers: int | None
                   ) -> Callable[[Writer | None], Engine]:
    """The engine the flags name, as a function of the writer (started once the folder is checked)."""
    if workers is not None and (scheduler is not None or dask_local is not None):
        raise InputError("goes with the local engine, not with --scheduler or --dask-local", source="--workers")
    if workers is not None and workers < 0:
        raise InputError(f"must be >= 0 (0: in this process), got {workers}", source="--workers")
    if dask_local is not None and dask_local < 1:
        raise InputError(f"must be >= 1 worker, got {dask_local}", source="--dask-local")

    def make(writer: Writer | None) -> Engine:
        if scheduler is not None or dask_local is not None:
            from ..sweep.dask_engine import DaskEngine

            return DaskEngine(scheduler=scheduler, local_workers=dask_local, writer=writer)
        if workers == 0:
            return InlineEngine(writer)
        return LocalEngine(workers, writer)

    return make


def sweep_command(spec_path: str, *, out: str | None = None, resume: bool = False, keep_logs: bool = False,
                  scheduler: str | None = None, dask_local: int | None = None, workers: int | None = None,
                  quiet: bool = False, batch: int | None = None, threads: int | None = None, figure: bool = True
                  ) -> int:
    """The ``sweep`` command: returns the exit status (raises RbfControlError on bad input)."""
    batch = MAX_BATCH if batch is None else batch
    if batch < 1:
        raise InputError(f"must be >= 1 (1: every run alone), got {batch}", source="--batch")
    if threads is not None and threads < 1:
        raise InputError(f"must be >= 1, got {threads}", source="--threads")
    spec = load_spec(spec_path)
    out_dir = Path(out) if out else DEFAULT_RESULTS / f"sweep-{spec.path.stem}"
    _check_out_dir(out_dir)
    make_engine = engine_factory(scheduler=scheduler, dask_local=dask_local, workers=workers)
    if threads is None:  # the cores shared among the local workers (one each by default: no oversubscription)
        local = workers if workers is not None else (dask_local if dask_local is not None else default_threads())
        threads = max(1, default_threads() // max(1, local)) if scheduler is None else 1
    try:
        outcome = run_sweep(spec, out_dir, resume=resume, make_engine=make_engine,
                            writer=write_run_files if keep_logs else None,
                            progress=not quiet and sys.stderr.isatty(), max_batch=batch, threads=threads,
                            figure=figure)
    except KeyboardInterrupt:
        kept = len({row.run_id for row in Journal(out_dir).rows()}) if out_dir.exists() else 0
        print(f"rbfcontrol: interrupted: {kept} of {spec.count} runs are in {out_dir}/; the same command with "
              "--resume runs the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    if not quiet:
        print(format_outcome(outcome, spec.minimize, spec.keys))
    return 0


def format_outcome(outcome: SweepOutcome, metric: str, keys: Sequence[str]) -> str:
    """Counts, the best run with its parameters, and the files written."""
    rows = outcome.rows
    statuses: dict[str, int] = {}
    for row in rows:
        statuses[row.status] = statuses.get(row.status, 0) + 1
    counts = ", ".join(f"{n} {status}" for status, n in statuses.items())
    lines = [f"{len(rows)} runs ({counts}); {outcome.ran} run now"
             + (" (resumed: the others were already done)" if outcome.resumed else "")]
    best = ranked(rows, metric)
    if best:
        top = best[0]
        lines.append(f"best by {metric}: run {top.run_id}, {metric} = {top.metrics[metric]:.4g} {metric_unit(metric)}")
        for key in keys:
            value = top.params.get(key)
            unit = key_unit(key)
            lines.append(f"  {key} = {value:.6g}" if isinstance(value, float) else f"  {key} = {value}")
            lines[-1] += f" {unit}" if unit and unit != "-" else ""
    else:
        lines.append(f"no run completed with a value of {metric}")
    lines.append(f"wrote {len(outcome.paths)} files to {outcome.out}/:")
    lines += [f"  {path}" for path in outcome.paths]
    return "\n".join(lines)
