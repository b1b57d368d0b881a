"""The control half of one period of the paper's RBF loop in one compiled call
(:mod:`rbfcontrol.sim.engine.fused_period`).

:meth:`rbfcontrol.sim.loop.ClosedLoop.control` and ``advance`` make some 40 calls from Python a period (kernels,
small NumPy operations, the log's rows): on a 2-core machine about 70 µs of a 140 µs period, while their
arithmetic is a few µs. :func:`rbf_period` does the same steps in the same order, calling the same kernels
(:func:`rbfcontrol.control.kernels.impedance_outputs`, ``rbf_control_step``, ``impedance_advance``,
:func:`rbfcontrol.model.kernels.condition_bound`, :func:`rbfcontrol.sim.kernels.state_ok`): measure x, ẋ = J q̇
(eq. 2) and F_e (eq. 25), the impedance model (eq. 16), eqs. (18)-(21) and the rates of eq. (23), τ = Jᵀ F_x
(eq. 4), the log's row, then the impedance state and the weights advance by dt. Only the plant (Pinocchio's
ABA, called from Python) stays outside.

Its small vectors and scalars live in one buffer ``buf`` at the offsets of ``ix`` (:mod:`.period_layout`), its logged
rows in ``rows`` (columns at ``ix``) and the learned matrices in ``mats`` (21 columns: D̂_x, Ĉ_x row by row,
then Ĝ_x): a compiled call pays for each argument it is given (about 0.3 µs an array), so it takes 22, not 60.
"""

from __future__ import annotations

import math

from ...compiled import kernel, using_library
from ...control.kernels import (
    adapt_weights,
    impedance_advance,
    impedance_outputs,
    rbf_control_step,
    sum_of_squares,
    wall_push,
)
from ...model.kernels import condition_bound, joint_torque, task_velocity
from ..kernels import state_ok
from . import period_layout as at

if not using_library():  # numba compiles here (the library's builder, jit mode): the calls into the C++ plant
    from .native_call import call_kinematics, call_step


@kernel("void(f8[::1], i8[::1], f8[::1], f8[::1])")
def period_advance(buf, ix, flat, rates):
    """Step 6 of the period: the impedance state (ImpedanceModel.discretize's Φ, Γ) and the weights advance by
    dt (RBFAdaptiveController.advance)."""
    o_e, o_next, o_phi, o_gam, o_f = ix[at.S_EPS], ix[at.S_EPS_NEXT], ix[at.S_PHI], ix[at.S_GAM], ix[at.S_F_TRUE]
    eps, eps_next = buf[o_e:o_e + 6].reshape((2, 3)), buf[o_next:o_next + 6].reshape((2, 3))
    impedance_advance(buf[o_phi:o_phi + 4].reshape((2, 2)), buf[o_gam:o_gam + 2], eps, buf[o_f:o_f + 3], eps_next)
    eps[:, :] = eps_next
    adapt_weights(flat, rates, 0.0, 0.0, buf[at.P_DT])  # eq. (23) alone: no σ, no projection


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], "
        "f8[::1], f8[::1], f8[:, :], f8[:, :], f8[:], f8[:, ::1], f8[:, ::1], i8, i8)")
def rbf_period(k, bound_checked, buf, ix, q, dq, jac, tip, ref, cq, nbq, cz, nbz, flat, rates, d_hat, c_hat, g_hat,
               rows, mats, c_form, log_true):
    """Steps 1-4 and 6 of :mod:`rbfcontrol.sim.loop`'s period ``k`` for the RBF controller with eq. (23) alone,
    τ into ``buf`` (slot S_TAU). ``jac``: the tip's 6×n J at q (its first 3 rows used), ``tip``: x [m], ``ref``
    (steps + 1, 9): x_c, ẋ_c, ẍ_c; ``flat``, ``rates``: the networks' weights and their rates (RBFNetworks.flat's
    layout); ``d_hat``, ``c_hat``, ``g_hat``: the controller's learned matrices (outputs).

    Returns OK, or where it stopped: SINGULAR_BOUND (cond(J)'s bound exceeds the limit and ``bound_checked`` is
    0: nothing done yet, the caller checks cond(J) itself and calls again with 1), WEIGHTS_RAN_AWAY or
    STATE_RAN_AWAY (the row is written, nothing advanced: the caller says which, or, where
    :func:`rbfcontrol.sim.guards.guard` finds nothing, calls :func:`period_advance` and goes on)."""
    n = q.shape[0]
    if bound_checked == 0 and not condition_bound(jac[:3]) <= buf[at.P_MAX_COND]:
        return at.SINGULAR_BOUND
    o_x, o_dx, o_f, o_n = ix[at.S_X], ix[at.S_DX], ix[at.S_F_TRUE], ix[at.S_NORMAL]
    x, dx, f_true, normal = buf[o_x:o_x + 3], buf[o_dx:o_dx + 3], buf[o_f:o_f + 3], buf[o_n:o_n + 3]
    for i in range(3):  # x from the placement Pinocchio just computed
        x[i] = tip[i]
    task_velocity(jac, dq, dx)  # ẋ = J q̇ (eq. 2)
    push = wall_push(normal, buf[at.P_WALL_POS], buf[at.P_WALL_K], x)  # eq. (25)
    for i in range(3):
        f_true[i] = push * normal[i]
    o_e, o_xd, o_dxd, o_ddxd = ix[at.S_EPS], ix[at.S_X_D], ix[at.S_DX_D], ix[at.S_DDX_D]
    eps = buf[o_e:o_e + 6].reshape((2, 3))
    x_d, dx_d, ddx_d = buf[o_xd:o_xd + 3], buf[o_dxd:o_dxd + 3], buf[o_ddxd:o_ddxd + 3]
    impedance_outputs(ref[k, 0:3], ref[k, 3:6], ref[k, 6:9], eps, f_true, buf[at.P_INV_M], buf[at.P_B_M],
                      buf[at.P_K_M], x_d, dx_d, ddx_d)  # eq. (16)
    o_pq, o_pz, o_z, o_pcq, o_end = ix[at.S_PHI_Q], ix[at.S_PHI_Z], ix[at.S_Z], ix[at.S_PHI_CQ], ix[at.S_END]
    lq, lz = o_pz - o_pq, o_z - o_pz
    a, b = 9 * lq, 9 * lz
    o_fx, o_r = ix[at.S_F_X], ix[at.S_R]
    f_x = buf[o_fx:o_fx + 3]
    rbf_control_step(q, dq, x, dx, x_d, dx_d, ddx_d, f_true, buf[at.P_LAM], buf[at.P_K], buf[at.P_KS],
                     buf[at.P_BOUNDARY], cq, nbq, cz, nbz, flat[:a].reshape((3, 3, lq)),
                     flat[a:a + b].reshape((3, 3, lz)), flat[a + b:].reshape((3, lq)), buf[at.P_GAMMA], buf[at.P_M],
                     buf[at.P_N], buf[o_pq:o_pz], buf[o_pz:o_z], buf[o_z:o_pcq], f_x, buf[o_r:o_r + 3], d_hat, c_hat,
                     g_hat, rates[:a].reshape((3, 3, lq)), rates[a:a + b].reshape((3, 3, lz)),
                     rates[a + b:].reshape((3, lq)), c_form, buf[o_pcq:o_end])  # eqs. (18)-(21), (23)
    o_tau = ix[at.S_TAU]
    tau = buf[o_tau:o_tau + n]
    joint_torque(jac, f_x, tau)  # eq. (4)
    row = rows[k]
    c_xd, c_x, c_fe, c_fem, c_fx = ix[at.C_X_D], ix[at.C_X], ix[at.C_F_E], ix[at.C_F_E_MEASURED], ix[at.C_F_X]
    for i in range(3):
        row[c_xd + i], row[c_x + i], row[c_fx + i] = x_d[i], x[i], f_x[i]
        row[c_fe + i] = row[c_fem + i] = f_true[i]  # no sensor model on this path
    c_q, c_dq, c_tau = ix[at.C_Q], ix[at.C_DQ], ix[at.C_TAU]
    for j in range(n):
        row[c_q + j], row[c_dq + j], row[c_tau + j] = q[j], dq[j], tau[j]
    if log_true != 0:
        for i in range(9):
            mats[k, i], mats[k, 9 + i] = d_hat[i // 3, i % 3], c_hat[i // 3, i % 3]
        for i in range(3):
            mats[k, 18 + i] = g_hat[i]
    wnorm = math.sqrt(sum_of_squares(flat))
    row[ix[at.C_WEIGHT_NORM]] = buf[at.P_WEIGHT_NORM] = wnorm
    if not wnorm < buf[at.P_MAX_WEIGHT]:
        return at.WEIGHTS_RAN_AWAY
    if not state_ok(q, dq, x, x_d, f_x, buf[at.P_MAX_RATE_SQ], buf[at.P_MAX_ERROR_SQ]):
        return at.STATE_RAN_AWAY
    period_advance(buf, ix, flat, rates)
    return at.OK


@kernel("i8(i8, i8, i8, i8, i8, f8, i8, i8, f8[::1], i8[::1], f8[::1], f8[::1], f8[:, :], f8[::1], f8[:, :], "
        "f8[:, :], f8[:], f8[:, :], f8[:], f8[::1], f8[::1], f8[:, :], f8[:, :], f8[:], f8[:, ::1], f8[:, ::1], i8, "
        "i8)")
def rbf_periods(k0, k1, step_fn, kinematics_fn, plant, h, substeps, integrator, buf, ix, q, dq, jac, tip, ref, cq,
                nbq, cz, nbz, flat, rates, d_hat, c_hat, g_hat, rows, mats, c_form, log_true):
    """Periods k0 .. k1 − 1 whole, plant included: :func:`rbf_period`, then ``substeps`` steps of ``h`` [s] (RK4,
    ``integrator`` 0, or semi-implicit Euler, 1) and the tip's J and position at the new state, both by the
    compiled plant ``plant`` through its functions' addresses (``plant_step.cpp``: rbf_plant_step,
    rbf_plant_kinematics). ``q``, ``q̇``, ``jac`` (6×n, column-major) and ``tip`` are updated in place, and must
    hold the state at k0 and its J and tip.

    Returns k1, or the period k where one stopped, its status in ``buf[P_STATUS]`` (:func:`rbf_period`'s, with
    nothing of period k advanced; or PLANT_FAILED, with period k's control half done)."""
    o_tau = ix[at.S_TAU]
    tau = buf[o_tau:o_tau + q.shape[0]]
    for k in range(k0, k1):
        status = rbf_period(k, 0, buf, ix, q, dq, jac, tip, ref, cq, nbq, cz, nbz, flat, rates, d_hat, c_hat, g_hat,
                            rows, mats, c_form, log_true)
        if status != at.OK:
            buf[at.P_STATUS] = status
            return k
        if (call_step(step_fn, plant, q, dq, tau, h, substeps, integrator) != 0
                or call_kinematics(kinematics_fn, plant, q, jac, tip) != 0):
            buf[at.P_STATUS] = at.PLANT_FAILED
            return k
    buf[at.P_STATUS] = at.OK
    return k1
