"""The compiled task-space step: :class:`rbfcontrol.control.torque.TaskSpaceTorque`'s step in one call on a laid-out
buffer (:mod:`.step_layout`), writing into it, for every force law of eq. (21) (``pd``, ``exact``, ``rbf``), the
adaptation's options and the posture task of a redundant arm.

:func:`task_torque` is the step's arithmetic from the measured x and F_e to τ, all by the equation kernels
(:mod:`.kernels`, :mod:`rbfcontrol.model.kernels`): ẋ = J q̇ (eq. 2), the impedance model (eq. 16), where the
law or the posture task needs the model its Λ_x, μ_x, p_x and J̄ from D, C, G, J̇ in the buffer, eqs. (18)-(21)
(for rbf with the networks' matrices and the rates of eq. 23), τ = Jᵀ F_x (eq. 4), and on a redundant arm
τ = Jᵀ F_x + Nᵀ τ₀. :func:`step_advance` ends the period: the impedance state and, for rbf, the weights (eq. 23
with σ-modification, dead zone and projection), for parametric θ̂, advance by dt. :func:`task_front` and
:func:`task_back` are the start and the end common to every law, between which the fused period runs parametric's
own law (``rbfcontrol/sim/engine/parametric_period.py``, which calls the C++ model's regressor). Two callers put
them together:

- :func:`task_step`, a controller's step outside any loop (the measurement's J, x and F_e in, τ out);
- the fused period of the simulator (:func:`rbfcontrol.sim.engine.period_kernels.task_period`), which measures
  the wall's F_e and the sensor's reading itself, takes D, C, G, J̇ from the C++ model, and logs the period's row
  between the two.

The adaptive laws with a prediction error (``composite``, ``rls``: :mod:`.laws`) learn from the previous period's
sample before eq. (23) (:func:`learn_from_period`, by :mod:`.law_kernels`), the sample held in the buffer. The
reference is the same step driven from Python (``TaskSpaceTorque(compiled=False)``).
"""

from __future__ import annotations

import math

from ..compiled import kernel
from ..model.kernels import condition_bound, joint_torque, null_space_torque, operational_space, task_velocity
from . import step_layout as at
from .kernels import (
    adapt_weights,
    adapts,
    control_law,
    impedance_advance,
    impedance_outputs,
    model_force,
    posture_torque,
    rbf_control_step,
    sum_of_squares,
    tracking,
)
from .law_kernels import composite_update, period_sample, prediction_error, rls_update


@kernel("void(f8[::1], i8[::1], f8[::1], f8[::1])")
def step_advance(buf, ix, flat, rates):
    """The period's end: the impedance state (ImpedanceModel.discretize's Φ, Γ, under the held F_e) and, for rbf,
    each network's weights (RBFAdaptiveController.advance: not while ‖r‖ is inside the dead zone), for parametric θ̂,
    advance by dt."""
    o_e, o_next, o_phi, o_gam, o_f = ix[at.S_EPS], ix[at.S_EPS_NEXT], ix[at.S_PHI], ix[at.S_GAM], ix[at.S_F_E]
    eps, eps_next = buf[o_e:o_e + 6].reshape((2, 3)), buf[o_next:o_next + 6].reshape((2, 3))
    impedance_advance(buf[o_phi:o_phi + 4].reshape((2, 2)), buf[o_gam:o_gam + 2], eps, buf[o_f:o_f + 3], eps_next)
    eps[:, :] = eps_next
    kind = int(buf[at.P_KIND])
    if kind == at.KIND_PARAMETRIC:  # θ̂ += dt θ̂̇, the rate held over the period (ParametricController.advance)
        for i in range(flat.shape[0]):
            flat[i] += buf[at.P_DT] * rates[i]
        return
    if kind != at.KIND_RBF or not adapts(buf[ix[at.S_R]:ix[at.S_R] + 3], buf[at.P_DEAD_ZONE]):
        return
    a, b = 9 * (ix[at.S_PHI_Z] - ix[at.S_PHI_Q]), 9 * (ix[at.S_Z] - ix[at.S_PHI_Z])
    sigma, radius, dt = buf[at.P_SIGMA], buf[at.P_PROJECTION], buf[at.P_DT]
    adapt_weights(flat[:a], rates[:a], sigma, radius, dt)  # D̂_x, Ĉ_x, Ĝ_x: each network its own projection
    adapt_weights(flat[a:a + b], rates[a:a + b], sigma, radius, dt)
    adapt_weights(flat[a + b:], rates[a + b:], sigma, radius, dt)


@kernel("void(f8[::1], i8[::1], f8[:], f8[:])")
def sample_period(buf, ix, q, dq):
    """The sample of the period that just ended (law_kernels.period_sample) into the buffer's slots S_SAMPLE_Q, _DQ,
    _DX, _DDX and _Y: from the measurements :func:`hold_sample` kept at its start, this period's q [rad] and q̇
    [rad/s], and ẋ and F_e in the buffer (the laws with a prediction error, of the rbf and parametric controllers)."""
    n, v, o = q.shape[0], buf, ix
    dt = buf[at.P_T] - buf[at.P_T_PREV]
    sq, sdq = v[o[at.S_SAMPLE_Q]:o[at.S_SAMPLE_Q] + n], v[o[at.S_SAMPLE_DQ]:o[at.S_SAMPLE_DQ] + n]
    sdx, sddx, sy = v[o[at.S_SAMPLE_DX]:o[at.S_SAMPLE_DX] + 3], v[o[at.S_SAMPLE_DDX]:o[at.S_SAMPLE_DDX] + 3], \
        v[o[at.S_SAMPLE_Y]:o[at.S_SAMPLE_Y] + 3]
    period_sample(v[o[at.S_PREV_Q]:o[at.S_PREV_Q] + n], v[o[at.S_PREV_DQ]:o[at.S_PREV_DQ] + n],
                  v[o[at.S_PREV_DX]:o[at.S_PREV_DX] + 3], v[o[at.S_PREV_FE]:o[at.S_PREV_FE] + 3], q, dq,
                  v[o[at.S_DX]:o[at.S_DX] + 3], v[o[at.S_F_E]:o[at.S_F_E] + 3], v[o[at.S_PREV_FX]:o[at.S_PREV_FX] + 3],
                  dt, sq, sdq, sdx, sddx, sy)


@kernel("void(f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:], f8[:, :], f8[:], f8[::1], f8[:, ::1], i8)")
def learn_from_period(buf, ix, q, dq, cq, nbq, cz, nbz, flat, cov, c_form):
    """A law with a prediction error (control/laws.py: ``composite``, ``rls``), as RBFAdaptiveController.force runs
    it before eq. (23): where the previous period's sample is held and the law is due (Law.due), the period's
    sample from its two ends (law_kernels.period_sample), its regressor Ψ and error ε (prediction_error), and the
    law's update of the weights ``flat`` (and, for rls, of the covariance ``cov``). The activations' slots of the
    buffer serve as scratch: eq. (23) writes them next."""
    law = int(buf[at.P_LAW])
    if law == at.LAW_TRACKING or buf[at.P_HAS_PREV] == 0.0:
        return
    if law == at.LAW_RLS:
        buf[at.P_LAW_COUNT] += 1.0
        if buf[at.P_RLS_GAIN] == 0.0 or int(buf[at.P_LAW_COUNT]) % int(buf[at.P_EVERY]) != 0:
            return
    elif buf[at.P_COMPOSITE] == 0.0:
        return
    n = q.shape[0]
    dt = buf[at.P_T] - buf[at.P_T_PREV]
    v, o = buf, ix  # (short names for the many slices)
    sample_period(buf, ix, q, dq)
    sq, sdq = v[o[at.S_SAMPLE_Q]:o[at.S_SAMPLE_Q] + n], v[o[at.S_SAMPLE_DQ]:o[at.S_SAMPLE_DQ] + n]
    sdx, sddx, sy = v[o[at.S_SAMPLE_DX]:o[at.S_SAMPLE_DX] + 3], v[o[at.S_SAMPLE_DDX]:o[at.S_SAMPLE_DDX] + 3], \
        v[o[at.S_SAMPLE_Y]:o[at.S_SAMPLE_Y] + 3]
    o_pq, o_pz, o_z, o_end = o[at.S_PHI_Q], o[at.S_PHI_Z], o[at.S_Z], o[at.S_F_WALL]
    lq, lz = o_pz - o_pq, o_z - o_pz
    a, b = 9 * lq, 9 * lz
    wd, wc, wg = flat[:a].reshape((3, 3, lq)), flat[a:a + b].reshape((3, 3, lz)), flat[a + b:].reshape((3, lq))
    psi, err = v[o[at.S_PSI]:o[at.S_ERR]], v[o[at.S_ERR]:o[at.S_ERR] + 3]
    prediction_error(sq, sdq, sdx, sddx, sy, cq, nbq, cz, nbz, c_form, wd, wc, wg, v[o_pq:o_pz], v[o_pz:o_z], psi, err,
                     v[o_z:o_end])
    if law == at.LAW_COMPOSITE:
        composite_update(wd, wc, wg, psi, err, dt * buf[at.P_COMPOSITE])
    else:
        rls_update(wd, wc, wg, cov, psi, err, buf[at.P_RLS_GAIN], buf[at.P_FORGETTING], buf[at.P_MAX_COV],
                   v[o[at.S_P_PSI]:o[at.S_GAIN]], v[o[at.S_GAIN]:o[at.S_COLUMNS]])


@kernel("void(f8[::1], i8[::1], f8[:], f8[:])")
def hold_sample(buf, ix, q, dq):
    """Keep this period's measured q, q̇, ẋ, F_e, its F_x and t for the next period's sample (a law with a prediction
    error: RBFAdaptiveController keeps them after eq. 21)."""
    if int(buf[at.P_LAW]) == at.LAW_TRACKING:
        return
    n = q.shape[0]
    for i in range(n):
        buf[ix[at.S_PREV_Q] + i], buf[ix[at.S_PREV_DQ] + i] = q[i], dq[i]
    for i in range(3):
        buf[ix[at.S_PREV_DX] + i], buf[ix[at.S_PREV_FE] + i] = buf[ix[at.S_DX] + i], buf[ix[at.S_F_E] + i]
        buf[ix[at.S_PREV_FX] + i] = buf[ix[at.S_F_X] + i]
    buf[at.P_T_PREV], buf[at.P_HAS_PREV] = buf[at.P_T], 1.0


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:, :])")
def task_front(k, bound_checked, buf, ix, q, dq, jac, ref):
    """The step's start, every law alike: where the law or the posture task needs the model (exact, the posture
    task, parametric on a redundant arm) its Λ_x, μ_x, p_x and J̄ from D, C, G, J̇ in the buffer, with the
    singularity guard, else the guard's cheap bound alone; ẋ = J q̇ (eq. 2) and the impedance model's x_d, ẋ_d, ẍ_d
    (eq. 16). Returns OK or SINGULAR_BOUND (as :func:`task_torque`)."""
    n = q.shape[0]
    kind, posture = int(buf[at.P_KIND]), buf[at.P_POSTURE] != 0.0
    o_dx, o_f = ix[at.S_DX], ix[at.S_F_E]
    dx, f_e = buf[o_dx:o_dx + 3], buf[o_f:o_f + 3]
    o_lam, o_mu, o_p, o_jbar = ix[at.S_LAMBDA], ix[at.S_MU], ix[at.S_P], ix[at.S_JBAR]
    lam, mu, p = buf[o_lam:o_lam + 9].reshape((3, 3)), buf[o_mu:o_mu + 9].reshape((3, 3)), buf[o_p:o_p + 3]
    jbar = buf[o_jbar:o_jbar + 3 * n].reshape((n, 3))
    o_m, o_c, o_g, o_jd = ix[at.S_MASS], ix[at.S_CORIOLIS], ix[at.S_GRAVITY], ix[at.S_JAC_DOT]
    if kind == at.KIND_EXACT or posture or (kind == at.KIND_PARAMETRIC and n > 3):  # the model's task-space matrices
        bound = operational_space(buf[o_m:o_m + n * n].reshape((n, n)), buf[o_c:o_c + n * n].reshape((n, n)),
                                  buf[o_g:o_g + n], jac[:3], buf[o_jd:o_jd + 3 * n].reshape((3, n)), lam, mu, p, jbar)
    else:
        bound = condition_bound(jac[:3])
    if bound_checked == 0 and not bound <= buf[at.P_MAX_COND]:
        return at.SINGULAR_BOUND
    task_velocity(jac, dq, dx)  # ẋ = J q̇ (eq. 2)
    o_e, o_xd, o_dxd, o_ddxd = ix[at.S_EPS], ix[at.S_X_D], ix[at.S_DX_D], ix[at.S_DDX_D]
    impedance_outputs(ref[k, 0:3], ref[k, 3:6], ref[k, 6:9], buf[o_e:o_e + 6].reshape((2, 3)), f_e, buf[at.P_INV_M],
                      buf[at.P_B_M], buf[at.P_K_M], buf[o_xd:o_xd + 3], buf[o_dxd:o_dxd + 3],
                      buf[o_ddxd:o_ddxd + 3])  # eq. (16)
    return at.OK


@kernel("void(f8[::1], i8[::1], f8[:], f8[:], f8[:, :])")
def task_back(buf, ix, q, dq, jac):
    """The step's end, every law alike: τ = Jᵀ F_x (eq. 4), on a redundant arm with the posture task through the
    null space, τ = Jᵀ F_x + Nᵀ τ₀, into ``buf`` (slot S_TAU)."""
    n = q.shape[0]
    o_fx, o_tau, o_task = ix[at.S_F_X], ix[at.S_TAU], ix[at.S_TAU_TASK]
    f_x, tau = buf[o_fx:o_fx + 3], buf[o_tau:o_tau + n]
    if buf[at.P_POSTURE] == 0.0:
        joint_torque(jac, f_x, tau)  # eq. (4)
        return
    tau_task, o_t0, o_jbar, o_g = buf[o_task:o_task + n], ix[at.S_TAU0], ix[at.S_JBAR], ix[at.S_GRAVITY]
    joint_torque(jac, f_x, tau_task)
    o_rest, o_kp, o_kd = ix[at.S_REST], ix[at.S_KP], ix[at.S_KD]
    posture_torque(buf[o_kp:o_kp + n * n].reshape((n, n)), buf[o_kd:o_kd + n * n].reshape((n, n)),
                   buf[o_rest:o_rest + n], q, dq, buf[o_g:o_g + n], buf[at.P_GRAVITY_COMP] != 0.0, buf[o_t0:o_t0 + n])
    null_space_torque(jac[:3], buf[o_jbar:o_jbar + 3 * n].reshape((n, 3)), tau_task, buf[o_t0:o_t0 + n],
                      tau)  # τ = Jᵀ F_x + Nᵀ τ₀


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], f8[::1], "
        "f8[::1], f8[:, ::1], f8[:, :], f8[:, :], f8[:], i8)")
def task_torque(k, bound_checked, buf, ix, q, dq, jac, ref, cq, nbq, cz, nbz, flat, rates, cov, d_hat, c_hat, g_hat,
                c_form):
    """Period ``k``'s τ [N m] into ``buf`` (slot S_TAU), from q, q̇, the tip's J (its first 3 rows used) and the x,
    F_e already in ``buf`` (S_X, S_F_E), and for exact or the posture task the model's D, C, G, J̇ (S_MASS ...):
    :func:`task_front`, the force law of eq. (21), :func:`task_back` (parametric's law needs the C++ model's
    regressor: the fused period's ``rbfcontrol/sim/engine/parametric_period.py`` runs it between the two instead).
    ``ref`` (steps + 1, 9): x_c, ẋ_c, ẍ_c; ``flat``, ``rates``: the networks' weights and their rates
    (RBFNetworks.flat's layout; empty for pd and exact); ``cov``: the rls law's covariance P (0×0 for the other laws),
    t [s] in buf[P_T]; ``d_hat``, ``c_hat``, ``g_hat``: the learned matrices
    (outputs). Nothing advances.

    Returns OK, or SINGULAR_BOUND where the cheap bound of cond(J) exceeds the limit, or J D⁻¹ Jᵀ cannot be
    inverted, and ``bound_checked`` is 0: the caller checks with the SVD (and raises, as the reference does) and
    calls again with 1."""
    status = task_front(k, bound_checked, buf, ix, q, dq, jac, ref)
    if status != at.OK:
        return status
    kind = int(buf[at.P_KIND])
    o_x, o_dx, o_f = ix[at.S_X], ix[at.S_DX], ix[at.S_F_E]
    x, dx, f_e = buf[o_x:o_x + 3], buf[o_dx:o_dx + 3], buf[o_f:o_f + 3]
    o_xd, o_dxd, o_ddxd = ix[at.S_X_D], ix[at.S_DX_D], ix[at.S_DDX_D]
    x_d, dx_d, ddx_d = buf[o_xd:o_xd + 3], buf[o_dxd:o_dxd + 3], buf[o_ddxd:o_ddxd + 3]
    o_fx, o_r = ix[at.S_F_X], ix[at.S_R]
    f_x, r = buf[o_fx:o_fx + 3], buf[o_r:o_r + 3]
    if kind == at.KIND_RBF:
        learn_from_period(buf, ix, q, dq, cq, nbq, cz, nbz, flat, cov, c_form)  # a law's own term, before eq. (23)
        o_pq, o_pz, o_z, o_pcq, o_end = ix[at.S_PHI_Q], ix[at.S_PHI_Z], ix[at.S_Z], ix[at.S_PHI_CQ], ix[at.S_F_WALL]
        lq, lz = o_pz - o_pq, o_z - o_pz
        a, b = 9 * lq, 9 * lz
        rbf_control_step(q, dq, x, dx, x_d, dx_d, ddx_d, f_e, buf[at.P_LAM], buf[at.P_K], buf[at.P_KS],
                         buf[at.P_BOUNDARY], cq, nbq, cz, nbz, flat[:a].reshape((3, 3, lq)),
                         flat[a:a + b].reshape((3, 3, lz)), flat[a + b:].reshape((3, lq)), buf[at.P_GAMMA],
                         buf[at.P_M], buf[at.P_N], buf[o_pq:o_pz], buf[o_pz:o_z], buf[o_z:o_pcq], f_x, r, d_hat,
                         c_hat, g_hat, rates[:a].reshape((3, 3, lq)), rates[a:a + b].reshape((3, 3, lz)),
                         rates[a + b:].reshape((3, lq)), c_form, buf[o_pcq:o_end])  # eqs. (18)-(21), (23)
        hold_sample(buf, ix, q, dq)
    else:
        o_err, o_dxr, o_ddxr, o_mod = ix[at.S_E], ix[at.S_DX_R], ix[at.S_DDX_R], ix[at.S_MODEL]
        dx_r, ddx_r, model = buf[o_dxr:o_dxr + 3], buf[o_ddxr:o_ddxr + 3], buf[o_mod:o_mod + 3]
        tracking(x_d, dx_d, ddx_d, x, dx, buf[at.P_LAM], buf[o_err:o_err + 3], r, dx_r, ddx_r)  # eqs. (18)-(20)
        if kind == at.KIND_EXACT:
            o_lam, o_mu, o_p = ix[at.S_LAMBDA], ix[at.S_MU], ix[at.S_P]
            model_force(buf[o_lam:o_lam + 9].reshape((3, 3)), buf[o_mu:o_mu + 9].reshape((3, 3)), buf[o_p:o_p + 3],
                        ddx_r, dx_r, model)
        else:
            for i in range(3):
                model[i] = 0.0
        control_law(model, f_e, r, buf[at.P_K], buf[at.P_KS], buf[at.P_BOUNDARY], f_x)  # eq. (21)
    task_back(buf, ix, q, dq, jac)
    return at.OK


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:], f8[:], f8[:, :], f8[:, :], f8[:], f8[:, :], "
        "f8[:], f8[::1], f8[::1], f8[:, ::1], f8[:, :], f8[:, :], f8[:], i8)")
def task_step(k, bound_checked, buf, ix, q, dq, jac, tip, f_e, ref, cq, nbq, cz, nbz, flat, rates, cov, d_hat, c_hat,
              g_hat, c_form):
    """A controller's step ``k`` (TaskSpaceTorque.step): x = ``tip`` [m], F_e = ``f_e`` [N], :func:`task_torque`,
    for rbf the weights' norm before they advance (buf[P_WEIGHT_NORM]), :func:`step_advance`. Returns
    :func:`task_torque`'s status (nothing advanced unless OK)."""
    o_x, o_f = ix[at.S_X], ix[at.S_F_E]
    for i in range(3):
        buf[o_x + i], buf[o_f + i] = tip[i], f_e[i]
    status = task_torque(k, bound_checked, buf, ix, q, dq, jac, ref, cq, nbq, cz, nbz, flat, rates, cov, d_hat, c_hat,
                         g_hat, c_form)
    if status != at.OK:
        return status
    if int(buf[at.P_KIND]) == at.KIND_RBF:
        buf[at.P_WEIGHT_NORM] = math.sqrt(sum_of_squares(flat))
    step_advance(buf, ix, flat, rates)
    return at.OK
