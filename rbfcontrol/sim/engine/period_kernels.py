"""A period of the closed loop in one compiled call (:mod:`rbfcontrol.sim.engine.fused_period`), for every
controller the compiled step implements (:mod:`rbfcontrol.control.torque_step`).

:meth:`rbfcontrol.sim.loop.ClosedLoop.control` and ``advance`` make some 40 calls from Python a period (kernels,
small NumPy operations, the log's rows): on a 2-core machine about 70 µs of a 140 µs period, while their
arithmetic is a few µs. :func:`task_period` does the same steps in the same order: measure x and the wall's F_e
(eq. 25), the force sensor's reading (its noise drawn before the run, in the order the sensor draws it), for
exact the model's D, C, G and J̇ from the C++ model, for the posture task alone its D and G (``plant_step.cpp``:
rbf_plant_dynamics), the controller's compiled step (:func:`~rbfcontrol.control.torque_step.task_torque`; for
parametric :func:`~rbfcontrol.sim.engine.parametric_period.parametric_torque`, D, C, G, J̇ and Y_SL from the C++
model), the log's row, the guards, then the impedance state and the weights advance by dt
(:func:`~rbfcontrol.control.torque_step.step_advance`).
:func:`task_periods` adds the C++ plant's steps between periods.

Its small vectors and scalars live in one buffer ``buf`` at the offsets of ``ix``
(:mod:`rbfcontrol.control.step_layout`), its logged rows in ``rows`` (columns at ``ix``) and the matrices in
``mats`` (42 columns: the learned D̂_x, Ĉ_x row by row, then Ĝ_x; the model's D_x, C_x, G_x the same way, where
exact computed them).
"""

from __future__ import annotations

import math

import numpy as np

from ...compiled import kernel, using_library
from ...control import step_layout as at
from ...control.kernels import sum_of_squares, wall_push
from ...control.torque_step import step_advance, task_torque
from ...model.kernels import operational_space
from ..kernels import actuate, measure_joints, state_ok
from .parametric_period import parametric_matrices, parametric_torque

if not using_library():  # numba compiles here (the library's builder, jit mode): the calls into the C++ plant
    from .native_call import call_contact, call_dynamics, call_kinematics, call_step

#: the arguments after q, q̇, J and the tip (the networks, the outputs, the log, the sensor, the model)
_REST = ("f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], f8[::1], f8[::1], f8[:, ::1], f8[:, :], f8[:, :], f8[:], "
         "f8[:, ::1], f8[:, ::1], i8, i8, f8[:, ::1], i8[::1], f8[:, ::1], f8[:, ::1], f8[:, :], f8[::1], i8, i8, i8, "
         "i8, i8, i8, i8, i8")


@kernel(f"i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:], {_REST})")
def task_period(k, bound_checked, buf, ix, q, dq, jac, tip, ref, cq, nbq, cz, nbz, flat, rates, cov, d_hat, c_hat,
                g_hat, rows, mats, c_form, log_true, noise, dropped, drive, enc, jac_m, tip_m, kin_fn, kin_model,
                dynamics_fn, model, regressor_fn, matrices_fn, contact_fn, contact_plant):
    """Steps 1-4 and 6 of :mod:`rbfcontrol.sim.loop`'s period ``k``, τ into ``buf`` (slot S_TAU). ``jac``: the tip's
    6×n J at q (its first 3 rows used), ``tip``: x [m], ``ref`` (steps + 1, 9): x_c, ẋ_c, ẍ_c; ``flat``, ``rates``: the
    networks' weights and their rates (RBFNetworks.flat's layout, empty for pd and exact), ``cov`` the rls law's
    covariance (0×0 for the other laws); ``d_hat``, ``c_hat``, ``g_hat``: the learned matrices (outputs); ``noise``
    (steps, 3): the sensor's noise of each period it reads, ``dropped`` (steps,): 1 where the sensor is out;
    ``drive`` (5 + d, n): the drives' τ_max [N m], τ̇_max dt [N m], last applied τ, q̇_max [rad/s] and the delay's
    ring of d + 1 commands (sim/actuator.py); ``enc`` (5 + steps, n): the joint sensors' resolution, last q,
    filtered rate, reading q and q̇, then each period's noise (sim/encoder.py), ``jac_m`` (6×n), ``tip_m``: the
    controller's J and x at the reading, by ``kin_fn``, ``kin_model`` (rbf_plant_kinematics of a C++ copy of the
    controller's arm; 0, 0 without sensors nor parametric); ``dynamics_fn``, ``model``: the address of
    rbf_plant_dynamics and the C++ model of the controller's arm (0, 0 where the law needs no model);
    ``regressor_fn``, ``matrices_fn``: its rbf_plant_regressor and rbf_plant_parameter_matrices (parametric's; else
    0, 0): parametric's step is :func:`rbfcontrol.sim.engine.parametric_period.parametric_torque`, the logged D̂_x,
    Ĉ_x, Ĝ_x those of θ̂ after it advanced. ``contact_fn``, ``contact_plant``: rbf_mujoco_contact and the MuJoCo
    plant whose own contact gives F_e (0, 0: eq. 25's spring here).

    Returns OK, or where it stopped: VELOCITY_LIMIT (a joint rate past the drives' limit at period k's start:
    nothing done), SINGULAR_BOUND (the step's cheap singularity bound failed and ``bound_checked`` is 0: nothing
    advanced, the caller checks and calls again with 1), WEIGHTS_RAN_AWAY or STATE_RAN_AWAY (the row is written,
    nothing advanced: the caller says which, or, where :func:`rbfcontrol.sim.guards.guard` finds nothing, calls
    :func:`~rbfcontrol.control.torque_step.step_advance` and goes on)."""
    n = q.shape[0]
    if buf[at.P_REFLEX] != 0.0:  # the drives' reflex (sim/actuator.py): a joint past its velocity limit stops the arm
        for j in range(n):
            if not abs(dq[j]) <= drive[3, j]:
                return at.VELOCITY_LIMIT
    o_x, o_fe, o_fw, o_n, o_last = ix[at.S_X], ix[at.S_F_E], ix[at.S_F_WALL], ix[at.S_NORMAL], ix[at.S_LAST]
    x, f_e, f_wall, normal, last = buf[o_x:o_x + 3], buf[o_fe:o_fe + 3], buf[o_fw:o_fw + 3], buf[o_n:o_n + 3], \
        buf[o_last:o_last + 3]
    for i in range(3):  # x from the placement just computed
        x[i] = tip[i]
    if contact_fn != 0:  # the plant's own contact (MuJoCo's: rbf_mujoco_contact), robot on wall
        if call_contact(contact_fn, contact_plant, q, dq, f_wall) != 0:
            return at.PLANT_FAILED
    else:
        push = wall_push(normal, buf[at.P_WALL_POS], buf[at.P_WALL_K], x)  # the wall's reaction (eq. 25)
        for i in range(3):
            f_wall[i] = push * normal[i]
    if dropped[k] != 0:  # the sensor (ForceSensor.read): out, holding its last reading or reading 0
        for i in range(3):
            f_e[i] = last[i] if buf[at.P_DROP_HOLD] != 0.0 else 0.0
    else:
        for i in range(3):
            f_e[i] = f_wall[i] + noise[k, i] if buf[at.P_NOISE] > 0.0 else f_wall[i]
            last[i] = f_e[i]
    q_c, dq_c, jac_c = q, dq, jac  # what the controller reads: the plant's state, or the joint sensors' reading
    encoder = buf[at.P_ENCODER] != 0.0
    if encoder:
        q_c, dq_c, jac_c = enc[3], enc[4], jac_m
        if buf[at.P_ENCODER_K] != k:  # once a period (a period run again reads nothing new)
            measure_joints(k, q, dq, enc[5 + k], enc[0], buf[at.P_ALPHA], buf[at.P_DT], int(buf[at.P_DIFFERENCE]),
                           enc[1], enc[2], q_c, dq_c)
            buf[at.P_ENCODER_K] = k
        if call_kinematics(kin_fn, kin_model, q_c, jac_m, tip_m) != 0:  # the controller's x and J at the reading
            return at.PLANT_FAILED
        for i in range(3):
            x[i] = tip_m[i]
    kind, posture = int(buf[at.P_KIND]), buf[at.P_POSTURE] != 0.0
    parametric = kind == at.KIND_PARAMETRIC
    model_based = kind == at.KIND_EXACT or posture or parametric
    o_m, o_c, o_g, o_jd = ix[at.S_MASS], ix[at.S_CORIOLIS], ix[at.S_GRAVITY], ix[at.S_JAC_DOT]
    exact = kind == at.KIND_EXACT
    if model_based:  # exact, parametric or the posture task reads the model: the posture task alone D and G
        if call_dynamics(dynamics_fn, model, q_c, dq_c, int(exact or parametric), buf[o_m:o_m + n * n],
                         buf[o_c:o_c + n * n],
                         buf[o_g:o_g + n], buf[o_jd:o_jd + 6 * n]) != 0:
            return at.PLANT_FAILED
    buf[at.P_T] = k * buf[at.P_DT]  # t_k as the loop computes it
    if parametric:
        status = parametric_torque(k, bound_checked, buf, ix, q_c, dq_c, jac_c, ref, flat, rates, cov, kin_fn,
                                   dynamics_fn, regressor_fn, model)
    else:
        status = task_torque(k, bound_checked, buf, ix, q_c, dq_c, jac_c, ref, cq, nbq, cz, nbz, flat, rates, cov,
                             d_hat, c_hat, g_hat, c_form)
    if encoder:  # x is the plant's again: the log's, the guards'
        for i in range(3):
            x[i] = tip[i]
    if status != at.OK:
        return status
    o_xd, o_fx, o_tau = ix[at.S_X_D], ix[at.S_F_X], ix[at.S_TAU]
    x_d, f_x, tau = buf[o_xd:o_xd + 3], buf[o_fx:o_fx + 3], buf[o_tau:o_tau + n]
    row = rows[k]
    c_cmd = ix[at.C_TAU_CMD]
    for j in range(n):
        row[c_cmd + j] = tau[j]
    flags = 0  # the drives: τ_cmd delayed, rate-limited and clipped into τ, which the plant receives
    if buf[at.P_DRIVES] != 0.0:
        flags = actuate(k, tau, drive[0], drive[1], drive[4:], drive[2], tau)
    row[ix[at.C_DRIVE_FLAGS]] = flags
    c_xd, c_x, c_fe, c_fem, c_fx = ix[at.C_X_D], ix[at.C_X], ix[at.C_F_E], ix[at.C_F_E_MEASURED], ix[at.C_F_X]
    for i in range(3):
        row[c_xd + i], row[c_x + i], row[c_fx + i] = x_d[i], x[i], f_x[i]
        row[c_fe + i], row[c_fem + i] = f_wall[i], f_e[i]
    c_q, c_dq, c_tau, c_qm, c_dqm = ix[at.C_Q], ix[at.C_DQ], ix[at.C_TAU], ix[at.C_Q_MEASURED], ix[at.C_DQ_MEASURED]
    for j in range(n):
        row[c_q + j], row[c_dq + j], row[c_tau + j] = q[j], dq[j], tau[j]
        row[c_qm + j], row[c_dqm + j] = q_c[j], dq_c[j]
    if log_true != 0 and kind == at.KIND_RBF:
        for i in range(9):
            mats[k, i], mats[k, 9 + i] = d_hat[i // 3, i % 3], c_hat[i // 3, i % 3]
        for i in range(3):
            mats[k, 18 + i] = g_hat[i]
    if log_true != 0 and exact:  # the model's D_x, C_x, G_x, which the law computed
        o_lam, o_mu, o_p = ix[at.S_LAMBDA], ix[at.S_MU], ix[at.S_P]
        for i in range(9):
            mats[k, 21 + i], mats[k, 30 + i] = buf[o_lam + i], buf[o_mu + i]
        for i in range(3):
            mats[k, 39 + i] = buf[o_p + i]
    if kind == at.KIND_RBF:
        wnorm = math.sqrt(sum_of_squares(flat))
        row[ix[at.C_WEIGHT_NORM]] = buf[at.P_WEIGHT_NORM] = wnorm
        if not wnorm < buf[at.P_MAX_WEIGHT]:
            return at.WEIGHTS_RAN_AWAY
    if not state_ok(q, dq, x, x_d, f_x, buf[at.P_MAX_RATE_SQ], buf[at.P_MAX_ERROR_SQ]):
        return at.STATE_RAN_AWAY
    step_advance(buf, ix, flat, rates)
    if log_true != 0 and parametric and parametric_matrices(buf, ix, q_c, dq_c, jac_c, flat, matrices_fn, model,
                                                            mats[k, :21]) != at.OK:
        return at.PLANT_FAILED
    return at.OK


@kernel(f"i8(i8, i8, i8, i8, i8, f8, i8, i8, f8[::1], i8[::1], f8[::1], f8[::1], f8[:, :], f8[::1], {_REST})")
def task_periods(k0, k1, step_fn, kinematics_fn, plant, h, substeps, integrator, buf, ix, q, dq, jac, tip, ref, cq,
                 nbq, cz, nbz, flat, rates, cov, d_hat, c_hat, g_hat, rows, mats, c_form, log_true, noise, dropped,
                 drive, enc, jac_m, tip_m, kin_fn, kin_model, dynamics_fn, model, regressor_fn, matrices_fn, contact_fn,
                 contact_plant):
    """Periods k0 .. k1 − 1 whole, plant included: :func:`task_period`, then ``substeps`` steps of ``h`` [s] (RK4,
    ``integrator`` 0, or semi-implicit Euler, 1) and the tip's J and position at the new state, both by the
    compiled plant ``plant`` through its functions' addresses (``plant_step.cpp``: rbf_plant_step,
    rbf_plant_kinematics). ``q``, ``q̇``, ``jac`` (6×n, column-major) and ``tip`` are updated in place, and must
    hold the state at k0 and its J and tip.

    Returns k1, or the period k where one stopped, its status in ``buf[P_STATUS]`` (:func:`task_period`'s, with
    nothing of period k advanced; or PLANT_FAILED, with period k's control half done)."""
    o_tau = ix[at.S_TAU]
    tau = buf[o_tau:o_tau + q.shape[0]]
    for k in range(k0, k1):
        status = task_period(k, 0, buf, ix, q, dq, jac, tip, ref, cq, nbq, cz, nbz, flat, rates, cov, d_hat, c_hat,
                             g_hat, rows, mats, c_form, log_true, noise, dropped, drive, enc, jac_m, tip_m,
                             kin_fn, kin_model, dynamics_fn, model, regressor_fn, matrices_fn, contact_fn,
                             contact_plant)
        if status != at.OK:
            buf[at.P_STATUS] = status
            return k
        if (call_step(step_fn, plant, q, dq, tau, h, substeps, integrator) != 0
                or call_kinematics(kinematics_fn, plant, q, jac, tip) != 0):
            buf[at.P_STATUS] = at.PLANT_FAILED
            return k
    buf[at.P_STATUS] = at.OK
    return k1


@kernel("void(i8, i8, i8, f8[:, ::1], f8[:, ::1], f8[:, :])")
def model_matrices(kinematics_fn, dynamics_fn, model, q, dq, out):
    """The model's D_x, C_x, G_x at the states (q [rad], q̇ [rad/s]) (S, n), as the period computes them for exact
    (J and J̇ at q, D, C, G, then Λ_x, μ_x, p_x), into ``out`` (S, 21: D_x, C_x row by row, then G_x; NaN where J
    D⁻¹ Jᵀ cannot be inverted): the learned-vs-true log after a run, its states all past the loop's singularity
    guard. ``kinematics_fn``, ``dynamics_fn``: rbf_plant_kinematics and rbf_plant_dynamics of the C++ ``model``."""
    count, n = q.shape
    jac_cols, tip = np.empty((n, 6)), np.empty(3)  # J (6×n) column by column, as rbf_plant_kinematics writes it
    mass, coriolis, gravity, jac_dot = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty((6, n))
    lam, mu, p, jbar = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((n, 3))
    for s in range(count):
        if (call_kinematics(kinematics_fn, model, q[s], jac_cols, tip) != 0
                or call_dynamics(dynamics_fn, model, q[s], dq[s], 1, mass, coriolis, gravity, jac_dot) != 0):
            out[s, :] = np.nan
            continue
        bound = operational_space(mass, coriolis, gravity, jac_cols.T[:3], jac_dot[:3], lam, mu, p, jbar)
        if not math.isfinite(bound):
            out[s, :] = np.nan
            continue
        for i in range(9):
            out[s, i], out[s, 9 + i] = lam[i // 3, i % 3], mu[i // 3, i % 3]
        for i in range(3):
            out[s, 18 + i] = p[i]
