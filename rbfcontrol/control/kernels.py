"""Compiled kernels of the 1 kHz control step: Gaussian activations, the RBF control law and
its adaptive rates (eqs. 18-23), the weights' step (eq. 23 with σ-modification, dead zone and projection), the
exactly discretized impedance model (eq. 16) and the wall's push (eq. 25). Each is the one compiled implementation
of its equation, called by single runs, the fused period and batches alike (docs/architecture.md's table).

The profile of the pure-NumPy loop showed NumPy's per-call overhead (0.5-2 µs on 3-vectors) as the
cost, not arithmetic: the RBF controller alone took about 35 µs a step in some 30 small array calls.
These kernels do the same arithmetic in compiled loops, a few hundred nanoseconds each. They take
preallocated outputs where they can, so the loop allocates little. Their signatures are explicit
(float64 arrays of any layout), so they come from the compiled library, or numba's cache
(:mod:`rbfcontrol.compiled`), when this module is imported, not in the first control period.
``tests/test_controllers.py`` checks them against a NumPy transcription of eqs. (18)-(23).
"""

from __future__ import annotations

import math

import numpy as np

from ..compiled import kernel


@kernel("void(f8[:, :], f8[:], f8[:], f8[:])")
def gaussian_activations(centres, neg_half_inv_b2, u, out):
    """``out[i] = exp(-‖u - c_i‖² / (2 b_i²))`` (rbf.py)."""
    for i in range(centres.shape[0]):  # eq. 10-12 basis
        acc = 0.0
        for j in range(centres.shape[1]):
            diff = u[j] - centres[i, j]
            acc += diff * diff
        out[i] = math.exp(acc * neg_half_inv_b2[i])


@kernel("void(f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8[:], f8[:], f8[:], f8[:])")
def tracking(x_d, dx_d, ddx_d, x, dx, lam, e, r, dx_r, ddx_r):
    """The tracking errors against the impedance trajectory, into the last four: e = x_d − x (18),
    ẋ_r = ẋ_d + Λ e (19), r = ė + Λ e (20) and ẍ_r = ẍ_d + Λ ė [m, m/s, m/s, m/s²]."""
    for i in range(3):  # eq. 18-20
        e[i] = x_d[i] - x[i]
        de = dx_d[i] - dx[i]
        dx_r[i] = dx_d[i] + lam * e[i]
        r[i] = de + lam * e[i]
        ddx_r[i] = ddx_d[i] + lam * de


@kernel("void(f8[:, :], f8[:, :], f8[:], f8[:], f8[:], f8[:])")
def model_force(d, c, g, ddx_r, dx_r, out):
    """The model terms of eq. (21), ``D ẍ_r + C ẋ_r + G`` [N] (3,), for the learned D̂_x, Ĉ_x, Ĝ_x (rbf) or the
    true D_x, C_x, G_x (exact)."""
    for a in range(3):  # eq. 21 model
        acc = g[a]
        for b in range(3):
            acc += d[a, b] * ddx_r[b] + c[a, b] * dx_r[b]
        out[a] = acc


@kernel("void(f8[:], f8[:], f8[:], f8, f8, f8, f8[:])")
def control_law(model, f_e, r, k_gain, k_s, boundary, f_x):
    """``F_x = model + F_e + K r + k_s sgn(r)`` [N] (3,) into ``f_x``, with the saturation ``sat(r/φ)`` of a
    boundary layer φ > 0 [m/s] instead of sgn (an option beyond the paper)."""
    for a in range(3):  # eq. 21
        if boundary > 0.0:
            robust = k_s * min(1.0, max(-1.0, r[a] / boundary))
        else:
            robust = k_s * (1.0 if r[a] > 0.0 else (-1.0 if r[a] < 0.0 else 0.0))
        f_x[a] = model[a] + f_e[a] + k_gain * r[a] + robust


_RBF_STEP_SIGNATURE = "void(" + ", ".join(
    ["f8[:]"] * 8  # q, dq, x, dx, x_d, dx_d, ddx_d, f_e
    + ["f8"] * 4  # lam, k_gain, k_s, boundary
    + ["f8[:, :]", "f8[:]", "f8[:, :]", "f8[:]", "f8[:, :, :]", "f8[:, :, :]", "f8[:, :]"]  # layers, weights
    + ["f8"] * 3  # gamma, m_gain, n_gain
    + ["f8[:]"] * 5  # phi_q, phi_z, z, f_x, r_out
    + ["f8[:, :]", "f8[:, :]", "f8[:]", "f8[:, :, :]", "f8[:, :, :]", "f8[:, :]"]  # learned, rates
    + ["i8", "f8[:]"]) + ")"  # c_form (0: on z, 1: linear in q̇), the q-activations of the Ĉ_x layer (form 1)


@kernel(_RBF_STEP_SIGNATURE)
def rbf_control_step(q, dq, x, dx, x_d, dx_d, ddx_d, f_e,
                     lam, k_gain, k_s, boundary,
                     cq, nbq, cz, nbz, wd, wc, wg, gamma, m_gain, n_gain,
                     phi_q, phi_z, z, f_x, r_out, d_hat, c_hat, g_hat, rate_d, rate_c, rate_g, c_form, phi_cq):
    """Eqs. (18)-(21) and the rates of eq. (23) for the RBF controller, into the given outputs.

    Inputs are the measured state, the impedance trajectory, the gains (Λ, K, k_s, boundary layer φ;
    φ = 0 for sgn), the layers (centres, -1/(2b²)) and weights (``wd``, ``wc`` (3, 3, l), ``wg`` (3, l)),
    and the adaptation gains Γ, M, N. Outputs: activations, F_x, r (eq. 20), the learned D̂_x, Ĉ_x, Ĝ_x
    and the weight rates (same shapes as the weights). Ĉ_x's activations ``phi_z`` are Gaussians on
    z = [q; q̇] (``c_form = 0``, eq. 11, layer ``cz``) or ``q̇_i ξ_l(q)`` (``c_form = 1``, linear in q̇, layer
    ``cz`` on q, its Gaussians in ``phi_cq``) (:mod:`rbfcontrol.control.networks`).
    """
    n = q.shape[0]
    gaussian_activations(cq, nbq, q, phi_q)
    if c_form == 0:
        for i in range(n):
            z[i] = q[i]
            z[n + i] = dq[i]
        gaussian_activations(cz, nbz, z, phi_z)
    else:
        gaussian_activations(cz, nbz, q, phi_cq)
        lc = phi_cq.shape[0]
        for i in range(n):
            for node in range(lc):
                phi_z[i * lc + node] = dq[i] * phi_cq[node]
    e, r, dx_r, ddx_r, model = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    tracking(x_d, dx_d, ddx_d, x, dx, lam, e, r, dx_r, ddx_r)  # eqs. (18)-(20)
    lq = phi_q.shape[0]
    lz = phi_z.shape[0]
    for a in range(3):  # eq. 13-15: D̂_x, Ĉ_x, Ĝ_x from the weights; and the rates of eq. (23)
        g_acc = 0.0
        for node in range(lq):
            g_acc += wg[a, node] * phi_q[node]
            rate_g[a, node] = n_gain * phi_q[node] * r[a]  # eq. 23 rates: B̂
        g_hat[a] = g_acc
        for b in range(3):
            d_acc = 0.0
            for node in range(lq):
                d_acc += wd[a, b, node] * phi_q[node]
                rate_d[a, b, node] = gamma * phi_q[node] * ddx_r[b] * r[a]  # Q̂
            c_acc = 0.0
            for node in range(lz):
                c_acc += wc[a, b, node] * phi_z[node]
                rate_c[a, b, node] = m_gain * phi_z[node] * dx_r[b] * r[a]  # Â, with ẋ_r
            d_hat[a, b] = d_acc
            c_hat[a, b] = c_acc
    model_force(d_hat, c_hat, g_hat, ddx_r, dx_r, model)  # eq. (21) with the learned matrices
    control_law(model, f_e, r, k_gain, k_s, boundary, f_x)
    for a in range(3):
        r_out[a] = r[a]


@kernel("void(f8[:], f8[:], f8[:], f8[:, :], f8[:], f8, f8, f8, f8[:], f8[:], f8[:])")
def impedance_outputs(x_c, dx_c, ddx_c, eps, f_e, inv_m, b_m, k_m, x_d, dx_d, ddx_d):
    """x_d, ẋ_d, ẍ_d (into the last three arrays) from the offset state ε = x_c - x_d (eps[0]), ε̇ (eps[1]) and
    eq. (16): ``M (ẍ_c - ẍ_d) = F_e - B (ẋ_c - ẋ_d) - K (x_c - x_d)``."""
    for i in range(3):  # eq. 16
        x_d[i] = x_c[i] - eps[0, i]
        dx_d[i] = dx_c[i] - eps[1, i]
        ddx_d[i] = ddx_c[i] - inv_m * (f_e[i] - b_m * eps[1, i] - k_m * eps[0, i])


@kernel("void(f8[:, :], f8[:], f8[:, :], f8[:], f8[:, :])")
def impedance_advance(phi, gam, eps, f_e, out):
    """``[ε, ε̇]_{k+1} = Φ [ε, ε̇]_k + Γ F_e`` per axis (ImpedanceModel.discretize), into ``out`` (2, 3)."""
    for i in range(3):  # eq. 16 advance
        out[0, i] = phi[0, 0] * eps[0, i] + phi[0, 1] * eps[1, i] + gam[0] * f_e[i]
        out[1, i] = phi[1, 0] * eps[0, i] + phi[1, 1] * eps[1, i] + gam[1] * f_e[i]


@kernel("f8(f8[:], f8, f8, f8[:])")
def wall_push(normal, wall_pos, stiffness, x):
    """K_e δ [N] where the tip x [m] is δ = nᵀ x − p > 0 inside the wall, 0 outside: F_e = K_e δ n, the force
    the robot exerts on the wall along its unit normal n (the wall's reaction on the robot is −F_e)."""
    depth = normal[0] * x[0] + normal[1] * x[1] + normal[2] * x[2] - wall_pos  # eq. 25
    return stiffness * depth if depth > 0.0 else 0.0


@kernel("f8(f8[::1])")
def sum_of_squares(values):
    """Σ vᵢ², summed in order."""
    acc = 0.0
    for i in range(values.shape[0]):
        acc += values[i] * values[i]
    return acc


@kernel("b1(f8[:], f8)")
def adapts(r, dead_zone):
    """Whether the weights adapt this period: always without a dead zone (0), else while ‖r‖ ≥ the dead zone
    [m/s]."""
    return not (dead_zone > 0.0 and r[0] * r[0] + r[1] * r[1] + r[2] * r[2] < dead_zone * dead_zone)


@kernel("void(f8[::1], f8[::1], f8, f8, f8)")
def adapt_weights(weights, rates, sigma, projection, dt):
    """One network's weights over a period dt [s] (RBFAdaptiveController): ``W ← (1 − σ dt) W + dt Ẇ`` with the
    rates Ẇ of eq. (23), then back onto the ball of radius ``projection`` (if > 0)."""
    if sigma > 0.0:  # eq. 23 step
        leak = 1.0 - sigma * dt
        for i in range(weights.shape[0]):
            weights[i] *= leak
    for i in range(weights.shape[0]):
        weights[i] += dt * rates[i]
    if projection > 0.0:
        norm = math.sqrt(sum_of_squares(weights))
        if norm > projection:
            scale = projection / norm
            for i in range(weights.shape[0]):
                weights[i] *= scale


@kernel("void(f8[:, :], f8[:, :], f8[:], f8[:], f8[:], f8[:], b1, f8[:])")
def posture_torque(k_p, k_d, rest, q, dq, gravity, with_gravity, out):
    """The posture task's τ₀ = K_p (q_rest − q) − K_d q̇, plus G where ``with_gravity`` [N m] (n,)
    (:meth:`rbfcontrol.control.posture.PostureTask.torque`, its NumPy reference)."""
    n = q.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += k_p[i, j] * (rest[j] - q[j])
        damp = 0.0
        for j in range(n):
            damp += k_d[i, j] * dq[j]
        out[i] = acc - damp + gravity[i] if with_gravity else acc - damp
