"""The ``rbfcontrol`` command line (the README's "Use" section; the output files in ``docs/outputs.md``).

Every error a user can cause prints one line on stderr, ``rbfcontrol: error: ...``, and exits with
status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import shutil
import sys
import textwrap
import warnings
from collections.abc import Sequence
from pathlib import Path

from ..errors import InputError, RbfControlError

EXIT_USAGE = 2


def _cmd_urdf(args: argparse.Namespace) -> int:
    from ..model.dh import DHTable
    from ..model.urdf import dh_to_urdf, write_preset_urdfs

    if args.check and args.all_presets is None:
        raise RbfControlError("--check goes with --all-presets DIR")
    if args.all_presets is not None:
        folder = Path(args.all_presets)
        if args.check and not folder.is_dir():
            print(f"missing: {folder} is not a folder (generate it: rbfcontrol urdf --all-presets {folder})",
                  file=sys.stderr)
            return 1
        try:
            changed = write_preset_urdfs(folder, check=args.check)
        except OSError as err:
            raise InputError(f"cannot write ({err.strerror})", source=args.all_presets) from err
        if args.check:
            missing = [name for name in changed if not (folder / name).exists()]
            stale = [name for name in changed if name not in missing]
            for label, names in (("missing", missing), ("out of date", stale)):
                if names:
                    print(f"{label} in {folder}: {', '.join(names)}", file=sys.stderr)
            if changed:
                print(f"(regenerate: rbfcontrol urdf --all-presets {folder})", file=sys.stderr)
                return 1
            print(f"all preset URDFs in {args.all_presets} are up to date")
            return 0
        print(f"wrote {len(changed)} changed URDF(s) to {args.all_presets}" +
              (f": {', '.join(changed)}" if changed else ""))
        return 0
    if (args.table is None) == (args.preset is None):
        raise RbfControlError("give a DH table file or --preset NAME (one of them)")
    table = DHTable.from_preset(args.preset) if args.preset else DHTable.from_toml(args.table)
    text = dh_to_urdf(table)
    if args.output:
        try:
            Path(args.output).write_text(text)
        except OSError as err:
            raise InputError(f"cannot write ({err.strerror})", source=args.output) from err
        print(f"wrote {args.output} ({table.n} joints, {table.convention} DH)")
    else:
        sys.stdout.write(text)
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    workers = None
    if not args.no_figures:  # the figures' worker first: it imports matplotlib while this process imports Pinocchio
        import numpy  # noqa: F401  (both need it: imported once, before the fork, 0.2 s of the worker's path)

        from .figure_workers import FigureWorkers

        workers = FigureWorkers()
    with workers if workers is not None else contextlib.nullcontext():
        from .run import run_and_write

        return run_and_write(scenario=args.scenario, controller=args.controller, duration_s=args.duration,
                             out=args.out, figures=not args.no_figures, viewer=not args.no_viewer,
                             quiet=args.quiet, live=args.live, capacity=args.capacity, force=args.force,
                             live_options={"speed": args.speed, "once": args.once}, workers=workers)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from .sweep_run import sweep_command

    return sweep_command(args.spec, out=args.out, resume=args.resume, keep_logs=args.keep_logs,
                         scheduler=args.scheduler, dask_local=args.dask_local, workers=args.workers, quiet=args.quiet,
                         batch=args.batch, threads=args.threads, figure=not args.no_figures)


def _cmd_view(args: argparse.Namespace) -> int:
    try:
        from ..viewer import view_command
    except ImportError as err:
        raise RbfControlError(f"the viewer is unavailable ({err}); install meshcat") from err

    return view_command(args.dir, port=args.port, once=args.once, speed=args.speed)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from ..scenario.extends import scenario_names, scenario_summary
    from ..scenario.schema import SCHEMA

    if args.markdown and not args.keys:
        raise RbfControlError("--markdown goes with --keys")
    if args.keys and args.markdown:
        from ..scenario.reference import scenario_file_markdown

        sys.stdout.write(scenario_file_markdown())
        return 0
    if args.keys:
        for table, keys in SCHEMA.items():
            print(f"[{table}]")
            for key, text in keys.items():
                print(f"  {key:<14s} {text}")
        return 0
    width = max(shutil.get_terminal_size((100, 24)).columns, 60)
    for name in scenario_names():
        print(textwrap.fill(scenario_summary(name), width=width, initial_indent=f"{name:<24s} ",
                            subsequent_indent=" " * 25, break_on_hyphens=False))
    return 0


def _cmd_fit_task(args: argparse.Namespace) -> int:
    from ..scenario.fit_task import fit_task, write_fit

    fit = fit_task(args.scenario)
    write_fit(fit, args.scenario, Path(args.out))
    for line in fit.summary():
        print(line)
    print(f"wrote {args.out} (run it: rbfcontrol simulate --scenario {args.out})")
    return 0


def _speed(text: str) -> float:
    """``--speed FACTOR``: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"must be a number > 0, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rbfcontrol",
        description="Adaptive RBF neural-network impedance control of robot arms (Pinocchio dynamics).")
    sub = parser.add_subparsers(dest="command", required=True)

    urdf = sub.add_parser("urdf", help="DH table (TOML) to URDF")
    urdf.add_argument("table", nargs="?", help="DH table file (TOML, format in docs/dh-file.md)")
    urdf.add_argument("--preset", help="a built-in arm instead of a file (e.g. paper-3r, ur5, panda)")
    urdf.add_argument("-o", "--output", help="write the URDF here (default: standard output)")
    urdf.add_argument("--all-presets", metavar="DIR", help="write DIR/<preset>.urdf for every preset")
    urdf.add_argument("--check", action="store_true",
                      help="with --all-presets: write nothing, exit 1 if a file is out of date")
    urdf.set_defaults(func=_cmd_urdf)

    sim = sub.add_parser("simulate", help="run one closed loop and write its results")
    sim.add_argument("--scenario", default="paper",
                     help="built-in scenario name (paper, paper-tuned, ...) or a scenario TOML file "
                          "(default: paper)")
    sim.add_argument("--controller", help="override the scenario's controller: rbf, pd, exact, nominal, parametric "
                                          "or python (the scenario's controller.class)")
    sim.add_argument("--duration", type=float, metavar="S", help="override the run length [s]")
    sim.add_argument("--out", metavar="DIR",
                     help="output folder (default: results/<scenario>/, or results/<scenario>-<controller>/ "
                          "when --controller names another than the scenario's own)")
    sim.add_argument("--no-figures", action="store_true", help="do not draw the figures")
    sim.add_argument("--no-viewer", action="store_true", help="do not write viewer.html")
    sim.add_argument("--quiet", action="store_true", help="no progress bar, no metrics table")
    sim.add_argument("--force", action="store_true",
                     help="write into a folder holding another run's outputs, replacing that run's files (only those)")
    sim.add_argument("--live", action="store_true",
                     help="show the run as it goes in meshcat's live viewer (127.0.0.1 only), at real time; the "
                          "viewer stays up after the run until Ctrl-C")
    sim.add_argument("--speed", type=_speed, default=1.0, metavar="FACTOR",
                     help="with --live: simulated seconds per second of wall time (default 1: real time)")
    sim.add_argument("--once", action="store_true", help="with --live: close the viewer when the run ends")
    sim.add_argument("--capacity", action="store_true",
                     help="rbf: also the networks' offline capacity and the least-squares ceiling of the run's own "
                          "data on the held-out states (capacity_rel_err_*, ceiling_rel_err_* in metrics.json)")
    sim.set_defaults(func=_cmd_simulate)

    sweep = sub.add_parser("sweep", help="many runs of one scenario: a grid, a random sample or a gain search")
    sweep.add_argument("spec", help="sweep spec (TOML: scenario, controller, duration; [grid], [random] or [search])")
    sweep.add_argument("--out", metavar="DIR", help="output folder (default: results/sweep-<spec name>/)")
    sweep.add_argument("--resume", action="store_true", help="continue the sweep in --out: run only the missing runs")
    sweep.add_argument("--keep-logs", action="store_true", help="also write each run's log.npz and metrics.json")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on this Dask cluster (e.g. tcp://HOST:8786)")
    where.add_argument("--dask-local", type=int, metavar="N",
                       help="run on a local Dask cluster of N workers (on 127.0.0.1)")
    sweep.add_argument("--workers", type=int, metavar="N",
                       help="local worker processes (default: one per core; 0: in this process)")
    sweep.add_argument("--batch", type=int, metavar="B",
                       help="runs of one arm, reference, period and duration stepped together, at most B per "
                            "worker call (default: 64; 1: every run alone; the same rows either way)")
    sweep.add_argument("--threads", type=int, metavar="N",
                       help="threads a worker's batch steps its runs on (default: the cores divided among the local "
                            "workers; the same rows either way)")
    sweep.add_argument("--no-figures", action="store_true", help="do not draw the sweep's figure")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar, no summary")
    sweep.set_defaults(func=_cmd_sweep)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios (or, with --keys, the scenario file's keys)")
    scen.add_argument("--keys", action="store_true", help="print every scenario key with its unit")
    scen.add_argument("--markdown", action="store_true",
                      help="with --keys: as docs/scenario-file.md (the reference generated from the keys)")
    scen.set_defaults(func=_cmd_scenarios)

    fit = sub.add_parser("fit-task", help="propose a task that fits the scenario's arm: its reference moved and "
                                          "scaled into the workspace, the wall with it, a start; written as a file")
    fit.add_argument("scenario", help="built-in scenario name or a scenario TOML file (its arm and its task)")
    fit.add_argument("--out", required=True, metavar="FILE.toml", help="write the fitted scenario here")
    fit.set_defaults(func=_cmd_fit_task)

    view = sub.add_parser("view", help="replay a recorded run in meshcat's live viewer (127.0.0.1 only)")
    view.add_argument("dir", nargs="?", default=str(Path("results") / "paper"),
                      help="a results folder written by `simulate` (default: results/paper)")
    view.add_argument("--port", type=int, default=0, help="port of the web server (default: a free one)")
    view.add_argument("--once", action="store_true", help="play the run once, then stop the server and exit")
    view.add_argument("--speed", type=_speed, default=1.0, metavar="FACTOR",
                      help="simulated seconds per second of wall time (default 1: real time)")
    view.set_defaults(func=_cmd_view)

    return parser


def _show_warning(message: Warning | str, *_args: object, **_kwargs: object) -> None:
    print(f"rbfcontrol: warning: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():  # restores the filters and showwarning on exit
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            return int(args.func(args))
    except RbfControlError as err:
        print(f"rbfcontrol: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("rbfcontrol: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `rbfcontrol scenarios | head`: the reader left, nothing is wrong
        sys.stdout = open(os.devnull, "w")  # keeps the interpreter's final flush quiet
        return 0


def command() -> int:
    """The ``rbfcontrol`` program (pyproject's script): :func:`main` on ``sys.argv``, then every object frozen out
    of the garbage collector (``gc.freeze``). The interpreter's exit collects its garbage again and again while it
    tears the modules down: 0.13-0.15 s of a ``simulate`` command's 3 s, for memory the process gives back as it
    exits (measured with perf: ~60 % of the exit in the collector). Only the program: a caller of :func:`main` in
    its own process keeps its collector."""
    code = main()
    import gc

    gc.freeze()
    return code


if __name__ == "__main__":
    sys.exit(command())
