"""The start configuration chosen by the whole path (issue 34, item 1).

Without an IK seed, the start is searched over the deterministic seeds of
:func:`rbfcontrol.sim.feasibility.initial_configuration`: each distinct start it reaches, best-conditioned first,
is screened along the path at ``SCREEN_EVERY``-th sample, and the first whose path stays ``JOINT_MARGIN_DEG`` inside
every joint limit and at cond(J) ≤ ``CONDITION_SHARE`` × ``robot.max_condition`` is planned in full (the planner's
own checks, then the margins again on every sample). The best-conditioned start, today's choice, is the first
tried: a run whose path it keeps within the margins plans as before. When no start does, the refusal says how far
the best one came outside (degrees past the margin, the joint, the time) and which scenario key to change.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

import numpy as np
import numpy.typing as npt

from ..control.posture import posture_metric
from ..errors import UnreachableTrajectoryError
from ..model.joint_limits import dof_joint_names
from ..model.robot import Robot
from .feasibility import REACH_M, _limit_excess, _seeds, _within_limits, inverse_kinematics
from .trajectories import MultiSine, Reference, Spiral

FloatArray = npt.NDArray[np.float64]
T = TypeVar("T")
JOINT_MARGIN_DEG = 5.0  # [deg] the path keeps this far inside every joint limit (issue 34)
CONDITION_SHARE = 0.1  # [-] and at cond(J) ≤ this share of robot.max_condition (issue 34: max_condition / 10)
SCREEN_EVERY = 10  # the screen solves every 10th sample of the path (10 Hz at the planner's 100 Hz)
DISTINCT_RAD = 1e-6  # [rad] two starts closer than this in every joint are the same start
START_REACHED_M = 1e-8  # [m] an IK residual of the start below this reaches it (initial_configuration's bound)


@dataclass(frozen=True)
class Shortfall:
    """How far a start's path comes outside the margins, at its worst.

    Attributes:
        past_margin_deg: the largest ``JOINT_MARGIN_DEG − room`` [deg] over the path and the joints (≤ 0: inside).
        joint, joint_time_s: the joint's name and the time [s] of that worst sample.
        condition, condition_time_s: the largest cond(J) [-] along the path, and its time [s].
        unreached_time_s: the time [s] at which the path left the reach (None: it did not).
    """

    past_margin_deg: float
    joint: str
    joint_time_s: float
    condition: float
    condition_time_s: float
    unreached_time_s: float | None = None

    def ok(self, bound: float) -> bool:
        return self.unreached_time_s is None and self.past_margin_deg <= 0.0 and self.condition <= bound

    def badness(self, bound: float) -> tuple[int, float]:
        """Ordering of the starts for the refusal: reaching the whole path first, then the larger excess of
        the two margins (degrees over the joint margin, decades over the condition bound, in margins)."""
        over_cond = math.log10(self.condition / bound) if self.condition > bound else 0.0
        return (0 if self.unreached_time_s is None else 1, max(self.past_margin_deg / JOINT_MARGIN_DEG, over_cond))


def start_candidates(robot: Robot, x_m: FloatArray) -> list[FloatArray]:
    """The distinct configurations within the joint limits that the seeds of ``initial_configuration`` reach
    ``x_m`` [m] from, best-conditioned first (the first is ``initial_configuration``'s own choice).

    Raises:
        UnreachableTrajectoryError: none reaches ``x_m`` within the limits (as ``initial_configuration``).
    """
    found: list[tuple[float, int, FloatArray]] = []
    nearest, nearest_excess = None, np.inf
    for index, seed in enumerate(_seeds(robot)):
        q, residual = inverse_kinematics(robot, x_m, seed)
        if residual > START_REACHED_M:
            continue
        if not _within_limits(robot, q):
            if (excess := _limit_excess(robot, q)) < nearest_excess:
                nearest, nearest_excess = q, excess
            continue
        found.append((float(np.linalg.cond(robot.jacobian_unchecked(q))), index, q))
    if not found:
        why = "" if nearest is None else ("; the solution that breaks them least has " +
                                          "; ".join(robot.limit_violations(nearest)))
        raise UnreachableTrajectoryError(f"at t = 0.00 s no joint configuration reaches the start point "
                                         f"{np.round(x_m, 4).tolist()} m within the joint limits{why}", time_s=0.0)
    distinct: list[FloatArray] = []
    for _, _, q in sorted(found, key=lambda item: (item[0], item[1])):  # stable: the first minimum first
        if not any(np.all(np.abs(q - other) < DISTINCT_RAD) for other in distinct):
            distinct.append(q)
    return distinct


def path_shortfall(robot: Robot, times_s: FloatArray, q_rad: FloatArray) -> Shortfall:
    """:class:`Shortfall` of the joint path ``q_rad`` (N, n) [rad] at ``times_s`` (N,) [s]."""
    room_deg = np.degrees(np.minimum(q_rad - robot.q_lower_rad, robot.q_upper_rad - q_rad))  # inf: no limit
    worst = np.unravel_index(int(np.argmin(room_deg)), room_deg.shape)
    conds = np.array([np.linalg.cond(robot.jacobian_unchecked(q)) for q in q_rad])
    at = int(np.argmax(conds))
    return Shortfall(JOINT_MARGIN_DEG - float(room_deg[worst]), dof_joint_names(robot.model)[int(worst[1])],
                     float(times_s[worst[0]]), float(conds[at]), float(times_s[at]))


def screen(robot: Robot, times_s: FloatArray, path_m: FloatArray, q0_rad: FloatArray,
           rest_rad: FloatArray | None, weight: FloatArray | None, stop_bound: float | None = None) -> Shortfall:
    """The path ``path_m`` (N, 3) [m] solved from ``q0_rad`` (continuation, the posture IK of the plan), and its
    :class:`Shortfall`; a sample out of reach stops the screen there, and with ``stop_bound`` (a bound on cond(J))
    so does the first sample outside the margins (its own shortfall then: a verdict, not the worst)."""
    q = np.array(q0_rad, dtype=float)
    solved: list[FloatArray] = []
    for i, (t, x) in enumerate(zip(times_s, path_m, strict=True)):
        q, residual = inverse_kinematics(robot, x, q, rest_rad, weight)
        if residual > REACH_M:
            partial = path_shortfall(robot, times_s[:i], np.array(solved)) if solved else None
            return Shortfall(partial.past_margin_deg if partial else 0.0, partial.joint if partial else "",
                             partial.joint_time_s if partial else 0.0, partial.condition if partial else math.inf,
                             partial.condition_time_s if partial else 0.0, float(t))
        solved.append(q)
        if stop_bound is not None and not (here := path_shortfall(robot, times_s[i:i + 1], q[None])).ok(stop_bound):
            return here
    return path_shortfall(robot, times_s, np.array(solved))


def posture_of(robot: Robot, q0_rad: FloatArray, rest_rad: FloatArray | None
               ) -> tuple[FloatArray | None, FloatArray | None]:
    """The rest posture [rad] and metric W [kg m²] the plan's inverse kinematics holds the null space with from the
    start ``q0_rad`` (the start itself without a rest given); (None, None) on 3 joints."""
    if robot.n <= 3:
        return None, None
    rest = np.array(q0_rad, dtype=float) if rest_rad is None else np.asarray(rest_rad, dtype=float)
    return rest, posture_metric(robot.mass_matrix_unchecked(rest))


def trajectory_keys(reference: Reference) -> str:
    """The scenario keys that size and place ``reference``."""
    if isinstance(reference, Spiral):
        return "trajectory.center or trajectory.radius"
    if isinstance(reference, MultiSine):
        return "trajectory.center or trajectory.amplitudes"
    return "the [trajectory] table"


def search_start(robot: Robot, x0_m: FloatArray, times_s: FloatArray, path_m: FloatArray, rest_rad: FloatArray | None,
                 reference: Reference, plan_from: Callable[[FloatArray], tuple[T, FloatArray]]) -> T:
    """The plan of the first start (of :func:`start_candidates` at ``x0_m`` [m]) whose path ``path_m`` (N, 3) [m]
    at ``times_s`` (N,) [s] keeps the margins.

    ``plan_from(q0)`` plans the run from ``q0`` (raising UnreachableTrajectoryError where the planner refuses) and
    returns the plan and its joint path (N, n) [rad] at ``times_s``.

    Raises:
        UnreachableTrajectoryError: no start keeps them: the best one's excess, its time, the keys to change.
    """
    bound = CONDITION_SHARE * robot.max_condition
    candidates = start_candidates(robot, x0_m)
    best: tuple[Shortfall, FloatArray, bool] | None = None  # the best start's shortfall, itself, at every sample
    for q0 in candidates:
        found = screen(robot, times_s[::SCREEN_EVERY], path_m[::SCREEN_EVERY], q0, *posture_of(robot, q0, rest_rad))
        every = False
        if found.ok(bound):
            try:
                result, q_path = plan_from(q0)
            except UnreachableTrajectoryError as err:
                found = Shortfall(found.past_margin_deg, found.joint, found.joint_time_s, found.condition,
                                  found.condition_time_s, err.time_s)
            else:
                found, every = path_shortfall(robot, times_s, q_path), True
                if found.ok(bound):
                    return result
        if best is None or found.badness(bound) < best[0].badness(bound):
            best = (found, q0, every)
    assert best is not None  # start_candidates returns at least one
    worst, q0, every = best
    if not every:  # the screen's verdict at every SCREEN_EVERY-th sample: the refusal's numbers at every sample
        worst = screen(robot, times_s, path_m, q0, *posture_of(robot, q0, rest_rad))
    raise UnreachableTrajectoryError(_refusal(robot, worst, bound, len(candidates), reference),
                                     time_s=_refusal_time(worst, bound))


def _refusal_time(best: Shortfall, bound: float) -> float:
    if best.unreached_time_s is not None:
        return best.unreached_time_s
    over_cond = math.log10(best.condition / bound) if best.condition > bound else 0.0
    return best.joint_time_s if best.past_margin_deg / JOINT_MARGIN_DEG >= over_cond else best.condition_time_s


def _refusal(robot: Robot, best: Shortfall, bound: float, count: int, reference: Reference) -> str:
    """The refusal's one line: what the best start's path misses by, where and when; the keys to change."""
    misses = []
    if best.unreached_time_s is not None:
        misses.append(f"leaves the reach at t = {best.unreached_time_s:.2f} s")
    if best.past_margin_deg > 0.0:
        room = JOINT_MARGIN_DEG - best.past_margin_deg  # [deg] from the limit: < 0 outside it
        misses.append(f"comes {best.past_margin_deg:.1f}° past the {JOINT_MARGIN_DEG:g}° margin of joint "
                      f"{best.joint!r}'s limit at t = {best.joint_time_s:.2f} s ("
                      + (f"{-room:.1f}° outside the limit)" if room < 0 else f"{room:.1f}° inside the limit)"))
    if best.condition > bound:
        misses.append(f"reaches cond(J) = {best.condition:.3g} > {bound:g} (robot.max_condition / "
                      f"{1 / CONDITION_SHARE:g}) at t = {best.condition_time_s:.2f} s")
    return (f"at t = {_refusal_time(best, bound):.2f} s no start configuration of {robot.name!r} ({count} tried) "
            f"keeps the path {JOINT_MARGIN_DEG:g}° inside the joint limits and at cond(J) ≤ {bound:g}: the best "
            f"one's path {' and '.join(misses)}; change {trajectory_keys(reference)} (`rbfcontrol fit-task` "
            f"proposes a task that fits the arm), or give robot.ik_seed_deg")
