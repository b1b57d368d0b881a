"""Compiled kernels of the laws with a prediction-error term (:mod:`rbfcontrol.control.laws`): the sample of one
period, its regressor and prediction error, the composite law's step and the rls update. The laws' Python objects
(the reference step) and the compiled step (:func:`rbfcontrol.control.torque_step.learn_from_period`) both call
them: each equation is here once. ``tests/test_learning.py`` checks them against the networks' own matrices, NumPy's
regressor, the sample's formula and the ridge solution that least squares without forgetting must reach.
"""

from __future__ import annotations

from ..compiled import kernel
from .kernels import gaussian_activations


@kernel("void(" + ", ".join(["f8[:]"] * 5 + ["f8[:, :]", "f8[:]"] * 2 + ["i8", "f8[:, :, :]", "f8[:, :, :]", "f8[:, :]"]
                          + ["f8[:]"] * 5) + ")")
def prediction_error(q, dq, dx, ddx, force, cq, nbq, cc, nbc, c_form, wd, wc, wg, phi_q, phi_c, psi, err, scratch):
    """The regressor ψ (p,) and the prediction error ε = W ψ − y (3,) [N] of one period (control/laws.py):
    ``ψ = [ẍ_j ξ_l(q); ẋ_j φ_c,m; ξ_l(q)]`` laid out like ``RBFNetworks.rows()`` (networks.regressor), at the
    mid-period state q, q̇ with the mean ẍ and the force to explain y = F_x − F_e. Ĉ_x's activations as in
    :func:`rbf_control_step` (``c_form`` 0: on z = [q; q̇], 1: ``q̇_i ξ_l(q)``); ``scratch`` holds z (2n) or the
    ξ_l(q) (l_c) of the Ĉ_x layer: at least the larger of the two."""
    n = q.shape[0]
    gaussian_activations(cq, nbq, q, phi_q)
    if c_form == 0:
        z = scratch[:2 * n]
        for i in range(n):
            z[i] = q[i]
            z[n + i] = dq[i]
        gaussian_activations(cc, nbc, z, phi_c)
    else:
        lc = cc.shape[0]
        xi = scratch[:lc]
        gaussian_activations(cc, nbc, q, xi)
        for i in range(n):
            for node in range(lc):
                phi_c[i * lc + node] = dq[i] * xi[node]
    lq, ls = phi_q.shape[0], phi_c.shape[0]
    for j in range(3):
        for node in range(lq):
            psi[j * lq + node] = ddx[j] * phi_q[node]
        for node in range(ls):
            psi[3 * lq + j * ls + node] = dx[j] * phi_c[node]
    for node in range(lq):
        psi[3 * lq + 3 * ls + node] = phi_q[node]
    for a in range(3):
        acc = 0.0
        for j in range(3):
            for node in range(lq):
                acc += wd[a, j, node] * psi[j * lq + node]
            for node in range(ls):
                acc += wc[a, j, node] * psi[3 * lq + j * ls + node]
        for node in range(lq):
            acc += wg[a, node] * phi_q[node]
        err[a] = acc - force[a]


@kernel("void(f8[:, :, :], f8[:, :, :], f8[:, :], f8[:], f8[:], f8)")
def composite_update(wd, wc, wg, psi, err, gain_dt):
    """``W −= γ_p dt ε ψᵀ / (1 + ψᵀψ)`` in place on the weights' views (control/laws.py, CompositeLaw)."""
    lq, ls = wd.shape[2], wc.shape[2]
    norm2 = 0.0
    for i in range(psi.shape[0]):  # ψᵀψ by a loop: numba's np.dot on a strided array goes through scipy's BLAS
        norm2 += psi[i] * psi[i]
    step = gain_dt / (1.0 + norm2)
    for a in range(3):
        s = step * err[a]
        for j in range(3):
            for node in range(lq):
                wd[a, j, node] -= s * psi[j * lq + node]
            for node in range(ls):
                wc[a, j, node] -= s * psi[3 * lq + j * ls + node]
        for node in range(lq):
            wg[a, node] -= s * psi[3 * lq + 3 * ls + node]


@kernel("void(" + ", ".join(["f8[:]"] * 9) + ", f8, " + ", ".join(["f8[:]"] * 5) + ")")
def period_sample(q0, dq0, dx0, fe0, q1, dq1, dx1, fe1, f_x, dt, q, dq, dx, ddx, force):
    """The sample of one period (control/laws.py, PeriodSample) from the measurements at its two ends and the F_x
    held over it: the mid-period q [rad], q̇ [rad/s], ẋ [m/s], the mean ẍ = (ẋ₁ − ẋ₀)/dt [m/s²] and the force the
    model must explain, y = F_x − (F_e,0 + F_e,1)/2 [N], into the last five arrays."""
    for i in range(q0.shape[0]):
        q[i] = 0.5 * (q0[i] + q1[i])
        dq[i] = 0.5 * (dq0[i] + dq1[i])
    for i in range(3):
        dx[i] = 0.5 * (dx0[i] + dx1[i])
        ddx[i] = (dx1[i] - dx0[i]) / dt
        force[i] = f_x[i] - 0.5 * (fe0[i] + fe1[i])


@kernel("void(f8[:, ::1], f8)")
def bound_covariance(cov, max_cov):
    """rls's covariance P (p×p) scaled back in place where its mean diagonal exceeds ``max_cov`` (RLSLaw's bound,
    which keeps P from growing without bound where forgetting meets too little excitation)."""
    p = cov.shape[0]
    trace = 0.0
    for i in range(p):
        trace += cov[i, i]
    mean_diagonal = trace / p
    if mean_diagonal > max_cov:
        scale = max_cov / mean_diagonal
        for i in range(p):
            for j in range(p):
                cov[i, j] *= scale


@kernel("void(f8[:, :, :], f8[:, :, :], f8[:, :], f8[:, ::1], f8[:], f8[:], f8, f8, f8, f8[:], f8[:])")
def rls_update(wd, wc, wg, cov, psi, err, rho, lam, max_cov, p_psi, gain):
    """One recursive least-squares update in place (control/laws.py, RLSLaw) of the weights' views and the covariance
    P (p×p, symmetric): ``g = P ψ / (λ + ψᵀ P ψ)``, ``W ← W − ρ ε gᵀ``, ``P ← (P − g (Pψ)ᵀ)/λ`` symmetrised, and
    scaled back when its mean diagonal exceeds ``max_cov``. ``p_psi``, ``gain`` (p,): scratch."""
    p = psi.shape[0]
    den = lam
    for i in range(p):
        acc = 0.0
        for j in range(p):
            acc += cov[i, j] * psi[j]
        p_psi[i] = acc
        den += psi[i] * acc
    for i in range(p):
        gain[i] = p_psi[i] / den
    lq, ls = wd.shape[2], wc.shape[2]
    for a in range(3):
        for j in range(3):
            for node in range(lq):
                wd[a, j, node] -= rho * (err[a] * gain[j * lq + node])
            for node in range(ls):
                wc[a, j, node] -= rho * (err[a] * gain[3 * lq + j * ls + node])
        for node in range(lq):
            wg[a, node] -= rho * (err[a] * gain[3 * lq + 3 * ls + node])
    for i in range(p):  # P − g (Pψ)ᵀ, over λ, and (P + Pᵀ)/2: rounding in the downdates would make P drift
        for j in range(i, p):
            upper = (cov[i, j] - gain[i] * p_psi[j]) / lam
            lower = (cov[j, i] - gain[j] * p_psi[i]) / lam
            cov[i, j] = cov[j, i] = (upper + lower) * 0.5
    bound_covariance(cov, max_cov)
