"""``rbfcontrol simulate``: scenario → closed loop → results folder (log, metrics, figures, viewer).

The application layer: the only module that wires the simulator to files, figures, the progress bar
and the viewer. A run that stops early still writes everything it has, then reports where it stopped.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from ..control.environment import Wall
from ..control.impedance import quasi_static_force
from ..errors import InputError, SimulationError
from ..scenario.build import make_robot
from ..scenario.scenario import Scenario
from ..scenario.simulation import Result, simulate
from ..sim.engine.declaration import fallback_line
from ..sim.metrics import LAST_WINDOW_S
from .figure_workers import FigureJob, FigureWorkers
from .manifest import Claim, claim
from .outputs import write_log, write_metrics
from .run_folder import input_files, write_run_files

DEFAULT_RESULTS = Path("results")


def _progress_bar(total_s: float, quiet: bool) -> tuple[Any, Callable[[int, int], None] | None]:
    if quiet:
        return None, None
    from tqdm import tqdm

    tqdm.monitor_interval = 0  # no monitor thread: the run's first plan is made in a forked child (sim/overlap.py)
    bar = tqdm(total=round(total_s, 3), unit="sim s", desc="simulating", file=sys.stderr, leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}]")

    def update(done: int, steps: int) -> None:
        bar.n = round(total_s * done / max(steps, 1), 3)
        bar.refresh()

    return bar, update


def write_outputs(result: Result, out: Path, *, figures: bool = True, viewer: bool = True,
                  workers: FigureWorkers | None = None) -> list[Path]:
    """Write the run's files into ``out``; returns their paths. What it ran first (``scenario.toml``,
    ``robot.urdf``: :mod:`.run_folder`), then the log: whatever happens after, the run is on disk. The
    figures are drawn by forked processes (``workers``, started before the run so that they imported
    matplotlib meanwhile; started here if not given) while this one writes the viewer page; where fork is not
    available, or a worker fails, they are drawn here."""
    paths, run_files = write_run_files(result.scenario, result.robot, out)
    result.meta["run_files"] = run_files
    paths += [write_log(result, out), write_metrics(result, out)]
    if result.model is not None:  # the learned model at the end of the run (rbf networks, or parametric θ̂)
        paths.append(result.model.save(out / "model.npz"))
    rows = len(result.log["t"])
    job = figure_job(result.scenario, out, result.log, result.matrices, dict(result.meta, stopped=result.stopped)) \
        if figures and rows else None
    own = workers is None and job is not None
    if own:
        workers = FigureWorkers()
    try:  # (a job sent when the loop was done, by run_and_write, is the same one)
        drawing = job is not None and workers is not None and workers.start(job)
        if viewer and rows:
            try:
                from ..viewer import record
            except ImportError as err:  # meshcat missing or broken: say so, the rest of the run is written
                print(f"rbfcontrol: warning: viewer.html not written: the viewer is unavailable ({err})",
                      file=sys.stderr)
            else:
                paths.append(record(result, out / "viewer.html"))
        if job is not None:
            drawn = workers.collect() if drawing and workers is not None else None
            paths += sorted(drawn) if drawn is not None else job.draw()
    finally:
        if own and workers is not None:
            workers.close()
    return paths


def figure_job(sc: Scenario, out: Path, log: Mapping[str, Any], matrices: Mapping[str, Any],
               meta: Mapping[str, Any]) -> FigureJob:
    """What the paper's figures and the learned-vs-true one are drawn from, into ``out/figures``: a run's log,
    matrices and meta (with ``stopped``)."""
    wall = sc.wall
    peak = float(quasi_static_force(log["x_c"], sc.impedance, wall).max()) if wall is not None else None
    return FigureJob(log, matrices, meta, out / "figures", _x_wall(wall), peak)


def _send_figures(sc: Scenario, out_dir: Path, workers: FigureWorkers | None) -> Callable[..., None] | None:
    """``simulate``'s ``logged``: send the figures' job to the worker as soon as the loop is done."""
    if workers is None:
        return None

    def send(log: Mapping[str, Any], matrices: Mapping[str, Any], meta: Mapping[str, Any]) -> None:
        if len(log["t"]):
            workers.start(figure_job(sc, out_dir, log, matrices, meta))

    return send


def _check_out_dir(path: Path) -> None:
    """Refuse an output folder that could not be created or written, without creating it."""
    source = f"--out {path}"
    if path.exists() and not path.is_dir():
        raise InputError("exists and is not a folder", source=source)
    parent = path
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{parent} is not a folder", source=source)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"no permission to write in {parent}", source=source)


def _x_wall(wall: Wall | None) -> float | None:
    """The wall's x [m] when it faces ±x (Fig. 2's top view draws it as a line), else None."""
    if wall is None or abs(abs(wall.normal[0]) - 1.0) > 1e-9:
        return None
    return wall.position_m * wall.normal[0]


def format_metrics(result: Result) -> str:
    """The metrics as an aligned table with units."""
    m = result.metrics
    rows = [
        ("RMS impedance error |x_d - x|", m["rms_impedance_error_m"], 1e3, "mm"),
        ("max impedance error", m["max_impedance_error_m"], 1e3, "mm"),
        ("RMS impedance error, last 2 s", m["rms_impedance_error_last_2s_m"], 1e3, "mm"),
        ("RMS reference error |x_c - x|", m["rms_reference_error_m"], 1e3, "mm"),
        ("peak contact force", m["peak_force_N"], 1.0, "N"),
        ("final relative error of Ĝ_x", m["final_rel_err_Gx"], 100.0, "%"),
        ("held-out median error of D̂_x", m.get("heldout_rel_err_Dx"), 100.0, "%"),
        ("held-out median error of Ĝ_x", m.get("heldout_rel_err_Gx"), 100.0, "%"),
        ("held-out median error of Ĉ_x ẋ", m.get("heldout_rel_err_Cx_dx"), 100.0, "%"),
        ("mean relative error of Ĝ_x, last 2 s", m["mean_rel_err_Gx_last_2s"], 100.0, "%"),
        ("chattering (total variation of F_x)", m["chattering_N_per_s"], 1.0, "N/s"),
        ("simulated", m["sim_seconds"], 1.0, "s"),
        ("wall time (set-up, planning, loop)", m["wall_seconds"], 1.0, "s"),
        ("wall time of the loop", m.get("loop_seconds"), 1.0, "s"),
    ]
    rows.insert(5, ("RMS posture error (the null space)", m.get("rms_posture_error_rad"), 1.0, "rad"))
    if (m.get("sim_seconds") or 0.0) < LAST_WINDOW_S:  # a run shorter than the window has no "last 2 s"
        rows = [row for row in rows if "last 2 s" not in row[0]]
    lines = [f"{result.scenario.name} · controller {result.controller}"]
    for label, value, scale, unit in rows:  # a row that does not apply to this run (no networks, 3 joints) is left out
        if value is not None and math.isfinite(value):
            lines.append(f"  {label:<38s} {value * scale:>10.4g} {unit}")
    if m.get("loop_seconds"):
        lines.append(f"  {'real-time factor of the loop':<38s} {m['sim_seconds'] / m['loop_seconds']:>10.1f} ×")
    engine = getattr(result, "meta", {}).get("engine")
    if engine:  # the path the run took, and for the reference path the key that sent it there
        where = engine["path"] + (f" ({engine['key']})" if engine.get("key") else "")
        lines.append(f"  {'engine':<38s} {where:>10s}")
    return "\n".join(lines)


def default_out_dir(scenario: Scenario, controller: str | None) -> Path:
    """``results/<scenario>/`` for the scenario's own controller, ``results/<scenario>-<controller>/`` for
    another one."""
    own = controller is None or controller == scenario.controller
    return DEFAULT_RESULTS / (scenario.name if own else f"{scenario.name}-{controller}")


def run_and_write(*, scenario: str, controller: str | None, duration_s: float | None, out: str | None,
                  figures: bool, viewer: bool, quiet: bool, live: bool = False, capacity: bool = False,
                  force: bool = False, live_options: Mapping[str, Any] | None = None,
                  workers: FigureWorkers | None = None) -> int:
    """The ``simulate`` command: returns the exit status (raises RbfControlError on bad input).
    ``live_options``: ``speed`` (simulated seconds per second) and ``once`` (close the live viewer with
    the run instead of at Ctrl-C). ``workers``: the figures' worker, forked by the caller as early as it could
    (the command line's first step); else it is forked here, when the output folder is claimed."""
    loaded = Scenario.load(scenario)
    sc = loaded.with_overrides(controller=controller, duration_s=duration_s)
    out_dir = Path(out) if out else default_out_dir(loaded, controller)
    _check_out_dir(out_dir)  # before the run, not after it: a bad --out must not cost the simulation
    folder = claim(out_dir, sc.name, sc.controller, force=force, where=f"--out {out_dir}" if out else str(out_dir))
    live_options = dict(live_options or {})
    # the figures' worker is forked now if not before: it imports matplotlib while the loop runs
    with contextlib.nullcontext(workers) if workers is not None or not figures else FigureWorkers() as workers:
        return _run_and_write(sc, out_dir, folder, workers, figures=figures, viewer=viewer, quiet=quiet,
                              live=live, capacity=capacity, live_options=live_options)


def _run_and_write(sc: Scenario, out_dir: Path, folder: Claim, workers: FigureWorkers | None, *, figures: bool,
                   viewer: bool, quiet: bool, live: bool, capacity: bool, live_options: Mapping[str, Any]) -> int:
    """:func:`run_and_write` once the output folder is claimed and the figure workers started."""
    bar, update = _progress_bar(sc.duration_s, quiet or not sys.stderr.isatty())
    live_viewer = None
    if live:
        from ..viewer import LiveViewer

        live_viewer = LiveViewer(make_robot(sc), sc, speed=float(live_options.get("speed", 1.0)))
        print(f"live viewer: {live_viewer.url} (at {live_viewer.pacer.speed:g}× real time)", file=sys.stderr)
    failure: SimulationError | None = None
    try:
        result = simulate(sc, progress=update, observer=live_viewer.update if live_viewer else None,
                          references=capacity, logged=_send_figures(sc, out_dir, workers) if figures else None)
    except SimulationError as err:
        if not isinstance(err.result, Result):
            raise
        result, failure = err.result, err
    except BaseException:
        if live_viewer is not None:
            live_viewer.close()
        raise
    finally:  # (the live viewer stays up after a run, until Ctrl-C)
        if bar is not None:
            bar.close()
    engine = result.meta.get("engine")
    if engine is not None and not quiet and (line := fallback_line(engine)) is not None:
        print(line, file=sys.stderr)
    if not quiet:  # the tool frame it chose and the joints it locked (also in run.json and scenario.toml)
        for note in result.robot.arm_notes:
            print(f"rbfcontrol: {result.robot.name}: {note}", file=sys.stderr)
    try:
        folder.clear_previous(keep=input_files(sc))  # the replaced run's files, only those, just before the new
        folder.write_manifest([], complete=False, engine=engine, arm=result.meta.get("arm"))
        paths = write_outputs(result, out_dir, figures=figures, viewer=viewer, workers=workers)
        paths.append(folder.write_manifest(paths, engine=engine, arm=result.meta.get("arm")))
        if failure is not None:
            raise SimulationError(f"{failure}; the log of the {failure.time_s:.3f} s simulated is in {out_dir}/",
                                  time_s=failure.time_s, result=result)
        if not quiet:
            print(format_metrics(result))
            print(f"wrote {len(paths)} files to {out_dir}/:")
            for path in paths:
                note = "  (open in a browser: the run in 3-D, offline)" if path.suffix == ".html" else ""
                print(f"  {path}{note}")
        if live_viewer is not None and not live_options.get("once", False):
            live_viewer.wait_for_interrupt()
    finally:
        if live_viewer is not None:
            live_viewer.close()
    return 0
