"""Learning on real 6- and 7-joint arms: the excitations ``ur5-excite`` and ``panda-excite`` (docs/learning.md),
the rbf networks' ``kmeans`` centre rule, and the refusal of an excitation too large for the arm.

The scenarios run 60 s; here only their first 2 s (the parametric controller on the reference path, the rbf
networks compiled): the full runs are benchmarks/bench_learning.py's.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rbfcontrol.control.rbf import centres, kmeans_centres
from rbfcontrol.errors import ExcitationRangeError, InputError, UnreachableTrajectoryError
from rbfcontrol.model.regressor import base_parameters
from rbfcontrol.scenario.build import make_robot, plan_run
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.excitation import excitation, joint_limit_margin_deg, planned_excitation
from rbfcontrol.sim.feasibility import SAMPLE_PERIOD_S
from tests.scenario_text import SCENARIO_DIR, edited, scenario_text, simulate_refusal

SHORT_S = 2.0  # [s] of each scenario run here (after 1 s the parametric θ̂ from zero is not yet positive definite)
#: [deg] the smallest joint-limit margin each scenario keeps over its 60 s (measured: 40.0 and 25.0 deg on the
#: logged states of the parametric runs), with room for the first seconds' transient from θ̂ = 0
MARGIN_DEG = {"ur5-excite": 35.0, "panda-excite": 20.0}
EXIT_USAGE = 2


def _amplitudes(name: str) -> np.ndarray:
    with open(SCENARIO_DIR / f"{name}.toml", "rb") as handle:
        return np.asarray(tomllib.load(handle)["trajectory"]["amplitudes"], dtype=float)


# --- the kmeans centre rule ------------------------------------------------------------------------------------
def _samples() -> np.ndarray:
    rng = np.random.default_rng(3)
    return np.vstack((rng.normal([0.0, 1.0, -1.0], 0.1, (300, 3)), rng.normal([0.5, 0.5, 0.0], 0.05, (100, 3))))


def test_kmeans_centres_are_deterministic_of_the_right_shape_and_inside_the_samples_box() -> None:
    samples = _samples()
    first = centres("kmeans", nodes=8, samples=samples)
    assert first.shape == (8, 3)
    assert np.array_equal(first, centres("kmeans", nodes=8, samples=samples))  # the seed is fixed
    assert np.all(first >= samples.min(axis=0)) and np.all(first <= samples.max(axis=0))
    assert len(np.unique(first, axis=0)) == 8
    # both clusters of the samples get nodes, in proportion to their share of the samples (3 : 1)
    near_second = np.linalg.norm(first - [0.5, 0.5, 0.0], axis=1) < 0.3
    assert 1 <= near_second.sum() <= 4


def test_kmeans_takes_as_many_nodes_as_distinct_samples_and_no_more() -> None:
    samples = np.repeat(_samples()[:5], 3, axis=0)  # 5 distinct samples, each three times
    assert kmeans_centres(samples, 5).shape == (5, 3)
    for count in (6, 0, -1):
        with pytest.raises(InputError, match="1 to 5 nodes") as err:
            kmeans_centres(samples, count)
        assert err.value.key == "controller.rbf.nodes"
    with pytest.raises(InputError) as err:
        kmeans_centres(samples, 6, nodes_key="controller.rbf.c_nodes")
    assert err.value.key == "controller.rbf.c_nodes"


@pytest.mark.parametrize("bad", [np.full((10, 2), np.nan), np.zeros((0, 3)), np.zeros(5)])
def test_kmeans_refuses_samples_that_are_not_a_finite_table(bad: np.ndarray) -> None:
    with pytest.raises(InputError, match="k-means needs a finite") as err:
        kmeans_centres(bad, 2)
    assert err.value.key == "controller.rbf.centres"
    with pytest.raises(InputError, match="needs samples") as err:
        centres("kmeans", nodes=2)
    assert err.value.key == "controller.rbf.centres"


def test_more_kmeans_nodes_than_the_planned_path_has_samples_is_refused_on_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "few.toml"  # 10 ms of path: 2 samples at 100 Hz, against the scenario's 64 nodes
    text = edited(scenario_text("ur5-excite"), 'kind = "parametric"', 'kind = "rbf"')
    path.write_text(edited(text, 'centres = "path"', 'centres = "kmeans"'))
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == EXIT_USAGE and len(lines) == 1
    assert "controller.rbf.nodes: k-means takes 1 to 2 nodes" in lines[0]


# --- the scenarios: they load, plan and run -----------------------------------------------------------------------
@pytest.mark.parametrize("name", ["ur5-excite", "panda-excite"])
def test_the_excitations_plan_within_the_joint_limits_and_run_on_both_paths(name: str) -> None:
    scenario = Scenario.load(name)
    assert scenario.wall is None and scenario.duration_s == 60.0
    short = scenario.with_overrides(duration_s=SHORT_S)
    parametric = simulate(short)  # the scenario's own controller: parametric, rls from θ̂ = 0, compiled
    assert parametric.meta["engine"]["path"] == "compiled"
    rbf = simulate(short, "rbf", references=True)  # its networks, compiled
    assert rbf.meta["engine"]["path"] == "compiled"
    assert rbf.model is not None and rbf.model.networks.d.layer.size == 64
    for run in (parametric, rbf):
        figures = excitation(run.robot, run.log, short.dt_s)
        assert figures.margin_deg > MARGIN_DEG[name] and np.isfinite(figures.condition)
        assert run.metrics["rms_impedance_error_m"] < 0.01  # [m]
    if name == "ur5-excite":  # rls identifies the UR5 within 2 s (measured: D_x 0.22 %, G_x 0.43 %); the Panda's
        # θ̂ is not positive definite on every held-out state of a 2 s run yet (at 4 s: D_x 0.12 %, G_x 0.19 %)
        assert parametric.metrics["indefinite_fraction"] == 0.0
        assert parametric.metrics["heldout_rel_err_Dx"] < 0.02 and parametric.metrics["heldout_rel_err_Gx"] < 0.02
    assert np.isfinite(rbf.metrics["heldout_rel_err_Dx"]) and np.isfinite(rbf.metrics["ceiling_rel_err_Dx"])


#: (bound on cond, base parameters, bound on the margin [deg]) of each excitation's planned 60 s path: issue 31's
#: target of 100 on the UR5 (measured: 74.2, margin 40.3 deg; 125 at its former 1.2 × excite's amplitudes on every
#: axis); the Panda misses it (measured: 148, margin 19.3 deg; 4070 at excite's phases)
PLANNED = {"ur5-excite": (100.0, 36, 38.0), "panda-excite": (160.0, 43, 18.0)}


@pytest.mark.parametrize("name", sorted(PLANNED))
def test_the_excitations_planned_paths_condition_number(name: str) -> None:
    """The excitation figure of the scenario's planned path, checked against an SVD of the column-normalised stack
    computed here."""
    bound, rank, margin_deg = PLANNED[name]
    scenario = Scenario.load(name)
    robot = make_robot(scenario)
    q = plan_run(scenario, robot).q_path_rad
    figures = planned_excitation(robot, q, SAMPLE_PERIOD_S)
    assert figures.rank == rank and figures.rows == robot.n * len(q)
    assert figures.condition < bound and figures.margin_deg > margin_deg
    dq = np.gradient(q, SAMPLE_PERIOD_S, axis=0)
    ddq = np.gradient(dq, SAMPLE_PERIOD_S, axis=0)
    stack = np.vstack([pin.computeJointTorqueRegressor(robot.model, robot.data, robot.config(a), b, c)
                       for a, b, c in zip(q, dq, ddq, strict=True)])[:, base_parameters(robot).columns]
    singular = np.linalg.svd(stack / np.linalg.norm(stack, axis=0), compute_uv=False)
    assert figures.condition == pytest.approx(singular[0] / singular[-1], rel=1e-9)


def test_joint_limit_margin_is_the_nearest_limit_in_degrees() -> None:
    robot = make_robot(Scenario.load("panda-excite"))
    q = np.tile(0.5 * (robot.q_lower_rad + robot.q_upper_rad), (2, 1))  # mid-range: every margin > 40 deg
    q[1, 3] = robot.q_upper_rad[3] - np.radians(7.0)
    assert joint_limit_margin_deg(robot, q) == pytest.approx(7.0)


# --- an excitation too large for the arm is refused before the run, naming the key --------------------------------
@pytest.mark.parametrize(("name", "axis", "factor", "duration_s", "why"), [
    ("ur5-excite", 1, 2.0, 1.5, "out of reach"),  # at t = 1.15 s, 0.93 m from the base
    ("panda-excite", 0, 2.5, 1.5, "out of reach")])  # at t = 0.87 s, 0.83 m ahead (a joint limit: the UR5's below)
def test_a_too_large_amplitude_is_refused_naming_the_key(name: str, axis: int, factor: float, duration_s: float,
                                                         why: str, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    amplitudes = _amplitudes(name)
    amplitudes[axis] *= factor
    path = tmp_path / "big.toml"
    path.write_text(f'extends = "{name}"\n\n[trajectory]\namplitudes = {amplitudes.tolist()}\n')
    status, lines = simulate_refusal(path, tmp_path / "out", capsys, duration_s)
    assert status == EXIT_USAGE and len(lines) == 1
    assert f"{path}: trajectory.amplitudes: the multisine is too large for" in lines[0] and why in lines[0]
    assert not (tmp_path / "out").exists()  # refused before the run
    scenario = Scenario.load(path).with_overrides(duration_s=duration_s)
    with pytest.raises(ExcitationRangeError) as err:
        plan_run(scenario, make_robot(scenario))
    assert isinstance(err.value, InputError) and isinstance(err.value, UnreachableTrajectoryError)
    assert err.value.key == "trajectory.amplitudes" and 0.0 < err.value.time_s < duration_s


def test_an_excitation_past_the_condition_bound_is_refused_naming_the_key(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "tight.toml"  # cond(J) is 3.2 at the start, 7.8 at most: a bound of 3.5 is neared at t = 0.36 s
    path.write_text('extends = "panda-excite"\n\n[robot]\nmax_condition = 3.5\n')
    status, lines = simulate_refusal(path, tmp_path / "out", capsys, 1.0)
    assert status == EXIT_USAGE and len(lines) == 1
    assert "trajectory.amplitudes: the multisine is too large for 'panda': at t = 0.36 s" in lines[0]
    assert "near-singular" in lines[0]


def test_an_excitation_past_a_joint_limit_is_refused_naming_the_key() -> None:
    scenario = apply_overrides(Scenario.load("ur5-excite"), {"simulation.duration": 5.0})
    robot = make_robot(scenario)
    q_path = plan_run(scenario, robot).q_path_rad
    robot.q_upper_rad = robot.q_upper_rad.copy()
    robot.q_upper_rad[0] = float(q_path[0, 0] + 0.5 * (q_path[:, 0].max() - q_path[0, 0]))  # half way up
    with pytest.raises(ExcitationRangeError, match="outside the joint limits") as err:
        plan_run(scenario, robot)
    assert err.value.key == "trajectory.amplitudes"
    assert "trajectory.amplitudes: the multisine is too large for 'ur5'" in str(err.value)


def test_a_kmeans_layout_runs_on_the_planned_paths_clusters() -> None:
    scenario = apply_overrides(Scenario.load("ur5-excite"), {"controller.rbf.centres": "kmeans",
                                                             "simulation.duration": SHORT_S})
    run = simulate(scenario, "rbf")
    assert run.model is not None and run.meta["engine"]["path"] == "compiled"
    q_path = plan_run(scenario, make_robot(scenario)).q_path_rad
    assert np.array_equal(run.model.networks.d.layer.centres, kmeans_centres(q_path, 64))
    assert np.isfinite(run.metrics["heldout_rel_err_Dx"])


def test_the_posture_inverse_kinematics_retries_with_half_null_space_steps_where_full_ones_wander(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from rbfcontrol.sim import feasibility

    scenario = Scenario.load("panda-excite").with_overrides(duration_s=1.0)
    solve, retries = feasibility.inverse_kinematics, []

    def counted(*args: object, **kwargs: object) -> tuple[np.ndarray, float]:
        if kwargs.get("null_step", 1.0) != 1.0:
            retries.append(args[1])
        return solve(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(feasibility, "inverse_kinematics", counted)
    plan_run(scenario, make_robot(scenario))  # plans: 16 samples of the first second needed the retry (x ≈ 0.60 m)
    assert len(retries) == 16

    def without_retry(*args: object, **kwargs: object) -> tuple[np.ndarray, float]:
        if kwargs.get("null_step", 1.0) != 1.0:  # what the solve gave before the retry existed: refused
            return np.asarray(args[2], dtype=float), float("inf")
        return solve(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(feasibility, "inverse_kinematics", without_retry)
    with pytest.raises(ExcitationRangeError, match="out of reach"):
        plan_run(scenario, make_robot(scenario))
