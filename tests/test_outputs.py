"""``rbfcontrol simulate`` writes the DESIGN.md contract: ``log.npz`` (arrays, shapes, one row per control
step), ``metrics.json`` (keys and values consistent with the log), the figures; the log is physically
consistent (x = FK(q), τ = Jᵀ F_x, err_* = ‖learned - true‖_F); a run that fails midway keeps its log.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scenario_text import edited, scenario_text

from rbfcontrol.app.cli import main
from rbfcontrol.files import read_run_log as read_log
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot

EXIT_OK, EXIT_USAGE = 0, 2
DT_S = 0.001  # [s] the paper scenario's control period
DURATION_S = 1.0  # [s] of the contract run
VECTOR_KEYS = ("x_c", "x_d", "x", "F_e", "F_x")  # (N, 3)
JOINT_KEYS = ("q", "dq", "tau")  # (N, n), n = 3
ERROR_KEYS = ("err_Dx", "err_Cx", "err_Gx")  # (N,)
METRIC_KEYS = ("rms_impedance_error_m", "max_impedance_error_m", "rms_reference_error_m", "peak_force_N",
               "final_rel_err_Gx", "steps", "sim_seconds", "wall_seconds")
MIN_FIGURES = 4  # the paper's Figs. 2-5
FK_TOL_M = 1e-12  # [m] the log's x against FK of the log's q: the same Pinocchio call, round-off only
TAU_TOL = 1e-12  # [-] relative, τ = Jᵀ F_x
NORM_TOL = 1e-12  # [-] relative, err_* against the norm of the saved matrices
MATRIX_TOL = 1e-9  # [-] relative: the saved D_x, C_x, G_x against a fresh Robot's, the same Pinocchio calls
SAMPLE_EVERY = 10  # rows checked against the robot model (every 10th: 100 rows of 1000)
#: words that name the quantity that ran away, in the message of a run that stopped
DIVERGED_QUANTITIES = ("joint rate", "joint angles", "command F_x", "impedance trajectory", "tracking error",
                       "weights")


def _simulate(*args: str) -> int:
    return main(["simulate", *args, "--no-viewer", "--quiet"])


@pytest.fixture(scope="module")
def rbf_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``rbfcontrol simulate --duration 1 --out DIR --no-viewer --quiet`` (the paper scenario, rbf)."""
    out = tmp_path_factory.mktemp("rbf") / "run"
    assert _simulate("--duration", str(DURATION_S), "--out", str(out)) == EXIT_OK
    return out


@pytest.fixture(scope="module")
def model_free_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Short pd and exact runs (no figures) for what differs when nothing is learned."""
    outs = {}
    for kind in ("pd", "exact"):
        outs[kind] = tmp_path_factory.mktemp(kind) / "run"
        status = _simulate("--controller", kind, "--duration", "0.05", "--no-figures",
                           "--out", str(outs[kind]))
        assert status == EXIT_OK
    return outs


@pytest.fixture(scope="module")
def paper_robot() -> Robot:
    return Robot.from_dh(DHTable.from_preset("paper-3r"))


def _load(out: Path) -> dict[str, np.ndarray]:
    with np.load(out / "log.npz", allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _metrics(out: Path) -> dict[str, Any]:
    return json.loads((out / "metrics.json").read_text())


def test_simulate_writes_the_log_with_the_contracts_arrays_and_shapes(rbf_run: Path) -> None:
    log = _load(rbf_run)
    steps = round(DURATION_S / DT_S)
    assert log["t"].shape == (steps,)
    np.testing.assert_allclose(log["t"], np.arange(steps) * DT_S, rtol=0, atol=1e-12)  # one row per step
    for key in VECTOR_KEYS + JOINT_KEYS:
        assert log[key].shape == (steps, 3), key
    for key in ERROR_KEYS:
        assert log[key].shape == (steps,), key
    for key in ("t", *VECTOR_KEYS, *JOINT_KEYS, *ERROR_KEYS):
        assert log[key].dtype == np.float64, key
        assert np.all(np.isfinite(log[key])), key  # rbf learns: err_* finite too
    meta = json.loads(str(log["meta"]))
    assert log["meta"].dtype.kind == "U" and log["meta"].shape == ()
    assert meta["scenario"] == "paper" and meta["controller"] == "rbf"
    assert {"versions", "seed"} <= meta.keys()


def test_read_log_returns_the_arrays_and_the_meta(rbf_run: Path) -> None:
    arrays, meta = read_log(rbf_run)
    assert "meta" not in arrays and meta["scenario"] == "paper"
    np.testing.assert_array_equal(arrays["x"], _load(rbf_run)["x"])


def test_simulate_writes_metrics_with_the_contract_keys_consistent_with_the_log(rbf_run: Path) -> None:
    metrics, log = _metrics(rbf_run), _load(rbf_run)
    assert set(METRIC_KEYS) <= metrics.keys()
    steps = len(log["t"])
    assert metrics["steps"] == steps
    assert metrics["sim_seconds"] == pytest.approx(steps * DT_S, rel=1e-12)
    assert metrics["wall_seconds"] > 0.0
    imp = np.linalg.norm(log["x_d"] - log["x"], axis=1)
    ref = np.linalg.norm(log["x_c"] - log["x"], axis=1)
    assert metrics["rms_impedance_error_m"] == pytest.approx(math.sqrt(np.mean(imp**2)), rel=1e-12)
    assert metrics["max_impedance_error_m"] == pytest.approx(imp.max(), rel=1e-12)
    assert metrics["rms_reference_error_m"] == pytest.approx(math.sqrt(np.mean(ref**2)), rel=1e-12)
    assert metrics["peak_force_N"] == pytest.approx(np.linalg.norm(log["F_e"], axis=1).max(), rel=1e-12)
    rel_gx = np.linalg.norm(log["Gx_hat"][-1] - log["Gx"][-1]) / np.linalg.norm(log["Gx"][-1])
    assert metrics["final_rel_err_Gx"] == pytest.approx(rel_gx, rel=1e-9)


def test_simulate_draws_the_papers_figures(rbf_run: Path) -> None:
    figures = sorted((rbf_run / "figures").glob("*.png"))
    assert len(figures) >= MIN_FIGURES
    for path in figures:
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 10_000, path.name


def test_err_dx_is_the_frobenius_norm_of_the_saved_learned_minus_true_matrices(rbf_run: Path,
                                                                              paper_robot: Robot) -> None:
    """The saved true matrices are Pinocchio's at the logged state (a norm of wrong matrices would pass the
    norm check alone), and err_* their distance to the learned ones."""
    log = _load(rbf_run)
    for name, axes in (("Dx", (1, 2)), ("Cx", (1, 2)), ("Gx", (1,))):
        assert log[f"{name}_hat"].shape == log[name].shape
        norm = np.sqrt(np.sum((log[f"{name}_hat"] - log[name]) ** 2, axis=axes))
        np.testing.assert_allclose(log[f"err_{name}"], norm, rtol=NORM_TOL, atol=0.0)
    for k in range(0, len(log["t"]), SAMPLE_EVERY):
        for name, true in zip(("Dx", "Cx", "Gx"), paper_robot.workspace_dynamics(log["q"][k], log["dq"][k]),
                              strict=True):
            np.testing.assert_allclose(log[name][k], true, rtol=MATRIX_TOL, atol=MATRIX_TOL * np.abs(true).max(),
                                       err_msg=f"{name} at row {k}")


def test_logged_position_is_the_forward_kinematics_of_the_logged_angles(rbf_run: Path,
                                                                        paper_robot: Robot) -> None:
    log = _load(rbf_run)
    for q, x in zip(log["q"][::SAMPLE_EVERY], log["x"][::SAMPLE_EVERY], strict=True):
        np.testing.assert_allclose(paper_robot.position(q), x, rtol=0, atol=FK_TOL_M)


def test_logged_torque_is_the_jacobian_transpose_times_the_logged_force(rbf_run: Path,
                                                                        paper_robot: Robot) -> None:
    """Eq. (4), τ = Jᵀ F_x, row by row."""
    log = _load(rbf_run)
    for q, f_x, tau in zip(log["q"][::SAMPLE_EVERY], log["F_x"][::SAMPLE_EVERY], log["tau"][::SAMPLE_EVERY],
                           strict=True):
        expected = paper_robot.jacobian(q).T @ f_x
        np.testing.assert_allclose(tau, expected, rtol=TAU_TOL, atol=TAU_TOL * np.abs(expected).max())


@pytest.mark.parametrize("kind", ["pd", "exact"])
def test_controllers_that_learn_nothing_log_nan_matrix_errors(kind: str,
                                                              model_free_runs: dict[str, Path]) -> None:
    log, metrics = _load(model_free_runs[kind]), _metrics(model_free_runs[kind])
    assert json.loads(str(log["meta"]))["controller"] == kind
    for key in ERROR_KEYS:
        assert log[key].shape == (50,) and np.all(np.isnan(log[key])), key
    assert metrics["final_rel_err_Gx"] is None  # NaN is written as null
    assert np.all(np.isfinite(log["x"])) and np.all(np.isfinite(log["tau"]))


# --- a run that fails midway keeps its log ---------------------------------------------------------
def test_a_run_that_diverges_exits_2_naming_the_time_and_keeps_its_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / "diverging.toml"
    scenario.write_text(edited(scenario_text("paper"), "gamma = ", "gamma = 1e9  #"))
    out = tmp_path / "out"
    status = _simulate("--scenario", str(scenario), "--out", str(out), "--no-figures")
    _, stderr = capsys.readouterr()
    assert status == EXIT_USAGE
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("rbfcontrol: error: ") and "Traceback" not in stderr
    found = re.search(r"stopped at t = (\d+\.\d+) s: (.*)", lines[0])
    assert found, lines[0]
    stop_s = float(found.group(1))
    assert any(word in found.group(2) for word in DIVERGED_QUANTITIES), lines[0]
    assert str(out) in lines[0]  # says where the log is
    log, metrics = _load(out), _metrics(out)
    rows = round(stop_s / DT_S)
    assert 0 < rows < 10_000
    assert log["t"].shape == (rows,) and log["x"].shape == (rows, 3)
    np.testing.assert_allclose(log["t"], np.arange(rows) * DT_S, atol=1e-12)
    assert metrics["steps"] == rows and metrics["stopped"]
    assert json.loads(str(log["meta"]))["stopped"].startswith(f"stopped at t = {stop_s:.3f} s")
