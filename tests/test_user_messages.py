"""What a user reads (issue 15, items 8 and 9): joint-limit failures that name the joint and the key that
set its limits, whole scenario descriptions, figures that say what they show, and the small messages."""

from __future__ import annotations

import math
import pickle
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import matplotlib.pyplot as plt
import numpy as np
import pytest

from rbfcontrol.app import plots
from rbfcontrol.app.cli import main
from rbfcontrol.app.run import format_metrics
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.presets import preset_path
from rbfcontrol.model.robot import Robot
from rbfcontrol.model.urdf import dh_to_urdf
from rbfcontrol.scenario.extends import SCENARIO_DIR, scenario_names, scenario_summary

MIN_LOG_LABELS = 4  # tick labels on the learned-vs-true log axis over one decade


# --- joint limits (item 8) --------------------------------------------------------------------------
def test_a_start_beyond_a_joint_limit_names_the_joint_its_value_limits_and_the_key_that_set_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    arm = tmp_path / "arm.toml"
    text = preset_path("paper-3r").read_text()
    arm.write_text(text.replace("[[link]]", "[[link]]\nqlim_deg = [-10, 10]", 1))
    scenario = tmp_path / "tight.toml"
    scenario.write_text('extends = "paper"\n\n[robot]\ndh = "arm.toml"\n')
    assert main(["simulate", "--scenario", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    match = re.search(r"joint 1 \(joint1\) at ([0-9.-]+)°, outside \[-10\.0, 10\.0\]° \(set by (.+): "
                      r"link\[1\]\.qlim_deg\)", err)
    assert match, err
    assert Path(match.group(2)) == arm and abs(float(match.group(1))) > 10.0


def test_a_urdf_arms_limit_is_named_by_its_joint_and_file(tmp_path: Path) -> None:
    path = tmp_path / "arm.urdf"
    path.write_text(dh_to_urdf(DHTable.from_preset("paper-3r")))
    robot = Robot.from_urdf(path)
    q = np.array([0.0, math.radians(400.0), 0.0])  # beyond joint 2's ±360° (the URDF's own <limit>)
    [line] = robot.limit_violations(q)
    assert line == f"joint 2 (joint2) at 400.0°, outside [-360.0, 360.0]° (set by {path}: joint 'joint2' <limit>)"
    assert robot.limit_violations(np.zeros(3)) == []


# --- rbfcontrol scenarios (item 9) ------------------------------------------------------------------
def test_scenarios_prints_whole_first_sentences_wrapped_to_the_terminal(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "80")
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(len(line) for line in lines) <= 80
    entries: dict[str, str] = {}
    for line in lines:
        if not line.startswith(" "):
            name, _, text = line.partition(" ")
            entries[name] = text.strip()
        else:
            entries[name] += " " + line.strip()
    assert sorted(entries) == scenario_names()
    for name, text in entries.items():
        header = " ".join(ln[1:].strip() for ln in (SCENARIO_DIR / f"{name}.toml").read_text().splitlines()
                          if ln.startswith("#"))
        assert text == scenario_summary(name) and header.startswith(text), name
        assert text.endswith("."), f"{name}: cut mid-sentence: {text!r}"
    assert entries["paper"].startswith("The paper's scenario (Sect. 4), every value it gives")


# --- figures and the metrics table (item 9) ----------------------------------------------------------
def _log(duration_s: float = 3.0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    t = np.arange(0.0, duration_s, 0.001)
    x = np.c_[1.0 + 0.2 * np.cos(np.pi * t), 1.0 + 0.2 * np.sin(np.pi * t), 0.05 * t]
    f = np.c_[np.maximum(800.0 * (x[:, 0] - 1.1), 0.0), np.zeros((len(t), 2))]
    rel = 0.05 + 0.8 * rng.random(len(t))  # errors within one decade: 0.05 to 0.85
    return {"t": t, "x_c": x, "x_d": x, "x": x + 1e-4, "F_e": f, "rel_err_Dx": rel, "rel_err_Cx": rel,
            "rel_err_Gx": rel}


@pytest.fixture
def figures(monkeypatch: pytest.MonkeyPatch) -> list[plt.Figure]:
    """The figures the plotting functions draw, kept open instead of saved."""
    kept: list[plt.Figure] = []

    def keep(fig: plt.Figure, path: Path) -> Path:
        copy = pickle.loads(pickle.dumps(fig))  # Figs. 3 and 4 are drawn in turn on one figure
        copy.set_dpi(plots.DPI)  # as the PNG is drawn
        copy.canvas.draw()
        kept.append(copy)
        return path

    monkeypatch.setattr(plots, "_write", keep)
    yield kept
    for fig in kept:
        plt.close(fig)


def test_the_log_axis_of_the_learned_vs_true_figure_has_enough_labels(figures: list[plt.Figure]) -> None:
    log = _log()
    matrices = {"Dx": np.ones((len(log["t"]), 3, 3)), "Dx_hat": np.ones((len(log["t"]), 3, 3)),
                "Gx": np.ones((len(log["t"]), 3)), "Gx_hat": np.ones((len(log["t"]), 3))}
    plots.fig_learned_vs_true(log, matrices, {"scenario": "s", "controller": "rbf"}, Path("unused.png"))
    ax = figures[0].axes[0]
    low, high = ax.get_ylim()
    labels = [t.get_text() for t in ax.get_yticklabels() if t.get_text() and low <= t.get_position()[1] <= high]
    assert len(labels) >= MIN_LOG_LABELS, labels


@pytest.mark.parametrize("draw", [plots.fig3_impedance_vs_actual, plots.fig5_contact_force])
def test_legends_of_figs_3_and_5_stand_outside_the_curves(draw, figures: list[plt.Figure]) -> None:
    draw(_log(), {"scenario": "s", "controller": "rbf"}, Path("unused.png"))
    fig = figures[0]
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is not None:
            box, area = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
            assert box.y0 >= area.y1 - 1.0, "the legend overlaps the plotting area"


def test_the_fixed_margins_hold_every_text_of_every_figure(figures: list[plt.Figure], tmp_path: Path) -> None:
    """The figures' margins are fixed (no tight_layout): with the longest title a run has (a stopped run's), no
    axes' labels, ticks, title or legend (its tight box, as tight_layout measures it) leave the figure or lie
    over another axes' plotting area, and the figure's title stays inside."""
    meta = {"scenario": "a-scenario-with-a-long-name", "controller": "rbf",
            "stopped": "stopped at t = 1.530 s: |dq| exceeded 100 rad/s in joint 2 (the weights ran away)"}
    log = _log()
    matrices = {"Dx": np.ones((len(log["t"]), 3, 3)), "Dx_hat": np.ones((len(log["t"]), 3, 3)),
                "Gx": np.ones((len(log["t"]), 3)), "Gx_hat": np.ones((len(log["t"]), 3))}
    plots.write_figures(log, matrices, meta, tmp_path, wall_position_m=1.1, ideal_peak_n=80.0)
    assert len(figures) == 5
    for fig in figures:
        renderer = fig.canvas.get_renderer()
        width, height = fig.canvas.get_width_height()
        name = fig._suptitle.get_text().splitlines()[0] if fig._suptitle else "?"
        boxes = [(f"axes {i}", ax, ax.get_tightbbox(renderer)) for i, ax in enumerate(fig.axes)]
        boxes.append(("the title", None, fig._suptitle.get_window_extent(renderer)))
        for what, owner, box in boxes:
            assert box.x0 >= -1 and box.y0 >= -1 and box.x1 <= width + 1 and box.y1 <= height + 1, \
                f"{name}: {what} leaves the figure ({box.bounds} in {width}×{height} px)"
            for other in fig.axes:
                if other is owner or other.name == "3d" or (owner is not None and owner.name == "3d"):
                    continue
                area = other.get_window_extent(renderer)
                overlap = min(box.x1, area.x1) - max(box.x0, area.x0), min(box.y1, area.y1) - max(box.y0, area.y0)
                assert min(overlap) <= 1.0, f"{name}: {what} lies over another axes ({box.bounds}, {area.bounds})"


def test_a_stopped_runs_figures_say_it_stopped(figures: list[plt.Figure], tmp_path: Path) -> None:
    meta = {"scenario": "s", "controller": "rbf", "stopped": "stopped at t = 1.530 s: |dq| exceeded 100 rad/s"}
    log = _log()
    plots.write_figures(log, {}, meta, tmp_path)
    assert len(figures) == 5
    for fig in figures:
        titles = [fig._suptitle.get_text() if fig._suptitle else ""] + [ax.get_title() for ax in fig.axes]
        assert any("STOPPED: stopped at t = 1.530 s" in t for t in titles), titles


def _result(sim_s: float) -> SimpleNamespace:
    metrics = {key: 0.001 for key in ("rms_impedance_error_m", "max_impedance_error_m",
                                       "rms_impedance_error_last_2s_m", "rms_reference_error_m",
                                       "final_rel_err_Gx", "mean_rel_err_Gx_last_2s")}
    metrics.update(peak_force_N=127.0, chattering_N_per_s=1.0, sim_seconds=sim_s, wall_seconds=1.0)
    return SimpleNamespace(metrics=metrics, scenario=SimpleNamespace(name="paper"), controller="rbf")


def test_the_metrics_table_says_last_2_s_only_for_runs_of_2_s_or_more() -> None:
    assert "last 2 s" not in format_metrics(_result(1.5))  # type: ignore[arg-type]
    assert format_metrics(_result(2.0)).count("last 2 s") == 2  # type: ignore[arg-type]


def test_the_metrics_table_leaves_out_what_does_not_apply_and_names_the_engine() -> None:
    """No "—" rows (pd has no held-out errors; a 3-joint arm no posture error); a redundant arm's posture error
    [rad] and the engine's path, with the key that sent a run to the reference path."""
    table = format_metrics(_result(2.0))  # type: ignore[arg-type]
    assert "—" not in table and "held-out" not in table and "posture" not in table
    redundant = _result(2.0)
    redundant.metrics["rms_posture_error_rad"] = 0.0123
    redundant.meta = {"engine": {"path": "reference", "key": "plant.engine", "cause": "..."}}
    table = format_metrics(redundant)  # type: ignore[arg-type]
    assert "RMS posture error (the null space)" in table and "0.0123 rad" in table
    assert table.splitlines()[-1].split() == ["engine", "reference", "(plant.engine)"]


# --- small messages (item 9) -------------------------------------------------------------------------
def test_a_preset_name_in_another_case_gets_the_nearest_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf", "--preset", "PUMA"]) == 2
    assert "unknown preset 'PUMA' (did you mean 'puma560'?)" in capsys.readouterr().err


def test_view_of_a_runs_viewer_html_asks_for_the_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    page = tmp_path / "paper" / "viewer.html"
    page.parent.mkdir()
    page.write_text("<html></html>")
    assert main(["view", str(page), "--once"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"rbfcontrol: error: {page}: give the run's folder ({page.parent}), not its viewer.html"
    assert "Errno" not in err


def test_check_of_a_missing_urdf_folder_says_missing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf", "--all-presets", str(tmp_path / "nowhere"), "--check"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"missing: {tmp_path / 'nowhere'} is not a folder") and "out of date" not in err
    (tmp_path / "some").mkdir()
    shutil.copyfile(Path(__file__).resolve().parent.parent / "urdf" / "ur5.urdf", tmp_path / "some" / "ur5.urdf")
    assert main(["urdf", "--all-presets", str(tmp_path / "some"), "--check"]) == 1
    err = capsys.readouterr().err
    assert "missing in" in err and "ur5.urdf" not in err.split("missing in")[1].splitlines()[0]


def test_the_puma560_warnings_print_only_when_puma560_is_used(tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf", "--all-presets", str(tmp_path / "urdf")]) == 0
    assert main(["urdf", "--all-presets", str(tmp_path / "urdf"), "--check"]) == 0
    assert "warning" not in capsys.readouterr().err
    assert main(["urdf", "--preset", "puma560", "-o", str(tmp_path / "puma.urdf")]) == 0
    assert capsys.readouterr().err.count("triangle inequality") == 2  # links 1 and 3, once each
