"""``rbfcontrol simulate``: scenario → closed loop → results folder (log, metrics, figures, viewer).

The application layer: the only module that wires the simulator to files, figures, the progress bar
and the viewer. A run that stops early still writes everything it has, then reports where it stopped.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..control.environment import Wall
from ..control.impedance import quasi_static_force
from ..errors import InputError, SimulationError
from ..scenario.build import make_robot
from ..scenario.scenario import Scenario
from ..scenario.simulation import Result, simulate
from .outputs import write_log, write_metrics

DEFAULT_RESULTS = Path("results")
FIGURE_TIMEOUT_S = 300.0  # [s] for the forked process drawing the figures


def _progress_bar(total_s: float, quiet: bool) -> tuple[Any, Callable[[int, int], None] | None]:
    if quiet:
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=round(total_s, 3), unit="sim s", desc="simulating", file=sys.stderr, leave=False,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}<{remaining}]")

    def update(done: int, steps: int) -> None:
        bar.n = round(total_s * done / max(steps, 1), 3)
        bar.refresh()

    return bar, update


def write_outputs(result: Result, out: Path, *, figures: bool = True, viewer: bool = True) -> list[Path]:
    """Write the run's files into ``out``; returns their paths. The log first: whatever happens after,
    the run is on disk. With both figures and the viewer page, the figures are drawn in a forked process
    while this one writes the page (two cores, half the wait); where fork is not available, or the child
    fails, they are drawn here."""
    paths = [write_log(result, out), write_metrics(result, out)]
    if result.model is not None:  # the learned model at the end of the run (an rbf controller)
        paths.append(result.model.save(out / "model.npz"))
    rows = len(result.log["t"])
    job = _start_figures(result, out) if figures and viewer and rows else None
    if viewer and rows:
        try:
            from ..viewer import record
        except ImportError as err:  # meshcat missing or broken: say so, the rest of the run is written
            print(f"rbfcontrol: warning: viewer.html not written: the viewer is unavailable ({err})",
                  file=sys.stderr)
        else:
            paths.append(record(result, out / "viewer.html"))
    if figures and rows:
        drawn = _finish_figures(job)
        paths += drawn if drawn is not None else _figures(result, out)
    return paths


def _figures(result: Result, out: Path) -> list[Path]:
    """Draw the paper's figures and the learned-vs-true one into ``out/figures``."""
    from . import plots  # matplotlib takes a second to import

    wall = result.scenario.wall
    peak = float(quasi_static_force(result.log["x_c"], result.scenario.impedance, wall).max()) \
        if wall is not None else None
    return plots.write_figures(result.log, result.matrices, dict(result.meta), out / "figures",
                               wall_position_m=_x_wall(wall), ideal_peak_n=peak)


def _start_figures(result: Result, out: Path) -> tuple[Any, Any] | None:
    """A forked process drawing the figures, and the pipe it answers on; None where fork is not available."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_figures_child, args=(result, out, sender), daemon=True)
    proc.start()
    sender.close()
    return proc, receiver


def _figures_child(result: Result, out: Path, sender: Any) -> None:
    sender.send([str(p) for p in _figures(result, out)])
    sender.close()


def _finish_figures(job: tuple[Any, Any] | None) -> list[Path] | None:
    """The paths the child drew, or None when there was no child or it failed (then they are drawn here)."""
    if job is None:
        return None
    proc, receiver = job
    try:
        drawn = receiver.recv() if receiver.poll(FIGURE_TIMEOUT_S) else None
    except (EOFError, OSError):
        drawn = None
    proc.join(timeout=FIGURE_TIMEOUT_S)
    if proc.is_alive():
        proc.kill()
    return [Path(p) for p in drawn] if drawn is not None and proc.exitcode == 0 else None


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
    lines = [f"{result.scenario.name} · controller {result.controller}"]
    for label, value, scale, unit in rows:
        text = "—" if value is None else f"{value * scale:.4g}"
        lines.append(f"  {label:<38s} {text:>10s} {unit}")
    if m.get("loop_seconds"):
        lines.append(f"  {'real-time factor of the loop':<38s} {m['sim_seconds'] / m['loop_seconds']:>10.1f} ×")
    return "\n".join(lines)


def run_and_write(*, scenario: str, controller: str | None, duration_s: float | None, out: str | None,
                  figures: bool, viewer: bool, quiet: bool, live: bool = False, capacity: bool = False) -> int:
    """The ``simulate`` command: returns the exit status (raises RbfControlError on bad input)."""
    sc = Scenario.load(scenario).with_overrides(controller=controller, duration_s=duration_s)
    out_dir = Path(out) if out else DEFAULT_RESULTS / sc.name
    _check_out_dir(out_dir)  # before the run, not after it: a bad --out must not cost the simulation
    bar, update = _progress_bar(sc.duration_s, quiet or not sys.stderr.isatty())
    live_viewer = None
    if live:
        from ..viewer import LiveViewer

        live_viewer = LiveViewer(make_robot(sc), sc)
        print(f"live viewer: {live_viewer.url}", file=sys.stderr)
    failure: SimulationError | None = None
    try:
        result = simulate(sc, progress=update, observer=live_viewer.update if live_viewer else None,
                          references=capacity)
    except SimulationError as err:
        if not isinstance(err.result, Result):
            raise
        result, failure = err.result, err
    finally:
        if bar is not None:
            bar.close()
        if live_viewer is not None:
            live_viewer.close()
    paths = write_outputs(result, out_dir, figures=figures, viewer=viewer)
    if failure is not None:
        raise SimulationError(f"{failure}; the log of the {failure.time_s:.3f} s simulated is in {out_dir}/",
                              time_s=failure.time_s, result=result)
    if not quiet:
        print(format_metrics(result))
        print(f"wrote {len(paths)} files to {out_dir}/:")
        for path in paths:
            note = "  (open in a browser: the run in 3-D, offline)" if path.suffix == ".html" else ""
            print(f"  {path}{note}")
    return 0
