"""The planner's margin check all at once (:func:`rbfcontrol.sim.feasibility._margin_failures`) against the same
check one point at a time on Pinocchio's kinematics (``_margin_failure``): the same verdict at every point, on
the paper's arm and on the UR5's six joints, with margins that leave every verdict ("", out of reach,
near-singular) represented; and the batched inverse kinematics against the one-by-one solution."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tables import robot_of

from rbfcontrol.model.chain import Chain
from rbfcontrol.sim.feasibility import (
    IK_TOLERANCE_M,
    _inverse_kinematics_many,
    _margin_failure,
    _margin_failures,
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
