"""Pinocchio's true workspace matrices D_x, C_x, G_x at many joint states at once: for the ``exact`` controller
of a batch, the learned-vs-true log of every run (after it), and the held-out learning errors of rbf runs
(:func:`rbfcontrol.sim.heldout.heldout_states_many`).

Pinocchio's Python API computes the joint-space D, C, G one state a call (crba, computeCoriolisMatrix,
computeGeneralizedGravity: a few µs each from Python); its parallel algorithms cover RNEA, so the three come
from one ``rneaInParallel`` call over 1 + 3n columns per state, RNEA(q, q̇, q̈) = D q̈ + C(q, q̇) q̇ + G:

- ``G = RNEA(q, 0, 0)``, and ``D eₖ = RNEA(q, 0, eₖ) − G`` (k = 1..n);
- ``C eₖ = (RNEA(q, q̇ + eₖ, 0) − RNEA(q, q̇ − eₖ, 0)) / 4``: with Christoffel symbols (the C of
  ``computeCoriolisMatrix``, ``Ḋ − 2C`` skew), ``h(v) = C(q, v) v = B(v, v)`` for the bilinear form B symmetric in
  its two arguments and ``C(q, v) eₖ = B(v, eₖ)``, which polarization gives from two values of h.

J and J̇ come from the batched kinematics (:mod:`rbfcontrol.model.chain`); the operational-space kernel
(:mod:`rbfcontrol.model.operational`) does the rest, as for one state. ``tests/test_batch_kinematics.py`` checks
the result against :meth:`rbfcontrol.model.robot.Robot.operational_space` state by state.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..compiled import kernel
from .chain import Chain
from .kernels import operational_space
from .robot import Robot

FloatArray = npt.NDArray[np.float64]
CHUNK_STATES = 1024  # states per rneaInParallel call after a run (bounds the scratch arrays)


@kernel("void(f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:, :])")
def rnea_columns(q, dq, q_cols, v_cols, a_cols):
    """The 1 + 3n RNEA inputs of each state (module docstring), state s in rows s (1 + 3n) onwards."""
    n = q.shape[1]
    per = 1 + 3 * n
    for s in range(q.shape[0]):
        base = s * per
        for c in range(per):
            for i in range(n):
                q_cols[base + c, i] = q[s, i]
                v_cols[base + c, i] = 0.0
                a_cols[base + c, i] = 0.0
        for k in range(n):
            a_cols[base + 1 + k, k] = 1.0
            for i in range(n):
                v_cols[base + 1 + n + k, i] = dq[s, i]
                v_cols[base + 1 + 2 * n + k, i] = dq[s, i]
            v_cols[base + 1 + n + k, k] += 1.0
            v_cols[base + 1 + 2 * n + k, k] -= 1.0


@kernel("void(f8[:, :], f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :, :], f8[:, :], f8[:])")
def workspace_from_rnea(tau_cols, jac, jdot, lam_out, mu_out, p_out, bound_out):
    """D, C, G of each state from its RNEA columns, then Λ_x, μ_x, p_x and the conditioning bound of J
    (:func:`rbfcontrol.model.kernels.operational_space`)."""
    n = tau_cols.shape[1]
    per = 1 + 3 * n
    mass, coriolis, gravity, jbar = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty((n, 3))
    for s in range(jac.shape[0]):
        base = s * per
        for i in range(n):
            gravity[i] = tau_cols[base, i]
        for k in range(n):
            for i in range(n):
                mass[i, k] = tau_cols[base + 1 + k, i] - gravity[i]
                coriolis[i, k] = 0.25 * (tau_cols[base + 1 + n + k, i] - tau_cols[base + 1 + 2 * n + k, i])
        bound_out[s] = operational_space(mass, coriolis, gravity, jac[s], jdot[s], lam_out[s], mu_out[s], p_out[s],
                                         jbar)


class TrueMatrices:
    """Pinocchio's D_x, C_x, G_x at many states of one arm (module docstring); ``threads`` of
    ``rneaInParallel`` (1: the sweep runs one worker process per core)."""

    def __init__(self, robot: Robot, chain: Chain, threads: int = 1) -> None:
        self.chain, self.n, self.threads = chain, robot.n, threads
        self.pool = pin.ModelPool(robot.model, threads)

    def workspace(self, q_rad: FloatArray, dq_rad_s: FloatArray, jac: FloatArray | None = None,
                  jdot: FloatArray | None = None) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """D_x [kg] (S, 3, 3), C_x [kg/s] (S, 3, 3), G_x [N] (S, 3) at the states q [rad], q̇ [rad/s] (S, n), and
        the bound on cond(J) of each (inf where J D⁻¹ Jᵀ is singular). J and J̇ (S, 3, n), if given, are theirs."""
        count = len(q_rad)
        lam, mu, p, bound = np.empty((count, 3, 3)), np.empty((count, 3, 3)), np.empty((count, 3)), np.empty(count)
        for start in range(0, count, CHUNK_STATES):
            part = slice(start, min(count, start + CHUNK_STATES))
            q, dq = np.ascontiguousarray(q_rad[part]), np.ascontiguousarray(dq_rad_s[part])
            if jac is None or jdot is None:
                _, jac_part, jdot_part = self.chain.kinematics(q, dq)
                assert jdot_part is not None
            else:
                jac_part, jdot_part = np.ascontiguousarray(jac[part]), np.ascontiguousarray(jdot[part])
            cols = len(q) * (1 + 3 * self.n)
            q_cols, v_cols, a_cols, tau_cols = (np.empty((cols, self.n)) for _ in range(4))
            rnea_columns(q, dq, q_cols, v_cols, a_cols)
            pin.rneaInParallel(self.threads, self.pool, q_cols.T, v_cols.T, a_cols.T, tau_cols.T)
            workspace_from_rnea(tau_cols, jac_part, jdot_part, lam[part], mu[part], p[part], bound[part])
        return lam, mu, p, bound
