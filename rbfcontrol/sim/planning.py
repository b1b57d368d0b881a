"""A run, planned before it starts: the path the arm is to follow, its feasibility, the start state.

The arm follows the impedance trajectory x_d: the reference x_c out of contact and, against a wall, its
quasi-static contact equilibrium (:func:`rbfcontrol.control.impedance.contact_equilibrium`). That path is
sampled at ``SAMPLE_PERIOD_S`` (100 Hz) and solved by inverse kinematics
(:func:`rbfcontrol.sim.feasibility.check_path`), which refuses it with the time at which it leaves the
reach, breaks a joint limit or nears a singularity. Everything here takes plain objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..control.environment import Wall
from ..control.impedance import ImpedanceModel, contact_equilibrium
from ..control.posture import null_space_part, posture_metric
from ..model.robot import Robot
from .feasibility import SAMPLE_PERIOD_S, check_path, impedance_path, initial_configuration
from .start_search import search_start
from .trajectories import Reference

FloatArray = npt.NDArray[np.float64]
START_MODES = ("equilibrium", "reference")


@dataclass(frozen=True)
class Path:
    """The path the end effector is to follow, sampled: times (N,) [s], positions x_d (N, 3) [m] and
    velocities ẋ_d (N, 3) [m/s]."""

    times_s: FloatArray
    x_m: FloatArray
    dx_m_s: FloatArray


@dataclass(frozen=True)
class Plan:
    """The start state and the joint path of a feasible run.

    Attributes:
        q0_rad, dq0_rad_s: joint state at t = 0 [rad], [rad/s] (n,).
        x_d0_m, dx_d0_m_s: impedance trajectory at t = 0 [m], [m/s] (3,).
        path: the task-space path (:class:`Path`).
        q_path_rad, dq_path_rad_s: its inverse kinematics (N, n) [rad], [rad/s].
        rest_rad: on a redundant arm (n > 3), the rest posture the inverse kinematics held the null space
            at (the posture task's, :mod:`rbfcontrol.control.posture`); None on 3 joints.
        rest_inertia_kg_m2: D(q_rest) (n×n) [kg m²], which shapes the posture task's gains and the metric of
            the inverse kinematics (:func:`rbfcontrol.control.posture.posture_metric`).
    """

    q0_rad: FloatArray
    dq0_rad_s: FloatArray
    x_d0_m: FloatArray
    dx_d0_m_s: FloatArray
    path: Path
    q_path_rad: FloatArray
    dq_path_rad_s: FloatArray
    rest_rad: FloatArray | None = None
    rest_inertia_kg_m2: FloatArray | None = None


def task_path(reference: Reference, wall: Wall | None, impedance: ImpedanceModel, duration_s: float,
              sample_period_s: float = SAMPLE_PERIOD_S) -> Path:
    """The path to follow over ``duration_s`` [s]: the quasi-static impedance path against the wall, or
    the reference itself without one."""
    if wall is not None:
        return Path(*impedance_path(reference, impedance, wall, duration_s, sample_period_s))
    times = np.arange(0.0, duration_s + 1e-12, sample_period_s)
    pos, vel, _ = reference.evaluate_many(times)
    return Path(times, pos, vel)


def start_point(reference: Reference, wall: Wall | None, impedance: ImpedanceModel, start: str = "equilibrium"
                ) -> tuple[FloatArray, FloatArray]:
    """x_d(0) [m] and ẋ_d(0) [m/s]: the quasi-static contact equilibrium (``equilibrium``), or the paper's
    verbatim x(0) = x_c(0) (``reference``)."""
    xc0, vc0, _ = reference.evaluate(0.0)
    if start == "equilibrium" and wall is not None:
        return contact_equilibrium(xc0, vc0, impedance, wall)
    return xc0.copy(), vc0.copy()


def plan(robot: Robot, reference: Reference, wall: Wall | None, impedance: ImpedanceModel, duration_s: float, *,
         start: str = "equilibrium", ik_seed_rad: FloatArray | None = None, rest_rad: FloatArray | None = None
         ) -> Plan:
    """Feasibility before the run: the start state and the joint path along :func:`task_path`.

    On a redundant arm the path's inverse kinematics holds the null space at the rest posture ``rest_rad``
    [rad] (default: the start configuration), as the posture task will. Without ``ik_seed_rad`` the start is
    chosen by the whole path (:func:`rbfcontrol.sim.start_search.search_start`): the best-conditioned start whose
    path keeps 5° inside the joint limits and cond(J) ≤ max_condition / 10.

    Raises:
        TooFewJointsError: the arm has fewer than 3 joints.
        UnreachableTrajectoryError: the path leaves the reach, a joint limit or the well-conditioned
            workspace, with the time at which it does; without a seed, no start keeps the path within the
            margins (the best one's excess, its time and the keys to change).
    """
    robot.require_task_joints()
    x_d0, dx_d0 = start_point(reference, wall, impedance, start)
    if ik_seed_rad is not None:  # the start given: planned from it alone, refused by the planner's own checks
        q0 = initial_configuration(robot, x_d0, ik_seed_rad)
        return _plan_from(robot, q0, x_d0, dx_d0, task_path(reference, wall, impedance, duration_s), rest_rad)[0]
    path = task_path(reference, wall, impedance, duration_s)
    return search_start(robot, x_d0, path.times_s, path.x_m, rest_rad, reference,
                        lambda q0: _plan_from(robot, q0, x_d0, dx_d0, path, rest_rad))


def _plan_from(robot: Robot, q0: FloatArray, x_d0: FloatArray, dx_d0: FloatArray, path: Path,
               rest_rad: FloatArray | None) -> tuple[Plan, FloatArray]:
    """The plan from the start ``q0`` [rad] along ``path``, and its joint path (N, n) [rad]."""
    rest = inertia = None
    if robot.n > 3:
        rest = q0.copy() if rest_rad is None else np.asarray(rest_rad, dtype=float)
        inertia = robot.mass_matrix_unchecked(rest)
    q_path = check_path(robot, path.times_s, path.x_m, q0, rest_rad=rest,
                        weight=None if inertia is None else posture_metric(inertia))
    dq_path = joint_velocities(robot, q_path, path.dx_m_s)
    dq0 = joint_velocity(robot, q0, dx_d0)
    return Plan(q0, dq0, x_d0, dx_d0, path, q_path, dq_path, rest, inertia), q_path


def posture_errors(robot: Robot, run_plan: Plan, t_s: FloatArray, q_rad: FloatArray) -> FloatArray:
    """The null-space posture error [rad] (N,) of a run's joint angles ``q_rad`` (N, n) at times ``t_s``:
    ``‖(I − J⁺ J)(q − q_plan(t))‖``, the part of the deviation from the planned configuration (the posture
    task's quasi-static equilibrium, linearly interpolated between the plan's samples) that does not move
    the end effector."""
    times = run_plan.path.times_s
    planned = np.column_stack([np.interp(t_s, times, column) for column in run_plan.q_path_rad.T])
    return np.array([float(np.linalg.norm(null_space_part(robot.jacobian_unchecked(q), q - q_star)))
                     for q, q_star in zip(q_rad, planned, strict=True)])


def joint_velocities(robot: Robot, q_rad: FloatArray, dx_m_s: FloatArray) -> FloatArray:
    """:func:`joint_velocity` at each of the states ``q_rad`` (N, n) [rad] for the rates ``dx_m_s`` (N, 3) [m/s],
    the solves all at once: (N, n) [rad/s] (LAPACK's solve on each, the bits of one call at a time)."""
    if not len(q_rad):
        return np.zeros((0, robot.n))
    jac = np.array([robot.jacobian_unchecked(q) for q in q_rad])  # (N, 3, n)
    dx = np.asarray(dx_m_s, dtype=float)[:, :, None]
    if robot.n == 3:
        return np.asarray(np.linalg.solve(jac, dx)[:, :, 0], dtype=float)
    jac_t = jac.transpose(0, 2, 1)
    return np.asarray((jac_t @ np.linalg.solve(jac @ jac_t, dx))[:, :, 0], dtype=float)


def joint_velocity(robot: Robot, q_rad: FloatArray, dx_m_s: FloatArray) -> FloatArray:
    """q̇ [rad/s] that moves the end effector at ``dx_m_s`` [m/s]: J⁻¹ ẋ on 3 joints, the least-norm J⁺ ẋ
    (no null-space motion) on more."""
    return joint_velocities(robot, np.asarray(q_rad, dtype=float)[None], np.asarray(dx_m_s, dtype=float)[None])[0]
