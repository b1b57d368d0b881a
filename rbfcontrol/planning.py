"""A scenario's run, planned before it starts: the path to follow, its feasibility, the start state.

The physics and kinematics modules take plain objects; this one reads them off a :class:`Scenario`.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .errors import NotSquareError, ScenarioError
from .feasibility import SAMPLE_PERIOD_S, check_path, impedance_path, initial_configuration
from .impedance import contact_equilibrium
from .robot import Robot
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]


def plan(scenario: Scenario, robot: Robot) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
                                                     FloatArray]:
    """Feasibility before the run: the start state and the joint path along the impedance path.

    Returns ``(q0, dq0, x_d0, dx_d0, q_path, dq_path)``; raises UnreachableTrajectoryError."""
    if robot.n != 3:
        raise NotSquareError(f"the workspace controllers need a 3-joint arm; {robot.name!r} has {robot.n}")
    ref = scenario.trajectory
    xc0, vc0, _ = ref.evaluate(0.0)
    if scenario.start == "equilibrium" and scenario.wall is not None:
        x_d0, dx_d0 = contact_equilibrium(xc0, vc0, scenario.impedance, scenario.wall)
    else:  # the paper's verbatim x(0) = x_c(0)
        x_d0, dx_d0 = xc0.copy(), vc0.copy()
    seed = None
    if "ik_seed_deg" in scenario.robot:
        seed = np.radians(np.asarray(scenario.robot["ik_seed_deg"], dtype=float))
        if seed.shape != (robot.n,):
            raise ScenarioError(f"must hold {robot.n} angles (one per joint of {robot.name!r}), got {seed.size}",
                                source=scenario.source, key="robot.ik_seed_deg")
    q0 = initial_configuration(robot, x_d0, seed)
    times, path, vel = scenario_path(scenario)
    q_path = check_path(robot, times, path, q0)
    dq_path = np.array([np.linalg.solve(robot.jacobian_unchecked(q), v) for q, v in zip(q_path, vel, strict=True)],
                       dtype=float)
    dq0 = np.asarray(np.linalg.solve(robot.jacobian_unchecked(q0), dx_d0), dtype=float)
    return q0, dq0, x_d0, dx_d0, q_path, dq_path


def reference_arrays(scenario: Scenario, times_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """x_c [m], ẋ_c [m/s], ẍ_c [m/s²] at ``times_s``, (N, 3) each."""
    return scenario.trajectory.evaluate_many(times_s)


def scenario_path(scenario: Scenario, sample_period_s: float = SAMPLE_PERIOD_S
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Times [s], positions [m] and velocities [m/s] (N, 3) of the path the robot is to follow: the
    quasi-static impedance path against the wall, or the reference itself without one."""
    if scenario.wall is not None:
        return impedance_path(scenario.trajectory, scenario.impedance, scenario.wall, scenario.duration_s,
                              sample_period_s)
    times = np.arange(0.0, scenario.duration_s + 1e-12, sample_period_s)
    pos, vel, _ = reference_arrays(scenario, times)
    return times, pos, vel
