"""Inverse kinematics and the feasibility of a reference before any simulation.

The robot follows the impedance trajectory x_d, which equals the reference x_c out of contact and its
quasi-static contact equilibrium against the wall inside (:func:`contact_equilibrium`). That path is
sampled, solved by damped least squares continued from sample to sample, and refused with the time
at which it leaves the reachable workspace, breaks a joint limit or nears a singularity.
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..control.environment import Wall
from ..control.impedance import ImpedanceModel, contact_equilibrium
from ..errors import UnreachableTrajectoryError
from ..model.robot import Robot
from .trajectories import Reference

if TYPE_CHECKING:
    from ..model.chain import Chain

FloatArray = npt.NDArray[np.float64]
IK_TOLERANCE_M = 1e-10  # [m] position residual accepted as solved
IK_DAMPING = 1e-6  # [m²] damping λ² of the least-squares step (J Jᵀ + λ² I)
IK_ITERATIONS = 100
REACH_M = 1e-6  # [m] a larger residual: the path point is out of reach
_DAMPING_3 = IK_DAMPING * np.eye(3)  # [m²] λ² I of the step
IK_POSTURE_ITERATIONS = 200  # Gauss-Newton steps of a redundant arm's posture-optimal IK
IK_POSTURE_TOLERANCE_RAD = 1e-8  # [rad] null-space step accepted as converged
#: a posture solve whose residual, after WANDER_AFTER steps, is above REACH_M and WANDER_RATIO × its best is
#: wandering off (inverse_kinematics): it stops and retries with half null-space steps. The built-in scenarios'
#: plans that never needed the retry are unchanged by it (checked bit for bit on ur5-wall, panda-wall, panda-real)
WANDER_AFTER, WANDER_RATIO = 20, 100.0
REDUNDANT_SEEDS = 32  # seeded random seeds (within the limits) for a redundant arm's start configuration
SAMPLE_PERIOD_S = 0.01  # [s] the path is checked at 100 Hz
#: [m] the path must stay this far from the edge of the well-conditioned workspace: the points at
#: ±TRACKING_MARGIN_M along J's weakest direction must be reachable with cond(J) within the bound too.
#: The built-in scenarios track to well under 1 cm; a path closer to a singularity than its tracking
#: error would be refused only midway through the run.
TRACKING_MARGIN_M = 0.02
MARGIN_EVERY = 2  # the margin is checked at every 2nd sample (2 IK solves a check), the skipped one on failure


def inverse_kinematics(robot: Robot, x_m: FloatArray, seed_rad: FloatArray, rest_rad: FloatArray | None = None,
                       weight: FloatArray | None = None, null_step: float = 1.0) -> tuple[FloatArray, float]:
    """Joint angles [rad] that put the end effector at ``x_m`` [m], from ``seed_rad``, and the final
    residual [m]. Damped least squares (Levenberg-Marquardt) with a step cap of 0.5 rad.

    On a redundant arm with a rest posture ``rest_rad``, the solution is instead the one nearest to it in
    the metric ``weight`` W (n×n, default I): the minimum of ``½ (q − q_rest)ᵀ W (q − q_rest)`` on the
    self-motion manifold, by Gauss-Newton steps ``δq = W⁻¹ Jᵀ (A + λ² I)⁻¹ e − (d − W⁻¹ Jᵀ A⁻¹ J d)`` with
    A = J W⁻¹ Jᵀ, d = q − q_rest and e the position error: a damped position step, and the W-orthogonal
    projection of −d on the null space of J (the damping biases the position step only). With the posture
    task's metric (:mod:`rbfcontrol.control.posture`) that is the configuration it holds quasi-statically
    (``W (q_rest − q)`` in the range of Jᵀ). Where a rest far from q makes the self-motion manifold's curvature
    matter, the full null-space step can overshoot and the iteration wander off (measured on panda-excite with
    its y amplitudes 1.5×: the residual grew from 3e-5 m to 7e-3 m over 400 steps at cond(J) = 2.6, where half
    steps converge to 1e-16 m in 50): a solve that would be refused (residual > ``REACH_M``) is retried from the
    seed with the null-space step scaled by ``null_step`` = 0.5, the same fixed point. A solve that succeeds
    the first time is unchanged."""
    q = np.array(seed_rad, dtype=float)
    residual = np.inf
    posture = rest_rad is not None and robot.n > 3
    w_inv = np.linalg.inv(weight) if posture and weight is not None else np.eye(robot.n)
    best = np.inf  # [m] the smallest residual so far
    for k in range(IK_POSTURE_ITERATIONS if posture else IK_ITERATIONS):
        x, jac = robot.position_and_jacobian_unchecked(q)
        err = x_m - x
        residual = math.sqrt(float(err @ err))  # = np.linalg.norm(err), without its per-call cost
        best = min(best, residual)
        if posture and null_step == 1.0 and k >= WANDER_AFTER and residual > max(REACH_M, WANDER_RATIO * best):
            break  # wandering off (docstring): retried below at once, not after all the iterations
        if posture:  # the position step (damped), plus the W-orthogonal null-space step to the optimum
            d = q - np.asarray(rest_rad)
            wj = w_inv @ jac.T
            a = jac @ wj
            null = d - wj @ np.linalg.solve(a, jac @ d)
            step = wj @ np.linalg.solve(a + _DAMPING_3, err) - (null if null_step == 1.0 else null_step * null)
            if residual < IK_TOLERANCE_M and float(np.linalg.norm(step)) < IK_POSTURE_TOLERANCE_RAD:
                break
        else:
            if residual < IK_TOLERANCE_M:
                break
            step = jac.T @ np.linalg.solve(jac @ jac.T + _DAMPING_3, err)
        norm = math.sqrt(float(step @ step))
        q = q + (step * (0.5 / norm) if norm > 0.5 else step)
    if posture and residual > REACH_M and null_step == 1.0:  # the full null-space step overshot: half steps
        return inverse_kinematics(robot, x_m, seed_rad, rest_rad, weight, null_step=0.5)
    return q, residual


def initial_configuration(robot: Robot, x_m: FloatArray, seed_rad: FloatArray | None = None) -> FloatArray:
    """A configuration reaching ``x_m``: from ``seed_rad`` if given, else the best-conditioned solution
    over a deterministic set of seeds within the joint limits (a grid of 5 values per joint on 3 joints;
    ``REDUNDANT_SEEDS`` seeded samples on more, where a grid would have 5ⁿ points)."""
    seeds = [np.asarray(seed_rad, dtype=float)] if seed_rad is not None else _seeds(robot)
    best, best_cond = None, np.inf
    nearest, nearest_excess = None, np.inf  # the reaching solution that breaks the limits least
    for seed in seeds:
        q, residual = inverse_kinematics(robot, x_m, seed)
        if residual > 1e-8:
            continue
        if not _within_limits(robot, q):
            excess = _limit_excess(robot, q)
            if excess < nearest_excess:
                nearest, nearest_excess = q, excess
            continue
        cond = float(np.linalg.cond(robot.jacobian_unchecked(q)))
        if cond < best_cond:
            best, best_cond = q, cond
    if best is None:
        why = "" if nearest is None else ("; the solution that breaks them least has " +
                                          "; ".join(robot.limit_violations(nearest)))
        raise UnreachableTrajectoryError(f"at t = 0.00 s no joint configuration reaches the start point "
                                         f"{np.round(x_m, 4).tolist()} m within the joint limits{why}", time_s=0.0)
    return best


def _seeds(robot: Robot) -> list[FloatArray]:
    if robot.n <= 3:
        return [np.array(s) for s in itertools.product(*[np.linspace(-2.5, 2.5, 5)] * robot.n)]
    low = np.where(np.isfinite(robot.q_lower_rad), robot.q_lower_rad, -np.pi)
    high = np.where(np.isfinite(robot.q_upper_rad), robot.q_upper_rad, np.pi)
    rng = np.random.default_rng(0)
    return [np.clip(np.zeros(robot.n), low, high), 0.5 * (low + high),
            *(rng.uniform(low, high) for _ in range(REDUNDANT_SEEDS))]


def _limit_excess(robot: Robot, q: FloatArray) -> float:
    """How far [rad] ``q`` is outside the joint limits, summed over the joints."""
    return float(np.sum(np.maximum(robot.q_lower_rad - q, 0.0) + np.maximum(q - robot.q_upper_rad, 0.0)))


def _within_limits(robot: Robot, q: FloatArray) -> bool:
    return bool(np.all(q >= robot.q_lower_rad - 1e-9) and np.all(q <= robot.q_upper_rad + 1e-9))


def impedance_path(reference: Reference, model: ImpedanceModel, wall: Wall, duration_s: float,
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


def check_path(robot: Robot, times_s: FloatArray, path_m: FloatArray, q0_rad: FloatArray,
               margin_m: float = TRACKING_MARGIN_M, rest_rad: FloatArray | None = None,
               weight: FloatArray | None = None) -> FloatArray:
    """Solve IK along ``path_m`` (continuation from ``q0_rad``); return the joint path (N, n).

    The path is solved first, sample after sample, up to the first sample it cannot take; then the margin
    is checked at every ``MARGIN_EVERY``-th sample before that one, all at once (:func:`_margin_failures`).
    The refusal is the earliest in time, as if each sample were checked in turn.

    Raises:
        UnreachableTrajectoryError: naming the first time [s] at which the path is out of reach,
            outside the joint limits, at a Jacobian condition number above ``robot.max_condition``, or
            closer than ``margin_m`` [m] to such a point along J's weakest direction.
    """
    from ..model.chain import Chain  # compiled kernels: loaded by the plan that uses them

    out = np.empty((len(times_s), robot.n))
    chain = Chain.of(robot.model, robot.ee_id) if rest_rad is None or robot.n <= 3 else None
    if chain is not None and len(times_s):  # the same damped steps, compiled (~30× faster than one by one)
        solved, residuals = chain.ik_path(path_m, q0_rad, tolerance_m=IK_TOLERANCE_M, damping_m2=IK_DAMPING,
                                          iterations=IK_ITERATIONS, give_up_m=REACH_M)
        reached, refused = _first_refusal(robot, chain, times_s, path_m, solved, residuals)
        out[:reached] = solved[:reached]
    else:
        q = np.array(q0_rad, dtype=float)
        refused, reached = None, len(times_s)
        for i, (t, x) in enumerate(zip(times_s, path_m, strict=True)):
            q, residual = inverse_kinematics(robot, x, q, rest_rad, weight)
            refused = _refusal(robot, float(t), x, q, residual)
            if refused is not None:
                reached = i
                break
            out[i] = q
    checks = [i for i in range(reached) if i % MARGIN_EVERY == 0 or i == len(times_s) - 1]
    for i, failed in zip(checks, _margin_failures(robot, path_m[checks], out[checks], margin_m), strict=True):
        if failed:  # the samples skipped since the last check: report the first that fails
            first = i
            for j in range(max(0, i - MARGIN_EVERY + 1), i):
                if earlier := _margin_failure(robot, path_m[j], out[j], margin_m):
                    first, failed = j, earlier
                    break
            raise UnreachableTrajectoryError(
                f"at t = {times_s[first]:.2f} s the path point {np.round(path_m[first], 4).tolist()} m is "
                f"within {margin_m * 100:g} cm of the edge of the workspace (a point that far along J's "
                f"weakest direction is {failed}): tracking errors would take the arm into a singularity",
                time_s=float(times_s[first]))
    if refused is not None:
        raise refused
    return out


def _first_refusal(robot: Robot, chain: Chain, times_s: FloatArray, path_m: FloatArray, q_rad: FloatArray,
                   residuals_m: FloatArray) -> tuple[int, UnreachableTrajectoryError | None]:
    """The first of the solved samples ``q_rad`` (k, n) that :func:`_refusal` refuses, and why (k and None if
    none): all of them tested at once, with a hair's margin, and the candidates, in order, by :func:`_refusal`."""
    sigma = np.linalg.svd(chain.kinematics(q_rad)[1], compute_uv=False)
    with np.errstate(divide="ignore", invalid="ignore"):
        near_singular = ~(sigma[:, 0] < sigma[:, -1] * robot.max_condition * (1.0 - 1e-9))
    slack = 1e-9 - 1e-12  # [rad] _within_limits' tolerance, less a hair
    outside = np.any((q_rad < robot.q_lower_rad - slack) | (q_rad > robot.q_upper_rad + slack), axis=1)
    for i in np.flatnonzero((residuals_m > REACH_M) | outside | near_singular):
        refused = _refusal(robot, float(times_s[i]), path_m[i], q_rad[i], float(residuals_m[i]))
        if refused is not None:
            return int(i), refused
    return len(q_rad), None


def _refusal(robot: Robot, t_s: float, x: FloatArray, q: FloatArray, residual: float
             ) -> UnreachableTrajectoryError | None:
    """Why the path point ``x`` [m] at ``t_s`` [s], solved as ``q`` with ``residual`` [m], cannot be taken."""
    where = f"at t = {t_s:.2f} s the path point {np.round(x, 4).tolist()} m"
    if residual > REACH_M:
        return UnreachableTrajectoryError(f"{where} is out of reach (IK residual {residual:.3g} m)", time_s=t_s)
    if not _within_limits(robot, q):
        return UnreachableTrajectoryError(f"{where} needs joint angles {np.round(q, 3).tolist()} rad outside "
                                          f"the joint limits: {'; '.join(robot.limit_violations(q))}", time_s=t_s)
    sigma = np.linalg.svd(robot.jacobian_unchecked(q), compute_uv=False)
    cond = float(sigma[0] / sigma[-1]) if sigma[-1] > 0 else float("inf")
    if not cond <= robot.max_condition:
        return UnreachableTrajectoryError(f"{where} is near a singularity (Jacobian condition number {cond:.3g} > "
                                          f"{robot.max_condition:g})", time_s=t_s)
    return None


def _margin_failures(robot: Robot, xs_m: FloatArray, qs_rad: FloatArray, margin_m: float) -> list[str]:
    """:func:`_margin_failure` at each point ``xs_m`` (B, 3) [m] solved as ``qs_rad`` (B, n): on a serial chain
    of revolute joints all at once, by :func:`_inverse_kinematics_many` on the chain's compiled kinematics (the
    same damped steps as :func:`inverse_kinematics`, so the same verdicts; ~20× faster than one by one)."""
    from ..model.chain import Chain

    chain = Chain.of(robot.model, robot.ee_id) if len(qs_rad) else None
    if chain is None:
        return [_margin_failure(robot, x, q, margin_m) for x, q in zip(xs_m, qs_rad, strict=True)]
    weakest = np.linalg.svd(chain.kinematics(qs_rad)[1])[0][:, :, -1]
    count = len(qs_rad)
    targets = np.concatenate((xs_m + margin_m * weakest, xs_m - margin_m * weakest))
    q_near, residual = _inverse_kinematics_many(chain, targets, np.concatenate((qs_rad, qs_rad)))
    singular = ~(np.linalg.cond(chain.kinematics(q_near)[1]) <= robot.max_condition)
    failures = []
    for b in range(count):
        verdict = ""
        for k in (b, b + count):  # the point along +weakest first, as _margin_failure
            if residual[k] > REACH_M or singular[k]:
                verdict = "out of reach" if residual[k] > REACH_M else "near-singular"
                break
        failures.append(verdict)
    return failures


def _inverse_kinematics_many(chain: Chain, targets_m: FloatArray, seeds_rad: FloatArray
                             ) -> tuple[FloatArray, FloatArray]:
    """:func:`inverse_kinematics` (no posture) of B targets (B, 3) [m] from B seeds (B, n) [rad] at once: each
    problem stops at its own tolerance, as it would alone. Returns the angles (B, n) and the residuals (B,) [m]."""
    q = np.array(seeds_rad, dtype=float)
    residual = np.full(len(q), np.inf)
    active = np.arange(len(q))
    for _ in range(IK_ITERATIONS):
        x, jac, _ = chain.kinematics(q[active])
        err = targets_m[active] - x
        res = np.sqrt(np.einsum("bi,bi->b", err, err))
        residual[active] = res
        going = ~(res < IK_TOLERANCE_M)
        active, jac, err = active[going], jac[going], err[going]
        if not len(active):
            break
        step = np.einsum("bji,bj->bi", jac, np.linalg.solve(jac @ jac.transpose(0, 2, 1) + _DAMPING_3,
                                                             err[:, :, None])[:, :, 0])
        norm = np.sqrt(np.einsum("bi,bi->b", step, step))
        q[active] += step * np.where(norm > 0.5, 0.5 / np.maximum(norm, 0.5), 1.0)[:, None]
    return q, residual


def _margin_failure(robot: Robot, x: FloatArray, q: FloatArray, margin_m: float) -> str:
    """"" if the points ``margin_m`` [m] either side of ``x`` along J's weakest direction are reachable
    with cond(J) within the bound, else what they are."""
    weakest = np.linalg.svd(robot.jacobian_unchecked(q))[0][:, -1]
    for sign in (1.0, -1.0):
        q_near, residual = inverse_kinematics(robot, x + sign * margin_m * weakest, q)
        if residual > REACH_M:
            return "out of reach"
        if not float(np.linalg.cond(robot.jacobian_unchecked(q_near))) <= robot.max_condition:
            return "near-singular"
    return ""
