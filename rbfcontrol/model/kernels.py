"""Compiled kernels of the operational-space (workspace) dynamics for a 3-D position task on an
arm of n >= 3 joints (:mod:`rbfcontrol.model.operational` gives the formulas and their sources).

Explicit signatures (float64 arrays of any layout: Pinocchio returns column-major and strided views): they
come from the compiled library, or numba's cache (:mod:`rbfcontrol.compiled`), when this module is imported.
They replace some 30-60 NumPy calls of 0.5-2 µs each on 3×n matrices with about a microsecond of compiled loops.
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import kernel


@kernel("f8(f8[:, :], f8[:, :])")
def inverse_3x3(a, out):
    """``out = a⁻¹`` for a 3×3 ``a`` by cofactors; returns det(a) (``out`` untouched when it is 0)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return 0.0
    inv_det = 1.0 / det
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv_det, c01 * inv_det, c02 * inv_det
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv_det
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv_det
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv_det
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv_det
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv_det
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv_det
    return det


_OSD_SIGNATURE = "f8(f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:], f8[:, :])"


@kernel(_OSD_SIGNATURE)
def operational_space(mass, coriolis, gravity, jac, jac_dot, lam_out, mu_out, p_out, jbar_out):
    """Λ_x = (J D⁻¹ Jᵀ)⁻¹, J̄ = D⁻¹ Jᵀ Λ_x, μ_x = J̄ᵀ C J̄ − Λ_x J̇ J̄, p_x = J̄ᵀ G (J: 3×n, D: n×n).

    D⁻¹ Jᵀ comes from a Cholesky factorisation of D (symmetric positive definite). Returns
    ``sqrt(‖J Jᵀ‖_F ‖(J Jᵀ)⁻¹‖_F)``, an upper bound of the 2-norm condition number of J (inf when J Jᵀ or
    J D⁻¹ Jᵀ is singular or D is not positive definite; the outputs are then not to be used).
    """
    n = mass.shape[0]
    low = np.zeros((n, n))  # D = L Lᵀ
    for i in range(n):
        for j in range(i + 1):
            acc = mass[i, j]
            for k in range(j):
                acc -= low[i, k] * low[j, k]
            if i == j:
                if acc <= 0.0:
                    return np.inf
                low[i, i] = math.sqrt(acc)
            else:
                low[i, j] = acc / low[j, j]
    y = np.empty((n, 3))  # D⁻¹ Jᵀ: L w = Jᵀ, then Lᵀ y = w
    for c in range(3):
        for i in range(n):
            acc = jac[c, i]
            for k in range(i):
                acc -= low[i, k] * y[k, c]
            y[i, c] = acc / low[i, i]
        for i in range(n - 1, -1, -1):
            acc = y[i, c]
            for k in range(i + 1, n):
                acc -= low[k, i] * y[k, c]
            y[i, c] = acc / low[i, i]
    a = np.empty((3, 3))  # J D⁻¹ Jᵀ, symmetric
    jjt = np.empty((3, 3))  # J Jᵀ, for the condition number of J
    for r in range(3):
        for c in range(3):
            acc = 0.0
            acc_j = 0.0
            for k in range(n):
                acc += jac[r, k] * y[k, c]
                acc_j += jac[r, k] * jac[c, k]
            a[r, c] = acc
            jjt[r, c] = acc_j
    jjt_inv = np.empty((3, 3))
    if inverse_3x3(a, lam_out) == 0.0 or inverse_3x3(jjt, jjt_inv) == 0.0:
        return np.inf
    for i in range(n):  # J̄ = D⁻¹ Jᵀ Λ_x (n×3)
        for c in range(3):
            acc = 0.0
            for k in range(3):
                acc += y[i, k] * lam_out[k, c]
            jbar_out[i, c] = acc
    cj = np.empty((n, 3))  # C J̄
    for i in range(n):
        for c in range(3):
            acc = 0.0
            for k in range(n):
                acc += coriolis[i, k] * jbar_out[k, c]
            cj[i, c] = acc
    jdj = np.empty((3, 3))  # J̇ J̄
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(n):
                acc += jac_dot[r, k] * jbar_out[k, c]
            jdj[r, c] = acc
    for r in range(3):
        acc_g = 0.0
        for k in range(n):
            acc_g += jbar_out[k, r] * gravity[k]
        p_out[r] = acc_g  # p_x = J̄ᵀ G
        for c in range(3):
            acc = 0.0
            for k in range(n):
                acc += jbar_out[k, r] * cj[k, c]
            for k in range(3):
                acc -= lam_out[r, k] * jdj[k, c]
            mu_out[r, c] = acc  # μ_x = J̄ᵀ C J̄ − Λ_x J̇ J̄
    norm = 0.0
    norm_inv = 0.0
    for r in range(3):
        for c in range(3):
            norm += jjt[r, c] * jjt[r, c]
            norm_inv += jjt_inv[r, c] * jjt_inv[r, c]
    return math.sqrt(math.sqrt(norm * norm_inv))


@kernel("void(f8[:, :], f8[:, :], f8[:], f8[:], f8[:])")
def null_space_torque(jac, jbar, tau_task, tau_posture, tau_out):
    """``τ = τ_task + Nᵀ τ₀`` with the dynamically consistent ``Nᵀ = I − Jᵀ J̄ᵀ`` (n×n), without forming
    Nᵀ: ``Nᵀ τ₀ = τ₀ − Jᵀ (J̄ᵀ τ₀)``."""
    n = tau_task.shape[0]
    proj = np.zeros(3)
    for c in range(3):
        acc = 0.0
        for k in range(n):
            acc += jbar[k, c] * tau_posture[k]
        proj[c] = acc
    for i in range(n):
        acc = tau_task[i] + tau_posture[i]
        for c in range(3):
            acc -= jac[c, i] * proj[c]
        tau_out[i] = acc


@kernel("f8(f8[:, :])")
def condition_bound(jac):
    """``sqrt(‖J Jᵀ‖_F ‖(J Jᵀ)⁻¹‖_F)`` for a 3×n J: an upper bound of its 2-norm condition number (inf when
    J Jᵀ is singular); the singularity guard's cheap first test."""
    n = jac.shape[1]
    jjt = np.empty((3, 3))
    for r in range(3):
        for c in range(3):
            acc = 0.0
            for k in range(n):
                acc += jac[r, k] * jac[c, k]
            jjt[r, c] = acc
    inv = np.empty((3, 3))
    if inverse_3x3(jjt, inv) == 0.0:
        return np.inf
    norm = 0.0
    norm_inv = 0.0
    for r in range(3):
        for c in range(3):
            norm += jjt[r, c] * jjt[r, c]
            norm_inv += inv[r, c] * inv[r, c]
    return math.sqrt(math.sqrt(norm * norm_inv))


@kernel("void(f8[:, :], f8[:], f8[:])")
def task_velocity(jac, dq, out):
    """ẋ = J q̇ [m/s] (3,) from the tip's J (its first 3 rows: the linear part) and q̇ [rad/s] (n,)."""
    for i in range(3):  # eq. 2
        acc = 0.0
        for j in range(dq.shape[0]):
            acc += jac[i, j] * dq[j]
        out[i] = acc


@kernel("void(f8[:, :], f8[:], f8[:])")
def joint_torque(jac, f_x, out):
    """τ = Jᵀ F_x [N m] (n,) from the tip's J (its first 3 rows) and the task force F_x [N] (3,)."""
    for j in range(out.shape[0]):  # eq. 4
        acc = 0.0
        for i in range(3):
            acc += jac[i, j] * f_x[i]
        out[j] = acc
