"""The start chosen by the whole path (:mod:`rbfcontrol.sim.start_search`, issue 34 item 1): without an IK seed the
planner keeps the best-conditioned start whose path stays 5° inside the joint limits and at cond(J) ≤
max_condition / 10, and refuses, saying by how much the best start misses, where none does.

References: each candidate start planned from its own seed (``plan(..., ik_seed_rad=q)``, the planner's old path),
its joint path's distance to the limits computed here from the limits; the paper's 3-joint arm with a joint limit
moved so that the elbow's usual family of starts comes 2.5° from it.
"""

from __future__ import annotations

import numpy as np
import pytest

from rbfcontrol.errors import UnreachableTrajectoryError
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.feasibility import initial_configuration
from rbfcontrol.sim.planning import Plan, plan, start_point
from rbfcontrol.sim.start_search import start_candidates

MARGIN_DEG = 5.0  # [deg] (issue 34)
#: [deg] joint 3's upper limit: the paper's usual start family sweeps joint 3 over [-104.4, -32.5] deg on its path
ELBOW_LIMIT_DEG = -30.0
SHORT_S = 2.0  # [s] the planned runs


def _paper(upper3_deg: float | None = None, lower3_deg: float | None = None) -> tuple[Scenario, Robot]:
    scenario = Scenario.load("paper")
    robot = make_robot(scenario)
    robot.q_lower_rad, robot.q_upper_rad = robot.q_lower_rad.copy(), robot.q_upper_rad.copy()
    if upper3_deg is not None:
        robot.q_upper_rad[2] = np.radians(upper3_deg)
    if lower3_deg is not None:
        robot.q_lower_rad[2] = np.radians(lower3_deg)
    return scenario, robot


def _plan(scenario: Scenario, robot: Robot, seed: np.ndarray | None = None, duration_s: float | None = None) -> Plan:
    return plan(robot, scenario.trajectory, scenario.wall, scenario.impedance, duration_s or scenario.duration_s,
                start=scenario.start, ik_seed_rad=seed)


def _room_deg(robot: Robot, q_path: np.ndarray) -> float:
    """The smallest distance [deg] of the joint path from a limit."""
    return float(np.degrees(np.min(np.minimum(q_path - robot.q_lower_rad, robot.q_upper_rad - q_path))))


def _first_start(scenario: Scenario, robot: Robot) -> np.ndarray:
    x0, _ = start_point(scenario.trajectory, scenario.wall, scenario.impedance, scenario.start)
    return start_candidates(robot, x0)[0]


def _old_start(scenario: Scenario, robot: Robot) -> np.ndarray:
    """The start the planner took before the search: initial_configuration's best-conditioned one."""
    x0, _ = start_point(scenario.trajectory, scenario.wall, scenario.impedance, scenario.start)
    return initial_configuration(robot, x0)


@pytest.mark.parametrize("name", ["paper", "panda-wall"])
def test_a_start_that_keeps_the_margins_plans_the_path_it_planned_before(name: str) -> None:
    """Without a seed, where the best-conditioned start keeps the margins (paper: 263 deg of room, panda-wall: 46),
    the plan is that start's, bit for bit, as a run seeded with it plans."""
    scenario = Scenario.load(name)
    robot = make_robot(scenario)
    old_start = _old_start(scenario, robot)
    searched, seeded = _plan(scenario, robot, duration_s=SHORT_S), _plan(scenario, robot, old_start, SHORT_S)
    assert _room_deg(robot, seeded.q_path_rad) >= MARGIN_DEG
    assert np.array_equal(searched.q0_rad, old_start)
    assert np.array_equal(searched.q_path_rad, seeded.q_path_rad)


def test_a_start_whose_path_nears_a_limit_is_passed_over_on_the_ur5() -> None:
    """ur5-wall without its seed: the best-conditioned start's path comes 1.8 deg from wrist 3's limit."""
    scenario = Scenario.load("ur5-wall")
    robot = make_robot(scenario)
    old_start = _old_start(scenario, robot)
    assert _room_deg(robot, _plan(scenario, robot, old_start, SHORT_S).q_path_rad) < MARGIN_DEG
    searched = _plan(scenario, robot, duration_s=SHORT_S)
    assert _room_deg(robot, searched.q_path_rad) >= MARGIN_DEG
    assert max(robot.condition_number(q) for q in searched.q_path_rad) <= robot.max_condition / 10


#: [m] ur5-excite's multisine amplitudes before they were chosen by the excitation figure: 1.2 × excite's on every
#: axis (the rows x, y, z of the 18 harmonics)
UR5_EXCITE_FIRST_AMPLITUDES_M = [
    [0.096012, 0.054864, 0.041148, 0.027432, 0.02052, 0.013716, *[0.0] * 12],
    [*[0.0] * 6, 0.15583, 0.12986, 0.077916, 0.051948, 0.031164, 0.020784, *[0.0] * 6],
    [*[0.0] * 12, 0.048588, 0.02916, 0.024288, 0.01458, 0.00972, 0.006804]]


def test_an_excitation_refused_from_the_best_conditioned_start_plans_from_another() -> None:
    """ur5-excite at its first amplitudes, without a seed: refused before the search (wrist 1 at 360.3 deg at
    t = 1.64 s), planned within the margins with it."""
    scenario = apply_overrides(Scenario.load("ur5-excite"), {"trajectory.amplitudes": UR5_EXCITE_FIRST_AMPLITUDES_M})
    robot = make_robot(scenario)
    with pytest.raises(UnreachableTrajectoryError, match=r"at t = 1.64 s .*wrist_1_joint\) at 360.3°"):
        _plan(scenario, robot, _old_start(scenario, robot), SHORT_S)
    assert _room_deg(robot, _plan(scenario, robot, duration_s=SHORT_S).q_path_rad) >= MARGIN_DEG


def test_the_search_skips_the_best_conditioned_start_whose_path_nears_a_limit() -> None:
    scenario, robot = _paper(upper3_deg=ELBOW_LIMIT_DEG)
    first = _first_start(scenario, robot)
    near = _plan(scenario, robot, first)  # what the planner took before: 2.5 deg from joint 3's limit
    assert _room_deg(robot, near.q_path_rad) == pytest.approx(2.5, abs=0.1)
    searched = _plan(scenario, robot)
    assert not np.allclose(searched.q0_rad, first)
    assert _room_deg(robot, searched.q_path_rad) >= MARGIN_DEG
    again = _plan(scenario, robot, searched.q0_rad)  # the chosen start's own seeded plan: the same path
    np.testing.assert_allclose(again.q_path_rad, searched.q_path_rad, rtol=0, atol=1e-9)


def test_no_start_within_the_margins_is_refused_with_the_best_ones_excess_joint_time_and_keys() -> None:
    scenario, robot = _paper(upper3_deg=ELBOW_LIMIT_DEG, lower3_deg=-110.0)  # every start: elbow family
    first = _first_start(scenario, robot)
    q3 = np.degrees(_plan(scenario, robot, first).q_path_rad[:, 2])
    times = _plan(scenario, robot, first).path.times_s
    past = MARGIN_DEG - min(ELBOW_LIMIT_DEG - q3.max(), q3.min() + 110.0)  # [deg] 2.5 deg past the margin
    with pytest.raises(UnreachableTrajectoryError) as info:
        _plan(scenario, robot)
    message = str(info.value)
    assert f"comes {past:.1f}° past the 5° margin of joint 'joint3''s limit at t = {times[np.argmax(q3)]:.2f} s" \
        in message
    assert info.value.time_s == pytest.approx(times[np.argmax(q3)])
    assert "change trajectory.center or trajectory.radius" in message and "robot.ik_seed_deg" in message


def test_a_path_past_the_condition_bound_is_refused_naming_the_bound() -> None:
    scenario, robot = _paper()
    robot.max_condition = 50.0  # the paper's path peaks at cond(J) = 8.3 > 50 / 10
    with pytest.raises(UnreachableTrajectoryError, match=r"reaches cond\(J\) = 8.31 > 5 \(robot.max_condition / 10\)"):
        _plan(scenario, robot, duration_s=2.0)
