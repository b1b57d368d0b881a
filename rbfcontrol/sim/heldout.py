"""Honest learning errors: the learned D̂_x, Ĉ_x, Ĝ_x against Pinocchio's on states the run did not visit
exactly, by one fixed protocol (cheap enough for every rbf run).

**Protocol.** ``HELDOUT_COUNT`` = 1000 states, each a logged joint state drawn (seeded) from the last five
sixths of the run, moved uniformly by up to ``Q_SPREAD_RAD`` = 0.03 rad per joint and ``DQ_SPREAD_RAD_S`` =
0.1 rad/s per rate, kept when cond(J) ≤ ``MAX_CONDITION`` = 40 (near the rim of the reach ‖D_x‖ is in the
thousands and would dominate any relative error); no inverse kinematics. At each, the relative Frobenius
errors ‖M̂ − M‖/‖M‖ of D_x, G_x, C_x, and of the product C_x ẋ with ẋ = J q̇ (the part of C_x that the
dynamics, and so the data, reveal); summarised by the median and the 90th percentile.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from ..errors import SingularityError
from ..model.robot import Robot
from ..model.true_matrices import TrueMatrices

FloatArray = npt.NDArray[np.float64]
HELDOUT_COUNT = 1000
Q_SPREAD_RAD = 0.03
DQ_SPREAD_RAD_S = 0.1
MAX_CONDITION = 40.0
SKIPPED_FRACTION = 1.0 / 6.0  # [-] the first sixth of the run (the transient) is not sampled
MAX_DRAWS = 20  # [-] draws per state kept, at most
DRAW_BLOCK = 1024  # [-] states drawn at a time (heldout_candidates)
QUANTITIES = ("Dx", "Gx", "Cx", "Cx_dx")


@dataclass(frozen=True)
class States:
    """Joint states q [rad], q̇ [rad/s] (N, n) and Pinocchio's D_x [kg], C_x [kg/s] (N, 3, 3), G_x [N] (N, 3)
    and ẋ = J q̇ [m/s] (N, 3) there."""

    q: FloatArray
    dq: FloatArray
    dx: FloatArray
    cx: FloatArray
    gx: FloatArray
    xdot: FloatArray

    def __len__(self) -> int:
        return len(self.q)


def heldout_states(robot: Robot, q_log: FloatArray, dq_log: FloatArray, *, seed: int,
                   count: int = HELDOUT_COUNT) -> States:
    """The protocol's states (module docstring) around a run's logged joint states (N, n)."""
    rows: list[tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]] = []
    for q_block, dq_block in heldout_candidates(q_log, dq_log, robot.n, seed=seed, count=count):
        for q, dq in zip(q_block, dq_block, strict=True):
            if len(rows) == count:
                return _stack(rows, robot.n)
            jac = robot.jacobian_unchecked(q)
            if not float(np.linalg.cond(jac)) <= MAX_CONDITION:
                continue
            try:
                ops = robot.operational_space_unchecked(q, dq, jac)
            except SingularityError:
                continue
            rows.append((q, dq, ops.lam, ops.mu, ops.p, jac @ dq))
    return _stack(rows, robot.n)


def heldout_candidates(q_log: FloatArray, dq_log: FloatArray, n: int, *, seed: int, count: int = HELDOUT_COUNT
                       ) -> Iterator[tuple[FloatArray, FloatArray]]:
    """The protocol's draws (module docstring), in order, before any is kept or refused: blocks of
    :data:`DRAW_BLOCK` states (q (m, n) [rad], q̇ (m, n) [rad/s]) moved off the logged states, at most
    ``MAX_DRAWS × count`` in all, none if the log is too short. Each block draws its logged states, then its
    offsets in q, then in q̇, so the draws do not depend on how many of them a caller uses."""
    rng = np.random.default_rng(seed)
    first = int(len(q_log) * SKIPPED_FRACTION)
    if len(q_log) - first < 1:
        return
    left = MAX_DRAWS * count
    while left > 0:
        size = min(DRAW_BLOCK, left)
        left -= size
        k = rng.integers(first, len(q_log), size)
        q = q_log[k] + rng.uniform(-Q_SPREAD_RAD, Q_SPREAD_RAD, (size, n))
        yield q, dq_log[k] + rng.uniform(-DQ_SPREAD_RAD_S, DQ_SPREAD_RAD_S, (size, n))


def _stack(rows: Sequence[tuple[FloatArray, ...]], n: int) -> States:
    if not rows:
        return States(np.zeros((0, n)), np.zeros((0, n)), np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)),
                      np.zeros((0, 3)))
    return States(*(np.array(column) for column in zip(*rows, strict=True)))


class Estimate(Protocol):
    """What an adaptive controller says D_x, C_x, G_x are: the rbf networks, or the parametric controller's θ̂
    (:class:`rbfcontrol.control.parametric.ParameterModel`)."""

    def matrices(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """D_x (N, 3, 3), C_x (N, 3, 3), G_x (N, 3) at the states (N, n)."""
        ...


def relative_errors(networks: Estimate, states: States) -> dict[str, FloatArray]:
    """Per-state relative errors (N,) of D_x, G_x, C_x and C_x ẋ (module docstring)."""
    d_hat, c_hat, g_hat = networks.matrices(states.q, states.dq)
    c_dx, c_dx_hat = np.einsum("nkj,nj->nk", states.cx, states.xdot), np.einsum("nkj,nj->nk", c_hat, states.xdot)

    def rel(est: FloatArray, true: FloatArray, axes: tuple[int, ...]) -> FloatArray:
        return np.sqrt(np.sum((est - true) ** 2, axis=axes)) / np.maximum(np.sqrt(np.sum(true**2, axis=axes)), 1e-12)

    return {"Dx": rel(d_hat, states.dx, (1, 2)), "Gx": rel(g_hat, states.gx, (1,)), "Cx": rel(c_hat, states.cx, (1, 2)),
            "Cx_dx": rel(c_dx_hat, c_dx, (1,))}


def summary(errors: dict[str, FloatArray], prefix: str) -> dict[str, float | None]:
    """``{prefix}_rel_err_{Q}`` (median) and ``..._p90`` for each quantity; None without states."""
    out: dict[str, float | None] = {}
    for name in QUANTITIES:
        values = errors.get(name, np.zeros(0))
        out[f"{prefix}_rel_err_{name}"] = float(np.median(values)) if values.size else None
        out[f"{prefix}_rel_err_{name}_p90"] = float(np.percentile(values, 90)) if values.size else None
    return out


def heldout_states_many(truth: TrueMatrices, max_condition: float, q_log: FloatArray, dq_log: FloatArray, *,
                        seed: int, count: int) -> States:
    """:func:`rbfcontrol.sim.heldout.heldout_states` (the same draws, kept by the same rules, in the same order)
    with the states evaluated in blocks: J, cond(J) and the true matrices of a block in a few calls."""
    n = truth.n
    kept: list[tuple[FloatArray, ...]] = []
    need = count
    for q_block, dq_block in heldout_candidates(q_log, dq_log, n, seed=seed, count=count):
        _, jac, jdot = truth.chain.kinematics(q_block, dq_block)
        assert jdot is not None
        cond = np.linalg.cond(jac)
        candidates = np.flatnonzero((cond <= MAX_CONDITION) & (cond <= max_condition))
        while need > 0 and candidates.size:  # the true matrices of as many as are still needed, in order
            take, candidates = candidates[:need], candidates[need:]
            lam, mu, p, bound = truth.workspace(q_block[take], dq_block[take], jac[take], jdot[take])
            good = np.isfinite(bound)
            take = take[good]
            xdot = np.einsum("sij,sj->si", jac[take], dq_block[take])
            kept.append((q_block[take], dq_block[take], lam[good], mu[good], p[good], xdot))
            need -= int(take.size)
        if need == 0:
            break
    if not kept:
        return States(np.zeros((0, n)), np.zeros((0, n)), np.zeros((0, 3, 3)), np.zeros((0, 3, 3)), np.zeros((0, 3)),
                      np.zeros((0, 3)))
    return States(*(np.concatenate(column) for column in zip(*kept, strict=True)))
