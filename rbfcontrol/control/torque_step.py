"""The compiled task-space step of the paper's RBF controller: :class:`rbfcontrol.control.torque.TaskSpaceTorque`'s
step in one call on a laid-out buffer (:mod:`.step_layout`), writing into it and allocating nothing.

:func:`rbf_torque` is the step's arithmetic from the measured x and F_e to τ: ẋ = J q̇ (eq. 2), the impedance
model (eq. 16), eqs. (18)-(21) and the rates of eq. (23), τ = Jᵀ F_x (eq. 4), all by the equation kernels
(:mod:`.kernels`, :mod:`rbfcontrol.model.kernels`). :func:`step_advance` ends the period: the impedance state
and the weights advance by dt. Two callers put them together:

- :func:`rbf_step`, a controller's step outside any loop (the measurement's J, x and F_e in, τ out);
- the fused period of the simulator (:func:`rbfcontrol.sim.engine.period_kernels.rbf_period`), which measures
  the wall's F_e itself and logs the period's row between the two.

Both implement the law ``tracking`` (eq. 23) alone: no σ-modification, dead zone or projection, no posture
task, no true matrices (rbfcontrol.sim.engine.declaration's list). The reference is the same step driven from
Python (``TaskSpaceTorque(compiled=False)``).
"""

from __future__ import annotations

import math

from ..compiled import kernel
from ..model.kernels import condition_bound, joint_torque, task_velocity
from . import step_layout as at
from .kernels import adapt_weights, impedance_advance, impedance_outputs, rbf_control_step, sum_of_squares


@kernel("void(f8[::1], i8[::1], f8[::1], f8[::1])")
def step_advance(buf, ix, flat, rates):
    """The period's end: the impedance state (ImpedanceModel.discretize's Φ, Γ, under the held F_e) and the
    weights (eq. 23 alone: no σ, no projection) advance by dt."""
    o_e, o_next, o_phi, o_gam, o_f = ix[at.S_EPS], ix[at.S_EPS_NEXT], ix[at.S_PHI], ix[at.S_GAM], ix[at.S_F_TRUE]
    eps, eps_next = buf[o_e:o_e + 6].reshape((2, 3)), buf[o_next:o_next + 6].reshape((2, 3))
    impedance_advance(buf[o_phi:o_phi + 4].reshape((2, 2)), buf[o_gam:o_gam + 2], eps, buf[o_f:o_f + 3], eps_next)
    eps[:, :] = eps_next
    adapt_weights(flat, rates, 0.0, 0.0, buf[at.P_DT])


@kernel("void(i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], f8[::1], "
        "f8[::1], f8[:, :], f8[:, :], f8[:], i8)")
def rbf_torque(k, buf, ix, q, dq, jac, ref, cq, nbq, cz, nbz, flat, rates, d_hat, c_hat, g_hat, c_form):
    """Period ``k``'s τ [N m] into ``buf`` (slot S_TAU), from q, q̇, the tip's J (its first 3 rows used) and the x,
    F_e already in ``buf`` (S_X, S_F_TRUE). ``ref`` (steps + 1, 9): x_c, ẋ_c, ẍ_c; ``flat``, ``rates``: the
    networks' weights and their rates (RBFNetworks.flat's layout); ``d_hat``, ``c_hat``, ``g_hat``: the learned
    matrices (outputs). Nothing advances."""
    n = q.shape[0]
    o_x, o_dx, o_f = ix[at.S_X], ix[at.S_DX], ix[at.S_F_TRUE]
    x, dx, f_e = buf[o_x:o_x + 3], buf[o_dx:o_dx + 3], buf[o_f:o_f + 3]
    task_velocity(jac, dq, dx)  # ẋ = J q̇ (eq. 2)
    o_e, o_xd, o_dxd, o_ddxd = ix[at.S_EPS], ix[at.S_X_D], ix[at.S_DX_D], ix[at.S_DDX_D]
    eps = buf[o_e:o_e + 6].reshape((2, 3))
    x_d, dx_d, ddx_d = buf[o_xd:o_xd + 3], buf[o_dxd:o_dxd + 3], buf[o_ddxd:o_ddxd + 3]
    impedance_outputs(ref[k, 0:3], ref[k, 3:6], ref[k, 6:9], eps, f_e, buf[at.P_INV_M], buf[at.P_B_M],
                      buf[at.P_K_M], x_d, dx_d, ddx_d)  # eq. (16)
    o_pq, o_pz, o_z, o_pcq, o_end = ix[at.S_PHI_Q], ix[at.S_PHI_Z], ix[at.S_Z], ix[at.S_PHI_CQ], ix[at.S_END]
    lq, lz = o_pz - o_pq, o_z - o_pz
    a, b = 9 * lq, 9 * lz
    o_fx, o_r = ix[at.S_F_X], ix[at.S_R]
    f_x = buf[o_fx:o_fx + 3]
    rbf_control_step(q, dq, x, dx, x_d, dx_d, ddx_d, f_e, buf[at.P_LAM], buf[at.P_K], buf[at.P_KS],
                     buf[at.P_BOUNDARY], cq, nbq, cz, nbz, flat[:a].reshape((3, 3, lq)),
                     flat[a:a + b].reshape((3, 3, lz)), flat[a + b:].reshape((3, lq)), buf[at.P_GAMMA], buf[at.P_M],
                     buf[at.P_N], buf[o_pq:o_pz], buf[o_pz:o_z], buf[o_z:o_pcq], f_x, buf[o_r:o_r + 3], d_hat, c_hat,
                     g_hat, rates[:a].reshape((3, 3, lq)), rates[a:a + b].reshape((3, 3, lz)),
                     rates[a + b:].reshape((3, lq)), c_form, buf[o_pcq:o_end])  # eqs. (18)-(21), (23)
    o_tau = ix[at.S_TAU]
    joint_torque(jac, f_x, buf[o_tau:o_tau + n])  # eq. (4)


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:], f8[:], f8[:, :], f8[:, :], f8[:], f8[:, :], "
        "f8[:], f8[::1], f8[::1], f8[:, :], f8[:, :], f8[:], i8)")
def rbf_step(k, bound_checked, buf, ix, q, dq, jac, tip, f_e, ref, cq, nbq, cz, nbz, flat, rates, d_hat, c_hat,
             g_hat, c_form):
    """A controller's step ``k`` (TaskSpaceTorque.step): x = ``tip`` [m], F_e = ``f_e`` [N], :func:`rbf_torque`, the
    weights' norm before they advance (buf[P_WEIGHT_NORM]), :func:`step_advance`. Returns OK, or SINGULAR_BOUND
    where cond(J)'s bound exceeds the limit and ``bound_checked`` is 0: nothing done, the caller checks cond(J)
    itself and calls again with 1."""
    if bound_checked == 0 and not condition_bound(jac[:3]) <= buf[at.P_MAX_COND]:
        return at.SINGULAR_BOUND
    o_x, o_f = ix[at.S_X], ix[at.S_F_TRUE]
    for i in range(3):
        buf[o_x + i], buf[o_f + i] = tip[i], f_e[i]
    rbf_torque(k, buf, ix, q, dq, jac, ref, cq, nbq, cz, nbz, flat, rates, d_hat, c_hat, g_hat, c_form)
    buf[at.P_WEIGHT_NORM] = math.sqrt(sum_of_squares(flat))
    step_advance(buf, ix, flat, rates)
    return at.OK
