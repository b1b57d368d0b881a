"""The parametric controller's model.npz (issue 31, item 4): θ̂ and the friction coefficients written at the end of
a run, D_x, C_x, G_x from them through Pinocchio equal to the controller's own estimate, a warm start from the
file that reruns from the run folder, and every file that does not fit the arm refused before the run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scenario_text import simulate_refusal

from rbfcontrol.app.cli import main
from rbfcontrol.control.learned_model import LearnedModel
from rbfcontrol.control.parameter_file import LearnedParameters
from rbfcontrol.control.parametric import ParameterModel, ParametricController
from rbfcontrol.errors import ModelFileError, ScenarioError
from rbfcontrol.model.regressor import dynamic_parameters
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.scenario import Scenario

RUN = ["--no-figures", "--no-viewer", "--quiet"]


def _run(tmp_path: Path, name: str, *args: str) -> Path:
    out = tmp_path / name
    assert main(["simulate", *args, *RUN, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def mismatch_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """paper-mismatch (parametric with friction columns) for 0.3 s."""
    return _run(tmp_path_factory.mktemp("mismatch"), "run", "--scenario", "paper-mismatch", "--controller",
                "parametric", "--duration", "0.3")


def test_a_parametric_run_writes_theta_and_friction_whose_matrices_are_its_estimate(mismatch_run: Path,
                                                                                    rng: np.random.Generator) -> None:
    """model.npz holds θ̂ (bodies, 10) and the friction coefficients (n, 2); its D_x, C_x, G_x at random states
    equal those of a controller started from it (a second route: the controller's own θ̂), and θ̂ has moved from
    the model's parameters (Γ_θ = 100 for 0.3 s)."""
    model = LearnedParameters.load(mismatch_run / "model.npz")
    sc = Scenario.load(mismatch_run / "scenario.toml")
    robot = make_robot(sc)
    assert model.theta.shape == (3, 10) and model.friction is not None and model.friction.shape == (3, 2)
    assert model.parameters == "bodies" and model.friction_velocity_rad_s == sc.adaptation.theta_friction_velocity_rad_s
    start = dynamic_parameters(robot.model)
    assert 0.0 < np.abs(model.theta.ravel() - start).max() and np.abs(model.friction).max() > 0.0
    ctrl = ParametricController(sc.gains, robot, 0.0, "file", friction=True, start=model)
    np.testing.assert_array_equal(ctrl.theta, np.r_[model.theta.ravel(), model.friction[:, 0], model.friction[:, 1]])
    q, dq = rng.uniform(-1.0, 1.0, (2, 4, 3)) + np.array([[0.0, 0.8, -1.4]]), rng.normal(size=(4, 3))
    mine_all, ref_all = ParameterModel.of(model, robot).matrices(q[0], dq), ctrl.estimate().matrices(q[0], dq)
    for mine, ref in zip(mine_all, ref_all, strict=True):
        np.testing.assert_array_equal(mine, ref)


def test_a_warm_start_from_the_file_holds_its_theta_and_reruns_from_its_folder(mismatch_run: Path,
                                                                                tmp_path: Path) -> None:
    """theta_initial = 'file' with Γ_θ = 0 holds the file's θ̂: the run's model.npz is the file again, the folder
    holds it as initial_model.npz, and the folder's scenario.toml runs again to the same log."""
    text = (f'extends = "paper-mismatch"\n\n[controller]\nkind = "parametric"\ngamma_theta = 0.0\n'
            f'theta_initial = "file"\ntheta_file = "{(mismatch_run / "model.npz").as_posix()}"\n')
    (tmp_path / "warm.toml").write_text(text, encoding="utf-8")
    first = _run(tmp_path, "warm", "--scenario", str(tmp_path / "warm.toml"), "--duration", "0.05")
    again = _run(tmp_path, "again", "--scenario", str(first / "scenario.toml"))
    assert (first / "initial_model.npz").read_bytes() == (mismatch_run / "model.npz").read_bytes()
    held, given = LearnedParameters.load(first / "model.npz"), LearnedParameters.load(mismatch_run / "model.npz")
    np.testing.assert_array_equal(held.theta, given.theta)
    assert held.friction is not None and given.friction is not None
    np.testing.assert_array_equal(held.friction, given.friction)
    with np.load(first / "log.npz") as a, np.load(again / "log.npz") as b:
        np.testing.assert_array_equal(a["x"], b["x"])


def test_base_parameters_are_written_as_a_full_theta_of_the_same_dynamics(tmp_path: Path,
                                                                          rng: np.random.Generator) -> None:
    """With theta_base and Γ_θ = 0, model.npz says 'base', its dependent entries are zero, and its θ gives the arm's
    own D_x, C_x, G_x (Pinocchio's CRBA, Coriolis and gravity through the operational space) to 1e-9."""
    (tmp_path / "base.toml").write_text('extends = "paper-tuned"\n\n[controller]\nkind = "parametric"\n'
                                        "theta_base = true\ngamma_theta = 0.0\n", encoding="utf-8")
    out = _run(tmp_path, "base", "--scenario", str(tmp_path / "base.toml"), "--duration", "0.02")
    model = LearnedParameters.load(out / "model.npz")
    assert model.parameters == "base" and model.friction is None
    assert np.count_nonzero(model.theta) < model.theta.size
    robot = make_robot(Scenario.load(out / "scenario.toml"))
    q, dq = rng.uniform(-0.3, 0.3, (4, 3)) + np.array([0.0, 0.8, -1.4]), rng.normal(size=(4, 3))
    mine = ParameterModel.of(model, robot).matrices(q, dq)
    for i in range(len(q)):
        ops = robot.operational_space(q[i], dq[i])
        for value, ref in zip((m[i] for m in mine), (ops.lam, ops.mu, ops.p), strict=True):
            np.testing.assert_allclose(value, ref, rtol=0.0, atol=1e-9 * np.abs(ref).max())


def _write(path: Path, theta: np.ndarray, **meta: object) -> Path:
    base = {"format": "rbfcontrol learned parameters 1", "robot": "paper_3r", "n_joints": 3, "ee_frame": "ee",
            "parameters": "bodies"}
    np.savez(path, theta=theta, meta=np.array(json.dumps({**base, **meta})))
    return path


@pytest.mark.parametrize(("what", "message"), [
    ("missing", "file not found"),
    ("folder", "file not found"),
    ("empty", "theta_file"),
    ("rbf", "not a parametric model"),
    ("bodies", "'theta' has shape (2, 10)"),
    ("arm", "is a model of 'ur5'"),
    ("nan", "finite floats"),
])
def test_a_theta_file_that_does_not_fit_is_refused_naming_the_key(tmp_path: Path, mismatch_run: Path,
                                                                  capsys: pytest.CaptureFixture[str], what: str,
                                                                  message: str) -> None:
    """Each refused before the run: exit status 2, one line naming controller.theta_file and why."""
    robot = make_robot(Scenario.load("paper"))
    name = {"arm": "ur5", "bodies": robot.name, "nan": robot.name}.get(what, robot.name)
    path = tmp_path / "theta.npz"
    if what == "folder":
        path.mkdir()
    elif what == "empty":
        path.write_bytes(b"")
    elif what == "rbf":
        path.write_bytes(_rbf_model(tmp_path).read_bytes())
    elif what != "missing":
        theta = np.zeros((2 if what == "bodies" else 3, 10))
        theta[0, 0] = np.nan if what == "nan" else 1.0
        _write(path, theta, robot=name, ee_frame=robot.ee_frame)
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'extends = "paper"\n\n[controller]\nkind = "parametric"\ntheta_initial = "file"\n'
                        f'theta_file = "{path.name}"\n', encoding="utf-8")
    status, lines = simulate_refusal(scenario, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and "controller.theta_file" in lines[0] and message in lines[0], lines


def _rbf_model(tmp_path: Path) -> Path:
    return _run(tmp_path, "rbf", "--scenario", "paper", "--duration", "0.01") / "model.npz"


@pytest.mark.parametrize(("table", "key"), [('theta_initial = "file"', "controller.theta_file"),
                                            ('theta_file = "x.npz"', "controller.theta_initial")])
def test_the_file_and_its_initial_go_together(tmp_path: Path, table: str, key: str) -> None:
    """Either without the other is refused when the scenario loads, naming the one that is missing."""
    (tmp_path / "x.npz").write_bytes(b"")
    path = tmp_path / "s.toml"
    path.write_text(f'extends = "paper"\n\n[controller]\nkind = "parametric"\n{table}\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match="go together") as err:
        Scenario.load(path)
    assert err.value.key == key


def test_the_networks_reader_refuses_a_parametric_file_with_a_hint(mismatch_run: Path) -> None:
    with pytest.raises(ModelFileError, match=r"controller\.theta_file reads it"):
        LearnedModel.load(mismatch_run / "model.npz")
