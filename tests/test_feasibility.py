"""The planner's margin check all at once (:func:`rbfcontrol.sim.feasibility._margin_failures`) against the same
check one point at a time on Pinocchio's kinematics (``_margin_failure``): the same verdict at every point, on
the paper's arm and on the UR5's six joints, with margins that leave every verdict ("", out of reach,
near-singular) represented; and the batched inverse kinematics against the one-by-one solution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tables import robot_of

from rbfcontrol.errors import UnreachableTrajectoryError
from rbfcontrol.model.chain import Chain
from rbfcontrol.model.robot import Robot
from rbfcontrol.sim.feasibility import (
    IK_TOLERANCE_M,
    _inverse_kinematics_many,
    _margin_failure,
    _margin_failures,
    check_path,
    inverse_kinematics,
)

POINTS = 120  # random configurations per arm
SOLUTION_TOL_RAD = 1e-9  # [rad] the same damped steps on two kinematics that agree to ~1e-15 m


#: (arm, margin [m], bound on cond(J) [-] (None: the arm's own), the verdicts that must occur)
CASES = [("paper-3r", 0.02, None, {"", "out of reach"}), ("paper-3r", 0.25, None, {"", "out of reach"}),
         ("paper-3r", 0.02, 4.0, {"", "out of reach", "near-singular"}), ("ur5", 0.3, None, {"", "out of reach"}),
         ("ur5", 0.02, 6.0, {"", "near-singular"})]


@pytest.mark.parametrize(("name", "margin_m", "max_condition", "verdicts"), CASES)
def test_the_batched_margin_check_gives_every_point_the_verdict_of_the_one_by_one_check(
        name: str, margin_m: float, max_condition: float | None, verdicts: set[str], tmp_path: Path,
        rng: np.random.Generator) -> None:
    robot = robot_of(name, tmp_path)
    if max_condition is not None:  # a lower bound: near-singular verdicts among ordinary configurations
        robot.max_condition = max_condition
    qs = rng.uniform(-np.pi, np.pi, (POINTS, robot.n))
    qs[: POINTS // 4, 1:3] *= 0.05  # a quarter near the stretched (singular) elbow
    xs = np.array([robot.position(q) for q in qs])
    batched = _margin_failures(robot, xs, qs, margin_m)
    assert batched == [_margin_failure(robot, x, q, margin_m) for x, q in zip(xs, qs, strict=True)]
    assert verdicts <= set(batched)  # the cases are not vacuous


def test_the_batched_inverse_kinematics_is_the_one_by_one_solution(tmp_path: Path, rng: np.random.Generator) -> None:
    robot = robot_of("paper-3r", tmp_path)
    chain = Chain.of(robot.model, robot.ee_id)
    assert chain is not None
    seeds = rng.uniform(-2.0, 2.0, (50, 3))
    targets = np.array([robot.position(q) for q in seeds + rng.normal(0.0, 0.05, seeds.shape)])
    q_many, residual_many = _inverse_kinematics_many(chain, targets, seeds)
    for q_seed, x, q_b, r_b in zip(seeds, targets, q_many, residual_many, strict=True):
        q_one, r_one = inverse_kinematics(robot, x, q_seed)
        assert r_b < IK_TOLERANCE_M and r_one < IK_TOLERANCE_M
        np.testing.assert_allclose(q_b, q_one, rtol=0, atol=SOLUTION_TOL_RAD)


def _line(robot: Robot, q_start: np.ndarray, direction: np.ndarray, length_m: float, samples: int = 200
          ) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and a straight path [m] from the tip at ``q_start`` along ``direction`` for ``length_m``."""
    start = robot.position(q_start)
    unit = direction / np.linalg.norm(direction)
    return np.arange(samples) * 0.01, start + np.linspace(0.0, length_m, samples)[:, None] * unit


@pytest.mark.parametrize("case", ["inside", "out of reach", "joint limit", "singularity", "margin"])
def test_the_compiled_path_solve_refuses_where_and_why_the_one_by_one_solve_does(
        case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """check_path solves a 3-joint arm's path in one compiled call (Chain.ik_path) and tests its samples at once;
    second implementation: every sample solved and tested in turn on Pinocchio's kinematics (no Chain)."""
    robot = robot_of("paper-3r", tmp_path)
    q0 = np.array([0.3, 0.5, -0.8])
    reach = float(np.linalg.norm(robot.position(q0)))
    outward = robot.position(q0)  # from the base: out of the arm's reach
    length, margin = {"inside": (0.1, 0.0), "out of reach": (2.0 * reach, 0.0), "joint limit": (0.3, 0.0),
                      "singularity": (0.3, 0.0), "margin": (0.3, 0.02)}[case]
    if case == "joint limit":
        robot.q_upper_rad = np.array([0.45, np.pi, np.pi])
    if case == "singularity":
        robot.max_condition = 4.0
    direction = outward if case in ("out of reach", "singularity") else np.array([0.0, 1.0, 0.2])
    times, path = _line(robot, q0, direction, length)
    if case == "margin":
        robot.max_condition = 8.0
    compiled = check_path(robot, times, path, q0, margin_m=margin) if case == "inside" else \
        _check_margin(robot, times, path, q0, margin)
    monkeypatch.setattr(Chain, "of", classmethod(lambda cls, model, frame_id: None))
    one_by_one = check_path(robot, times, path, q0, margin_m=margin) if case == "inside" else \
        _check_margin(robot, times, path, q0, margin)
    if case == "inside":
        assert isinstance(compiled, np.ndarray) and compiled.shape == (len(times), 3)
        np.testing.assert_allclose(compiled, one_by_one, rtol=0, atol=SOLUTION_TOL_RAD)
    else:
        assert isinstance(compiled, str) and compiled == one_by_one
        expected = {"out of reach": "out of reach", "joint limit": "outside the joint limits",
                    "singularity": "near a singularity", "margin": "of the edge of the workspace"}[case]
        assert expected in compiled, compiled


def _check_margin(robot: Robot, times: np.ndarray, path: np.ndarray, q0: np.ndarray, margin: float) -> str:
    with pytest.raises(UnreachableTrajectoryError) as err:
        check_path(robot, times, path, q0, margin_m=margin)
    return str(err.value)
