"""Compiled kernels of the parametric (Slotine and Li) controller's arithmetic (:mod:`.parametric`): its model terms
J̄ᵀ Y_SL θ̂ in eq. (21) and θ̂'s rate, the joint reference q̇_r, q̈_r of the task-space one, the prediction error
and the composite and rls updates of θ̂ with all three rows of Ψ at once. Y_SL itself comes from Pinocchio's
``computeJointTorqueRegressor`` (``plant_step.cpp``: rbf_plant_regressor), which the fused period calls
(:mod:`rbfcontrol.sim.engine.parametric_period`); these kernels take it as an array. The reference is
:class:`~rbfcontrol.control.parametric.ParametricController`'s NumPy, which ``tests/test_parametric_compiled.py``
compares with the compiled period.
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import kernel
from ..model.kernels import inverse_3x3
from .law_kernels import bound_covariance


@kernel("void(f8[:, :], f8[:, :], f8[:], f8[:], f8[:], f8[:])")
def joint_reference(jbar, jac_dot, dq, dx, ddx, ddq):
    """``q̈ = J̄ (ẍ − J̇ q̇)`` [rad/s²] (n,) into ``ddq``, and first, where ``dx`` is not empty, ``q̇ = J̄ ẋ``
    [rad/s] into ``dq`` (Slotine and Li's q̇_r, q̈_r of the task's ẋ_r, ẍ_r; with ``dx`` empty, the task's
    share of q̈ at the measured q̇ of the prediction error's sample). ``jbar``: J̄ (n×3), ``jac_dot``: J̇ (3×n)."""
    n = jbar.shape[0]
    if dx.shape[0] == 3:
        for j in range(n):
            dq[j] = jbar[j, 0] * dx[0] + jbar[j, 1] * dx[1] + jbar[j, 2] * dx[2]
    t0, t1, t2 = 0.0, 0.0, 0.0  # J̇ q̇, then ẍ − J̇ q̇
    for j in range(n):
        t0 += jac_dot[0, j] * dq[j]
        t1 += jac_dot[1, j] * dq[j]
        t2 += jac_dot[2, j] * dq[j]
    t0, t1, t2 = ddx[0] - t0, ddx[1] - t1, ddx[2] - t2
    for j in range(n):
        ddq[j] = jbar[j, 0] * t0 + jbar[j, 1] * t1 + jbar[j, 2] * t2


@kernel("void(f8[:, ::1], f8[:], f8[:], f8, f8[:, :], f8[:, :])")
def task_regressor(y_sl, columns, dq, friction_v, jbar, psi):
    """Ψ = J̄ᵀ Y (3×p) into ``psi``: Y the joint regressor, Y_SL's ``columns`` (n × 10 bodies, its indices as
    floats: all, or the base parameters'), then where ``friction_v`` [rad/s] > 0 the friction columns diag(q̇)
    and diag(tanh(q̇ / v)) (ParametricController._joint_regressor)."""
    n, nb = jbar.shape[0], columns.shape[0]
    for a in range(3):
        for c in range(nb):
            col = int(columns[c])
            acc = 0.0
            for j in range(n):
                acc += jbar[j, a] * y_sl[j, col]
            psi[a, c] = acc
        if friction_v > 0.0:
            for j in range(n):
                psi[a, nb + j] = jbar[j, a] * dq[j]
                psi[a, nb + n + j] = jbar[j, a] * math.tanh(dq[j] / friction_v)


@kernel("void(f8[:, :], f8[::1], f8[:], f8, f8[:], f8[::1])")
def parametric_force(psi, theta, r, gamma, model, rate):
    """Eq. (21)'s model terms ``J̄ᵀ Y_SL θ̂`` [N] (3,) into ``model`` and Slotine and Li's rate
    ``θ̂̇ = Γ_θ (J̄ᵀ Y_SL)ᵀ r`` into ``rate`` (``psi`` = J̄ᵀ Y_SL, 3×p)."""
    p = theta.shape[0]
    for a in range(3):  # eq. 21 model (Slotine and Li)
        acc = 0.0
        for c in range(p):
            acc += psi[a, c] * theta[c]
        model[a] = acc
    for c in range(p):
        rate[c] = gamma * (psi[0, c] * r[0] + psi[1, c] * r[1] + psi[2, c] * r[2])


@kernel("void(f8[:, :], f8[::1], f8[:], f8[:])")
def parametric_error(psi, theta, force, err):
    """The prediction error ``ε = Ψ θ̂ − y`` [N] (3,) into ``err`` (y = F_x − F_e of the period's sample)."""
    for a in range(3):
        acc = 0.0
        for c in range(theta.shape[0]):
            acc += psi[a, c] * theta[c]
        err[a] = acc - force[a]


@kernel("void(f8[:, :], f8[:], f8[::1], f8)")
def parametric_composite(psi, err, theta, gain_dt):
    """The composite law's step ``θ̂ −= γ_p dt Ψᵀ ε / (1 + ‖Ψ‖²)`` in place (ParametricController._learn)."""
    norm2 = 0.0
    for a in range(3):
        for c in range(theta.shape[0]):
            norm2 += psi[a, c] * psi[a, c]
    for c in range(theta.shape[0]):
        theta[c] -= gain_dt * (psi[0, c] * err[0] + psi[1, c] * err[1] + psi[2, c] * err[2]) / (1.0 + norm2)


@kernel("void(f8[:, :], f8[:], f8[::1], f8[:, ::1], f8, f8, f8, f8[:, :], f8[:, :])")
def parametric_rls(psi, err, theta, cov, rho, lam, max_cov, p_psi, gain):
    """One least-squares update of θ̂ and P (p×p) with the three rows of Ψ (3×p) at once
    (ParametricController._learn): ``K = P Ψᵀ (λ I + Ψ P Ψᵀ)⁻¹``, ``θ̂ ← θ̂ − ρ K ε``, ``P ← (P − K (P Ψᵀ)ᵀ) / λ``
    symmetrised, and scaled back when its mean diagonal exceeds ``max_cov``. ``p_psi``, ``gain`` (p×3): scratch."""
    p = theta.shape[0]
    for i in range(p):
        for a in range(3):
            acc = 0.0
            for j in range(p):
                acc += cov[i, j] * psi[a, j]
            p_psi[i, a] = acc
    s_mat, s_inv = np.empty((3, 3)), np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            acc = 0.0
            for i in range(p):
                acc += psi[a, i] * p_psi[i, b]
            s_mat[a, b] = acc + (lam if a == b else 0.0)
    inverse_3x3(s_mat, s_inv)
    for i in range(p):
        for a in range(3):
            gain[i, a] = p_psi[i, 0] * s_inv[0, a] + p_psi[i, 1] * s_inv[1, a] + p_psi[i, 2] * s_inv[2, a]
        theta[i] -= rho * (gain[i, 0] * err[0] + gain[i, 1] * err[1] + gain[i, 2] * err[2])
    for i in range(p):  # P − K (PΨᵀ)ᵀ, then (P + Pᵀ)/2 over λ
        for j in range(i, p):
            upper = cov[i, j] - (gain[i, 0] * p_psi[j, 0] + gain[i, 1] * p_psi[j, 1] + gain[i, 2] * p_psi[j, 2])
            lower = cov[j, i] - (gain[j, 0] * p_psi[i, 0] + gain[j, 1] * p_psi[i, 1] + gain[j, 2] * p_psi[i, 2])
            cov[i, j] = cov[j, i] = 0.5 * (upper + lower) / lam
    bound_covariance(cov, max_cov)


@kernel("void(f8[::1], f8[:], f8[:])")
def expand_theta(theta, columns, out):
    """The full θ (10 × bodies) into ``out`` of θ̂'s bodies' part (BaseParameters.expand: θ̂ at ``columns``, zero
    elsewhere; all columns without base parameters)."""
    for i in range(out.shape[0]):
        out[i] = 0.0
    for c in range(columns.shape[0]):
        out[int(columns[c])] = theta[c]
