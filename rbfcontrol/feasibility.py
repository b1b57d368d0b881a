"""Inverse kinematics and the feasibility of a reference before any simulation.

The robot follows the impedance trajectory x_d, which equals the reference x_c out of contact and its
quasi-static contact equilibrium against the wall inside (:func:`contact_equilibrium`). That path is
sampled, solved by damped least squares continued from sample to sample, and refused with the time
at which it leaves the reachable workspace, breaks a joint limit or nears a singularity.
"""

from __future__ import annotations

import itertools

import numpy as np
import numpy.typing as npt

from .errors import NotSquareError, SingularityError, UnreachableTrajectoryError
from .impedance import ImpedanceModel, Wall, contact_equilibrium
from .robot import Robot
from .scenario import Scenario
from .trajectories import Spiral

FloatArray = npt.NDArray[np.float64]
IK_TOLERANCE_M = 1e-10  # [m] position residual accepted as solved
IK_DAMPING = 1e-6  # [m²] damping λ² of the least-squares step (J Jᵀ + λ² I)
IK_ITERATIONS = 100
SAMPLE_PERIOD_S = 0.01  # [s] the path is checked at 100 Hz


def inverse_kinematics(robot: Robot, x_m: FloatArray, seed_rad: FloatArray) -> tuple[FloatArray, float]:
    """Joint angles [rad] that put the end effector at ``x_m`` [m], from ``seed_rad``, and the final
    residual [m]. Damped least squares (Levenberg-Marquardt) with a step cap of 0.5 rad."""
    q = np.array(seed_rad, dtype=float)
    residual = np.inf
    for _ in range(IK_ITERATIONS):
        err = x_m - robot.position_unchecked(q)
        residual = float(np.linalg.norm(err))
        if residual < IK_TOLERANCE_M:
            break
        jac = robot.jacobian_unchecked(q)
        step = jac.T @ np.linalg.solve(jac @ jac.T + IK_DAMPING * np.eye(3), err)
        norm = float(np.linalg.norm(step))
        q = q + (step * (0.5 / norm) if norm > 0.5 else step)
    return q, residual


def initial_configuration(robot: Robot, x_m: FloatArray, seed_rad: FloatArray | None = None) -> FloatArray:
    """A configuration reaching ``x_m``: from ``seed_rad`` if given, else the best-conditioned solution
    over a coarse grid of seeds (deterministic), within the joint limits."""
    seeds = [np.asarray(seed_rad, dtype=float)] if seed_rad is not None else [
        np.array(s) for s in itertools.product(*[np.linspace(-2.5, 2.5, 5)] * robot.n)]
    best, best_cond = None, np.inf
    for seed in seeds:
        q, residual = inverse_kinematics(robot, x_m, seed)
        if residual > 1e-8 or not _within_limits(robot, q):
            continue
        cond = float(np.linalg.cond(robot.jacobian_unchecked(q)))
        if cond < best_cond:
            best, best_cond = q, cond
    if best is None:
        raise UnreachableTrajectoryError(f"at t = 0.00 s no joint configuration reaches the start point "
                                         f"{np.round(x_m, 4).tolist()} m within the joint limits", time_s=0.0)
    return best


def _within_limits(robot: Robot, q: FloatArray) -> bool:
    return bool(np.all(q >= robot.q_lower_rad - 1e-9) and np.all(q <= robot.q_upper_rad + 1e-9))


def impedance_path(reference: Spiral, model: ImpedanceModel, wall: Wall, duration_s: float,
                   sample_period_s: float = SAMPLE_PERIOD_S) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Times [s] and the quasi-static impedance path x_d [m], ẋ_d [m/s] sampled over the run."""
    times = np.arange(0.0, duration_s + 1e-12, sample_period_s)
    xs, vs = [], []
    for t in times:
        xc, vc, _ = reference.evaluate(float(t))
        xd, vd = contact_equilibrium(xc, vc, model, wall)
        xs.append(xd)
        vs.append(vd)
    return times, np.array(xs), np.array(vs)


def check_path(robot: Robot, times_s: FloatArray, path_m: FloatArray, q0_rad: FloatArray
               ) -> FloatArray:
    """Solve IK along ``path_m`` (continuation from ``q0_rad``); return the joint path (N, n).

    Raises:
        UnreachableTrajectoryError: naming the first time [s] at which the path is out of reach,
            outside the joint limits, or at a Jacobian condition number above ``robot.max_condition``.
    """
    q = np.array(q0_rad, dtype=float)
    out = np.empty((len(times_s), robot.n))
    for i, (t, x) in enumerate(zip(times_s, path_m, strict=True)):
        q, residual = inverse_kinematics(robot, x, q)
        where = f"at t = {t:.2f} s the path point {np.round(x, 4).tolist()} m"
        if residual > 1e-6:
            raise UnreachableTrajectoryError(f"{where} is out of reach (IK residual {residual:.3g} m)",
                                             time_s=float(t))
        if not _within_limits(robot, q):
            raise UnreachableTrajectoryError(f"{where} needs joint angles {np.round(q, 3).tolist()} rad "
                                             "outside the joint limits", time_s=float(t))
        cond = float(np.linalg.cond(robot.jacobian_unchecked(q)))
        if not cond <= robot.max_condition:
            raise UnreachableTrajectoryError(
                f"{where} is near a singularity (Jacobian condition number {cond:.3g} > "
                f"{robot.max_condition:g})", time_s=float(t)) from SingularityError("", condition_number=cond)
        out[i] = q
    return out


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
