"""The paper's Figs. 2-5 and what the paper could not show (learned vs true matrices), as PNG.

Every function takes the log arrays (``log.npz``, see :mod:`rbfcontrol.app.outputs`) so that figures can
be redrawn from a saved run. Matplotlib's non-interactive Agg backend is used: no display needed.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.font_manager import FontProperties
from matplotlib.mathtext import MathTextParser

from .png import write_png

AXES = ("x", "y", "z")
COLOURS = {"ref": "#7f7f7f", "imp": "#1f77b4", "act": "#d62728"}
DPI = 120
#: The labels written with mathtext (the paths of Figs. 2-4, Fig. 5's forces, Fig. 6's G_x), and their sizes [pt].
LABELS = {"x_c": "reference $x_c$", "x_d": "impedance $x_d$", "x": "actual $x$"}
FORCE_LABELS = tuple(f"$F_{{e,{axis}}}$" for axis in AXES)
G_LABELS = tuple(f"true $G_{{x,{axis}}}$" for axis in AXES)
G_HAT_LABELS = tuple(f"learned $\\hat G_{{x,{axis}}}$" for axis in AXES)
G_AXIS_LABEL = "$G_x$ [N]"
#: the mathtext labels at their sizes [pt], which :func:`prime` parses before the figures are drawn
MATH_TEXTS = ((8.0, (*LABELS.values(), *FORCE_LABELS)), (7.0, (*G_LABELS, *G_HAT_LABELS)), (10.0, (G_AXIS_LABEL,)))
#: one mathtext parser a process for every figure's renderer: each renderer makes its own, whose cache of the
#: parsed labels (5-15 ms a label) dies with the figure
_MATH = MathTextParser("path")
# A forked child starts with none of its parent's parsed labels: they hold the parent's fonts, which FreeType
# reads from the parent's open files at a file offset the two processes share ("failed to load glyph" where
# both draw). matplotlib clears its own font cache in a child for this reason (font_manager._get_font).
os.register_at_fork(after_in_child=MathTextParser._parse_cached.cache_clear)  # type: ignore[attr-defined]
FIG3_TITLE = "Fig. 3 · impedance trajectory vs actual"
FIG4_TITLE = "Fig. 4 · reference trajectory vs actual"
TITLE_CHARS = 100  # characters of a title line: the 9-inch figures' width at the title's 10 pt
TITLE_LINE_IN = 0.18  # [in] the height of one more title line, added to the top margin


def _layout(fig: plt.Figure, *, left_in: float = 0.85, right_in: float = 0.25, top_in: float = 0.55,
            bottom_in: float = 0.55, hspace_in: float = 0.35, wspace_in: float = 0.0) -> None:
    """Margins [in] fixed per figure instead of ``tight_layout``, which measures every text by drawing the figure
    once more (a third of each figure's time on the paper's run). ``top_in`` is the margin below the figure's
    title, whose lines add :data:`TITLE_LINE_IN` each; the margins hold the labels drawn here at their font
    sizes (``tests/test_user_messages.py`` checks that none leaves the figure or lies over another axes)."""
    width, height = fig.get_size_inches()
    title = fig.get_suptitle()
    if title:  # its lines (a stopped run's title has more) above the top margin
        top_in += TITLE_LINE_IN * (title.count("\n") + 1)
    grid = fig.axes[0].get_gridspec() if fig.axes else None
    rows, cols = grid.get_geometry() if grid is not None else (1, 1)
    panel_h = (height - top_in - bottom_in - hspace_in * (rows - 1)) / rows
    panel_w = (width - left_in - right_in - wspace_in * (cols - 1)) / cols
    fig.subplots_adjust(left=left_in / width, right=1.0 - right_in / width, bottom=bottom_in / height,
                        top=1.0 - top_in / height, hspace=hspace_in / panel_h, wspace=wspace_in / panel_w)


def _pixels(fig: plt.Figure) -> np.ndarray:
    """The figure drawn at :data:`DPI`: its RGB pixels (height, width, 3), as ``savefig`` would write them."""
    fig.set_dpi(DPI)
    canvas = fig.canvas
    assert isinstance(canvas, FigureCanvasAgg)  # matplotlib.use("Agg") above
    canvas.get_renderer().mathtext_parser = _MATH  # the renderer draw() uses (the same size and dpi)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3]


def _write(fig: plt.Figure, path: Path) -> Path:
    """The figure as ``path`` (PNG), the figure kept."""
    return write_png(path, _pixels(fig), DPI)  # not savefig: Pillow's PNG filters cost 3× the encoding (app/png.py)


def _save(fig: plt.Figure, path: Path) -> Path:
    _write(fig, path)
    plt.close(fig)
    return path


def _title(meta: Mapping[str, object]) -> str:
    """The run's name, and for a run that stopped early, where and why (``meta["stopped"]``)."""
    title = f"{meta.get('scenario', '?')} · controller {meta.get('controller', '?')}"
    if meta.get("stopped"):  # on lines of their own: a figure's title is not wrapped to its width
        return "\n".join([title, *textwrap.wrap(f"STOPPED: {meta['stopped']}", TITLE_CHARS)])
    return title


def _legend_above(ax: plt.Axes, *, size: float = 8, columns: int | None = None) -> None:
    """The legend in a row (or ``columns`` to a row) above the axes: it never covers a curve (near the contact,
    say), and its place costs nothing to find ("best" counts the curves' points under each candidate box)."""
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=columns or len(handles), frameon=False,
              fontsize=size, borderaxespad=0.2)


def _plain_number(value: float, _position: object) -> str:
    """A tick label: the number as ``%g`` writes it (a module-level function: the figure stays picklable)."""
    return f"{value:g}"


def _log_ticks(ax: plt.Axes) -> None:
    """Labels at 1, 2 and 5 × 10^k on a log axis, so that a range of one decade or less still has several."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(_plain_number))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=tuple(range(1, 10))))
    ax.yaxis.set_minor_formatter(NullFormatter())


def fig2_impedance_trajectory(log: Mapping[str, np.ndarray], meta: Mapping[str, object], path: Path,
                              wall_position_m: float | None = None) -> Path:
    """Fig. 2: the impedance trajectory x_d against the reference x_c, in 3-D and seen from above."""
    fig = plt.figure(figsize=(11, 4.8))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax3.plot(*log["x_c"].T, color=COLOURS["ref"], lw=1, ls="--", label=LABELS["x_c"])
    ax3.plot(*log["x_d"].T, color=COLOURS["imp"], lw=1.5, label=LABELS["x_d"])
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title("Fig. 2 · impedance trajectory (3-D)")
    ax = fig.add_subplot(1, 2, 2)
    ax.plot(log["x_c"][:, 0], log["x_c"][:, 1], color=COLOURS["ref"], ls="--", lw=1, label=LABELS["x_c"])
    ax.plot(log["x_d"][:, 0], log["x_d"][:, 1], color=COLOURS["imp"], lw=1.5, label=LABELS["x_d"])
    if wall_position_m is not None:  # the caller passes it only for a wall facing ±x (a vertical line here)
        ax.axvline(wall_position_m, color="k", lw=2, alpha=0.6, label=f"wall x = {wall_position_m:g} m")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("seen from above")
    ax.legend(loc="upper right", fontsize=8)  # a fixed corner: "best" counts the curves' points under each box
    fig.suptitle(_title(meta), fontsize=9)
    _layout(fig, left_in=0.25, top_in=0.42, wspace_in=1.2)
    return _save(fig, path)


def _tracking(log: Mapping[str, np.ndarray], target: str, title: str, meta: Mapping[str, object], path: Path, *,
              then: tuple[str, str, Path] | None = None) -> list[Path]:
    """Figs. 3 and 4: ``target`` (x_d or x_c) against x per axis, and their distance [mm]. ``then``: the same for
    another target (its name, title and file), drawn on this figure once it is saved, its lines' data,
    labels and limits replaced: the same pixels as a figure of its own (``tests/test_png.py``), without building
    the four axes and their ticks again."""
    t = log["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9, 8.5), sharex=True)
    for i, ax in enumerate(axes[:3]):
        ax.plot(t, log[target][:, i], lw=1.5)
        ax.plot(t, log["x"][:, i], color=COLOURS["act"], lw=1, ls="--", label=LABELS["x"])
        ax.set_ylabel(f"{AXES[i]} [m]")
        ax.grid(alpha=0.3)
    axes[3].plot(t, np.zeros_like(t), color="k", lw=1)
    axes[3].set_xlabel("t [s]")
    axes[3].grid(alpha=0.3)
    paths = []
    for name, heading, file in ((target, title, path), *([then] if then else [])):
        for i, ax in enumerate(axes[:3]):
            line = ax.lines[0]
            line.set_ydata(log[name][:, i])
            line.set_color(COLOURS["imp" if name == "x_d" else "ref"])
            line.set_label(LABELS[name])
        _legend_above(axes[0])
        err_mm = np.linalg.norm(log[name] - log["x"], axis=1) * 1e3
        axes[3].lines[0].set_ydata(err_mm)
        axes[3].set_ylabel(f"|{name} - x| [mm]")
        rms = float(np.sqrt(np.mean(err_mm**2))) if err_mm.size else float("nan")
        axes[3].set_title(f"RMS {rms:.3g} mm, max {err_mm.max() if err_mm.size else float('nan'):.3g} mm",
                          fontsize=9)
        for ax in axes:
            ax.relim()
            ax.autoscale_view()
        fig.suptitle(f"{heading}\n{_title(meta)}", fontsize=10)
        _layout(fig, hspace_in=0.4)
        paths.append(_write(fig, file))
    plt.close(fig)
    return paths


def fig3_impedance_vs_actual(log: Mapping[str, np.ndarray], meta: Mapping[str, object], path: Path) -> Path:
    """Fig. 3: the impedance trajectory x_d and the actual x, per axis, with the error in mm."""
    return _tracking(log, "x_d", FIG3_TITLE, meta, path)[0]


def fig4_reference_vs_actual(log: Mapping[str, np.ndarray], meta: Mapping[str, object], path: Path) -> Path:
    """Fig. 4: the reference x_c and the actual x (they part where the wall stops the arm)."""
    return _tracking(log, "x_c", FIG4_TITLE, meta, path)[0]


def figs3_and_4(log: Mapping[str, np.ndarray], meta: Mapping[str, object], path3: Path, path4: Path) -> list[Path]:
    """Figs. 3 and 4 on one figure, drawn in turn (:func:`_tracking`)."""
    return _tracking(log, "x_d", FIG3_TITLE, meta, path3, then=("x_c", FIG4_TITLE, path4))


def fig5_contact_force(log: Mapping[str, np.ndarray], meta: Mapping[str, object], path: Path,
                       ideal_peak_n: float | None = None) -> Path:
    """Fig. 5: the contact force F_e [N] over time, with the quasi-static peak K_m K_e/(K_m+K_e)·0.3 m."""
    t = log["t"]
    fig, ax = plt.subplots(figsize=(9, 4.3))
    for i, style in enumerate(("-", "--", ":")):
        ax.plot(t, log["F_e"][:, i], ls=style, lw=1.3, label=FORCE_LABELS[i])
    if ideal_peak_n is not None:
        ax.axhline(ideal_peak_n, color="k", lw=0.8, alpha=0.5, label=f"quasi-static peak {ideal_peak_n:.2f} N")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("contact force [N]")
    ax.grid(alpha=0.3)
    _legend_above(ax)
    fig.suptitle(f"Fig. 5 · contact force (robot on wall); peak {np.abs(log['F_e']).max():.2f} N\n{_title(meta)}",
                 fontsize=10)
    _layout(fig, top_in=0.65)
    return _save(fig, path)


def fig_learned_vs_true(log: Mapping[str, np.ndarray], matrices: Mapping[str, np.ndarray],
                        meta: Mapping[str, object], path: Path) -> Path:
    """What the networks learn: relative Frobenius errors of D̂_x, Ĉ_x, Ĝ_x over time, and Ĝ_x's
    components against Pinocchio's G_x."""
    t = log["t"]
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    if "Dx" in matrices and np.any(np.isfinite(matrices.get("Dx_hat", np.array([np.nan])))):
        for name, colour in (("Dx", "C0"), ("Cx", "C1"), ("Gx", "C2")):
            axes[0].semilogy(t, log[f"rel_err_{name}"], color=colour, lw=1.2,
                             label=f"{name}: ‖learned − true‖/‖true‖")
        _log_ticks(axes[0])
        _legend_above(axes[0])
        for i, style in enumerate(("-", "--", ":")):
            axes[1].plot(t, matrices["Gx"][:, i], color=f"C{i}", ls=style, lw=1.5, label=G_LABELS[i])
            axes[1].plot(t, matrices["Gx_hat"][:, i], color=f"C{i}", ls=style, lw=0.8, alpha=0.7,
                         label=G_HAT_LABELS[i])
        _legend_above(axes[1], size=7, columns=3)
    else:
        axes[0].text(0.5, 0.5, f"controller '{meta.get('controller')}' learns no matrices", ha="center",
                     va="center", transform=axes[0].transAxes)
    axes[0].set_ylabel("relative error [-]")
    axes[0].grid(alpha=0.3, which="both")
    axes[1].set_ylabel(G_AXIS_LABEL)
    axes[1].set_xlabel("t [s]")
    axes[1].grid(alpha=0.3)
    fig.suptitle(f"Learned vs true workspace matrices (Pinocchio)\n{_title(meta)}", fontsize=10)
    _layout(fig, hspace_in=0.65)
    return _save(fig, path)


def prime(stop: Callable[[], bool] = lambda: False) -> None:
    """Parse the figures' mathtext labels (:data:`MATH_TEXTS`) into the process's parser: the first whatever
    ``stop()`` says, which builds mathtext's grammar (0.1 s, kept by a forked child, which then need not build it
    again; the parsed labels are not kept, see ``_MATH``), the others until ``stop()`` says the figures are
    wanted: the drawing worker does it while it waits for the job."""
    first = True
    for size, texts in MATH_TEXTS:
        prop = FontProperties(size=size)
        for text in texts:
            if stop() and not first:
                return
            _MATH.parse(text, dpi=DPI, prop=prop)
            first = False


#: The figures by name: their file and how each is drawn from (log, matrices, meta, wall x [m], ideal peak [N]).
FIGURES: dict[str, tuple[str, Callable[..., Path]]] = {
    "fig2": ("fig2_impedance_trajectory.png",
             lambda log, mats, meta, path, wall, peak: fig2_impedance_trajectory(log, meta, path, wall)),
    "fig3": ("fig3_impedance_vs_actual.png",
             lambda log, mats, meta, path, wall, peak: fig3_impedance_vs_actual(log, meta, path)),
    "fig4": ("fig4_reference_vs_actual.png",
             lambda log, mats, meta, path, wall, peak: fig4_reference_vs_actual(log, meta, path)),
    "fig5": ("fig5_contact_force.png",
             lambda log, mats, meta, path, wall, peak: fig5_contact_force(log, meta, path, peak)),
    "fig6": ("fig6_learned_vs_true.png",
             lambda log, mats, meta, path, wall, peak: fig_learned_vs_true(log, mats, meta, path)),
}


def write_figures(log: Mapping[str, np.ndarray], matrices: Mapping[str, np.ndarray], meta: Mapping[str, object],
                  out_dir: Path, *, wall_position_m: float | None = None, ideal_peak_n: float | None = None,
                  only: Sequence[str] | None = None) -> list[Path]:
    """All figures (or those named in ``only``, keys of :data:`FIGURES`) into ``out_dir`` (created); returns
    their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = [key for key in FIGURES if only is None or key in only]
    pair = "fig3" in keys and "fig4" in keys  # drawn on one figure, in turn
    paths: list[Path] = []
    for key in keys:
        if pair and key in ("fig3", "fig4"):
            if key == "fig3":
                paths += figs3_and_4(log, meta, out_dir / FIGURES["fig3"][0], out_dir / FIGURES["fig4"][0])
            continue
        name, draw = FIGURES[key]
        paths.append(draw(log, matrices, meta, out_dir / name, wall_position_m, ideal_peak_n))
    return paths
