"""Compiled kernels of the laws with a prediction-error term (:mod:`rbfcontrol.control.laws`): the
regressor and the prediction error of one period, and the composite law's step. A module of their own, loaded
by the first such law, so that a run of eq. (23) alone does not load them from numba's cache in ``jit`` mode (about
70 ms each). ``tests/test_learning.py`` checks them against the networks' own matrices and NumPy's regressor.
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
