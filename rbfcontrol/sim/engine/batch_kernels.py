"""Compiled kernels of the batched closed loop (:mod:`rbfcontrol.sim.batch`): one control period of B
episodes in a few calls, each the single loop's kernels (:class:`rbfcontrol.sim.loop.ClosedLoop`, the controllers
of :mod:`rbfcontrol.control.controllers`) called per episode, and each episode's plant the single run's compiled
plant (``plant_step.cpp``), so that an episode of a batch and its single run agree to round-off.

Per-episode gains, wall, impedance model and sensor noise are the columns of one parameter table (the
constants below). Episodes whose run stopped (``active[b] = 0``) are skipped by the control and adaptation
kernels. Explicit signatures: from the compiled library, or numba's cache, at import (:mod:`rbfcontrol.compiled`).
"""

from __future__ import annotations

import math

import numpy as np

from ...compiled import kernel, using_library
from ...control.kernels import (
    adapt_weights,
    adapts,
    control_law,
    impedance_advance,
    impedance_outputs,
    model_force,
    rbf_control_step,
    sum_of_squares,
    tracking,
    wall_push,
)
from ...model.chain import chain_one
from ...model.kernels import inverse_3x3, joint_torque, task_velocity
from ..guards import MAX_ERROR_M, MAX_JOINT_RATE_RAD_S, MAX_WEIGHT_NORM

if not using_library():  # numba compiles here (the library's builder, jit mode): the calls into the C++ plant
    from .native_call import call_step

# columns of the parameter table: Λ [1/s], K [N s/m], k_s [N], φ [m/s]; Γ, M, N, σ [1/s], projection, dead zone
# [m/s]; the wall's K_e [N/m] (0: none), position [m] and normal (3); 1/M_m [1/kg], B_m [N s/m], K_m [N/m];
# the impedance model's Φ (2×2, row-major) and Γ (2,) over dt; the sensor's σ [N]; the bound on cond(J) [-]
LAMBDA, K_GAIN, K_S, BOUNDARY, GAMMA, M_GAIN, N_GAIN, SIGMA, PROJECTION, DEAD_ZONE = range(10)
WALL_K, WALL_P, WALL_N, INV_M, B_M, K_M, PHI, GAM, NOISE_STD, MAX_COND = 10, 11, 12, 15, 16, 17, 18, 22, 24, 25
N_PARAMS = 26
PD, EXACT, RBF = 0, 1, 2  # controller kinds
# what stopped an episode at a control instant (flags, checked in this order as the single loop does)
SINGULAR, WEIGHTS, GUARD = 1, 2, 4
# rows of the vector log (V, B, steps, 3) and of the matrix log (M, B, steps, 3, 3)
X_D, X, F_E, F_E_MEASURED, F_X, Q, DQ, TAU, G_TRUE, G_HAT = range(10)
D_TRUE, C_TRUE, D_HAT, C_HAT = range(4)

_CONTROL = ("i8(i8, i8, f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:, :], i8[:], "
            "f8[:, :], f8[:, :], f8[:, :, :], f8[:, :, :], i8, f8[:, :, :], f8[:, :, :], f8[:, :], f8[:], "
            "f8[:, :, :], f8[:, :], f8[:, :, :], f8[:, :], f8[:, :, :, ::1], f8[:, :, :, ::1], f8[:, :, ::1], "
            "f8[:, :, :, ::1], f8[:, :, :, ::1], f8[:, :, ::1], i8, f8[:, :], f8[:, :], f8[:, :, :], f8[:], "
            "f8[:, :], f8[:, :, :, :], f8[:, :, :, :, :], f8[:, :], i8[:])")


@kernel(_CONTROL)
def batch_control(k, kind, place_rot, place_pos, axes, ee_pos, ref_x, ref_v, ref_a, par, active, q, dq, eps,
                  noise, noise_row, lam, mu, p, true_bound, cq, nbq, cz, nbz, wd, wc, wg, rd, rc, rg, c_form,
                  f_e_out, r_out, jac, bound_out, tau_out, vec_log, mat_log, wnorm_log, flags):
    """Steps 1-4 of the loop (:mod:`rbfcontrol.sim.loop`) at t_k for every active episode: x, J (chain), ẋ = J q̇,
    the wall's F_e (eq. 25) and the sensor's reading, the impedance model's x_d, ẋ_d, ẍ_d (eq. 16), the
    controller's F_x (eq. 21: ``pd``, ``exact`` with the true matrices ``lam, mu, p``, or ``rbf`` with its rates
    of eq. 23), τ = Jᵀ F_x (eq. 4, into ``tau_out``; 0 for a stopped episode), the log row, and the stop flags.
    Returns how many episodes are flagged."""
    count = q.shape[0]
    n = q.shape[1]
    work = np.empty((2 * n, 3))
    x, dx, f_true, f_e = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    x_d, dx_d, ddx_d = np.empty(3), np.empty(3), np.empty(3)
    e, r, dx_r, ddx_r, f_x, model = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    lq, lz = cq.shape[1], wc.shape[3]
    phi_q, phi_z, z, phi_cq = np.empty(lq), np.empty(lz), np.empty(2 * n), np.empty(cz.shape[1])
    jjt, jjt_inv = np.empty((3, 3)), np.empty((3, 3))
    flagged = 0
    for b in range(count):
        flags[b] = 0
        if active[b] == 0:
            tau_out[b, :] = 0.0
            continue
        pb = par[b]
        chain_one(place_rot, place_pos, axes, ee_pos, q[b], q[b], x, jac[b], jac[b], work, 1)
        jb = jac[b]
        task_velocity(jb, dq[b], dx)  # eq. (2)
        push = wall_push(pb[WALL_N:WALL_N + 3], pb[WALL_P], pb[WALL_K], x)  # eq. (25), then the sensor
        for i in range(3):
            f_true[i] = push * pb[WALL_N + i]
            f_e[i] = f_true[i] + noise[b, noise_row, i] if pb[NOISE_STD] > 0.0 else f_true[i]
        impedance_outputs(ref_x[k], ref_v[k], ref_a[k], eps[b], f_e, pb[INV_M], pb[B_M], pb[K_M], x_d, dx_d,
                          ddx_d)  # eq. (16) in the offset ε = x_c - x_d
        if kind == EXACT:
            bound_out[b] = true_bound[b]
        else:  # the bound of cond(J) the operational-space kernel returns, from J Jᵀ alone
            for i in range(3):
                for j in range(3):
                    jjt[i, j] = jb[i, 0] * jb[j, 0] + jb[i, 1] * jb[j, 1] + jb[i, 2] * jb[j, 2]
            if inverse_3x3(jjt, jjt_inv) == 0.0:
                bound_out[b] = np.inf
            else:
                norm, norm_inv = 0.0, 0.0
                for i in range(3):
                    for j in range(3):
                        norm += jjt[i, j] * jjt[i, j]
                        norm_inv += jjt_inv[i, j] * jjt_inv[i, j]
                bound_out[b] = math.sqrt(math.sqrt(norm * norm_inv))
        if kind == RBF:
            rbf_control_step(q[b], dq[b], x, dx, x_d, dx_d, ddx_d, f_e, pb[LAMBDA], pb[K_GAIN], pb[K_S], pb[BOUNDARY],
                             cq[b], nbq[b], cz[b], nbz[b], wd[b], wc[b], wg[b], pb[GAMMA], pb[M_GAIN], pb[N_GAIN],
                             phi_q, phi_z, z, f_x, r_out[b], mat_log[D_HAT, b, k], mat_log[C_HAT, b, k],
                             vec_log[G_HAT, b, k], rd[b], rc[b], rg[b], c_form, phi_cq)
        else:
            tracking(x_d, dx_d, ddx_d, x, dx, pb[LAMBDA], e, r, dx_r, ddx_r)  # eqs. (18)-(20)
            if kind == EXACT:  # eq. (21): the true matrices' model terms, or none (pd)
                model_force(lam[b], mu[b], p[b], ddx_r, dx_r, model)
            else:
                model[:] = 0.0
            control_law(model, f_e, r, pb[K_GAIN], pb[K_S], pb[BOUNDARY], f_x)
            for i in range(3):
                r_out[b, i] = r[i]
        if kind == EXACT:
            for i in range(3):
                vec_log[G_TRUE, b, k, i] = p[b, i]
                for j in range(3):
                    mat_log[D_TRUE, b, k, i, j] = lam[b, i, j]
                    mat_log[C_TRUE, b, k, i, j] = mu[b, i, j]
        joint_torque(jb, f_x, tau_out[b])  # eq. (4)
        for i in range(3):  # the row of the log
            vec_log[TAU, b, k, i] = tau_out[b, i]
            vec_log[X_D, b, k, i], vec_log[X, b, k, i], vec_log[F_X, b, k, i] = x_d[i], x[i], f_x[i]
            vec_log[F_E, b, k, i], vec_log[F_E_MEASURED, b, k, i] = f_true[i], f_e[i]
            vec_log[Q, b, k, i], vec_log[DQ, b, k, i] = q[b, i], dq[b, i]
            f_e_out[b, i] = f_e[i]
        if not bound_out[b] <= pb[MAX_COND]:
            flags[b] |= SINGULAR
        if kind == RBF:
            wnorm_log[b, k] = math.sqrt(sum_of_squares(wd[b].ravel()) + sum_of_squares(wc[b].ravel())
                                        + sum_of_squares(wg[b].ravel()))
            if not wnorm_log[b, k] < MAX_WEIGHT_NORM:
                flags[b] |= WEIGHTS
        rates = dq[b, 0] ** 2 + dq[b, 1] ** 2 + dq[b, 2] ** 2
        err = (x_d[0] - x[0]) ** 2 + (x_d[1] - x[1]) ** 2 + (x_d[2] - x[2]) ** 2
        size = q[b, 0] ** 2 + q[b, 1] ** 2 + q[b, 2] ** 2 + f_x[0] ** 2 + f_x[1] ** 2 + f_x[2] ** 2
        if not (rates < MAX_JOINT_RATE_RAD_S**2 and err < MAX_ERROR_M**2 and math.isfinite(size)):
            flags[b] |= GUARD
        if flags[b]:
            flagged += 1
    return flagged


@kernel("i8(i8, i8[::1], i8[::1], f8[:, ::1], f8[:, ::1], f8[:, ::1], f8, i8, i8)")
def plant_steps(step_fn, handles, active, q, dq, tau, h, substeps, integrator):
    """Step 5 for every running episode: its compiled plant (``plant_step.cpp``: the single run's, through the
    address ``step_fn`` of rbf_plant_step and the episode's plant ``handles[b]``) advances (q, q̇) in place by
    ``substeps`` steps of ``h`` [s] under τ held (RK4, ``integrator`` 0, or semi-implicit Euler, 1). Returns the
    first episode whose step failed (a C++ exception), or -1."""
    for b in range(q.shape[0]):
        if active[b] == 0:
            continue
        if call_step(step_fn, handles[b], q[b], dq[b], tau[b], h, substeps, integrator) != 0:
            return b
    return -1


_ADVANCE = ("void(i8, f8[:, :], i8[:], f8[:, :, :], f8[:, :], f8[:, :], f8[:, :, :, ::1], f8[:, :, :, ::1], "
            "f8[:, :, ::1], f8[:, :, :, ::1], f8[:, :, :, ::1], f8[:, :, ::1], f8)")


@kernel(_ADVANCE)
def batch_advance(kind, par, active, eps, f_e, r, wd, wc, wg, rd, rc, rg, dt):
    """Step 6 for every active episode: the impedance offset ``[ε, ε̇] ← Φ [ε, ε̇] + Γ F_e`` and, for ``rbf``,
    the weights by ``dt ×`` the rates of eq. (23) with σ-modification, dead zone and projection
    (:meth:`rbfcontrol.control.controllers.RBFAdaptiveController.advance`)."""
    phi, gam, eps_next = np.empty((2, 2)), np.empty(2), np.empty((2, 3))
    for b in range(eps.shape[0]):
        if active[b] == 0:
            continue
        pb = par[b]
        for i in range(4):
            phi[i // 2, i % 2] = pb[PHI + i]
        gam[0], gam[1] = pb[GAM], pb[GAM + 1]
        impedance_advance(phi, gam, eps[b], f_e[b], eps_next)  # eq. (16), exactly discretized
        eps[b, :, :] = eps_next
        if kind != RBF or not adapts(r[b], pb[DEAD_ZONE]):
            continue
        adapt_weights(wd[b].ravel(), rd[b].ravel(), pb[SIGMA], pb[PROJECTION], dt)  # eq. (23)
        adapt_weights(wc[b].ravel(), rc[b].ravel(), pb[SIGMA], pb[PROJECTION], dt)
        adapt_weights(wg[b].ravel(), rg[b].ravel(), pb[SIGMA], pb[PROJECTION], dt)
