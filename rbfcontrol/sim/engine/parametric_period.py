"""The parametric (Slotine and Li) controller's step in the fused period (:mod:`.period_kernels`): between the
task-space step's start and end (:func:`rbfcontrol.control.torque_step.task_front`, ``task_back``), the law of
:class:`~rbfcontrol.control.parametric.ParametricController` on θ̂ (the ``flat`` argument of the period: the
controller's own ``theta``, updated in place, with its ``covariance`` for rls).

Y_SL comes from the C++ copy of the controllers' arm (``plant_step.cpp``: rbf_plant_regressor, Pinocchio's
``computeJointTorqueRegressor`` by polarisation), J̄ from its D, C, G, J̇ (rbf_plant_dynamics: J⁻¹ on 3 joints,
Khatib's J̄ on more), and the rest is :mod:`rbfcontrol.control.parametric_kernels`. The reference is the controller's
NumPy on Pinocchio's Python API (``tests/test_parametric_compiled.py`` compares the two).
"""

from __future__ import annotations

import math

import numpy as np

from ...compiled import kernel, using_library
from ...control import step_layout as at
from ...control.kernels import control_law, tracking
from ...control.parametric_kernels import (
    expand_theta,
    joint_reference,
    parametric_composite,
    parametric_error,
    parametric_force,
    parametric_rls,
    task_regressor,
)
from ...control.torque_step import hold_sample, sample_period, task_back, task_front
from ...model.kernels import inverse_3x3, operational_space

if not using_library():  # numba compiles here (the library's builder, jit mode): the calls into the C++ plant
    from .native_call import call_dynamics, call_kinematics, call_parameter_matrices, call_regressor


@kernel("i8(f8[::1], i8[::1], f8[:], f8[:], f8[::1], f8[:, ::1], i8, i8, i8, i8)")
def parametric_learn(buf, ix, q, dq, theta, cov, kin_fn, dynamics_fn, regressor_fn, model):
    """The law's own term on the period that just ended (ParametricController._learn), where it is due: the period's
    sample (law_kernels.period_sample), J, J̄ and J̇ at its q, q̇, the task's share of q̈ = J̄ (ẍ − J̇ q̇), Ψ = J̄ᵀ Y(q,
    q̇, q̈) (Y_SL with q̇_r = q̇), ε = Ψ θ̂ − y, and composite's step or rls's update of θ̂ (and P). q, q̇: this
    period's measurement; ẋ and F_e in the buffer. Returns 0, or PLANT_FAILED where a C++ call failed."""
    law = int(buf[at.P_LAW])
    if law == at.LAW_TRACKING or (buf[at.P_HAS_PREV] != 0.0 and buf[at.P_T_PREV] == buf[at.P_T]):
        return at.OK  # no law of its own, or a period run again (its sample is held: it learned from it once)
    buf[at.P_LAW_COUNT] += 1.0  # the periods the controller has counted (ParametricController._due)
    if buf[at.P_HAS_PREV] == 0.0:
        return at.OK
    if law == at.LAW_RLS and (buf[at.P_RLS_GAIN] == 0.0 or int(buf[at.P_LAW_COUNT]) % int(buf[at.P_EVERY]) != 0):
        return at.OK
    if law == at.LAW_COMPOSITE and buf[at.P_COMPOSITE] == 0.0:
        return at.OK
    n, v, o = q.shape[0], buf, ix
    dt = buf[at.P_T] - buf[at.P_T_PREV]
    sample_period(buf, ix, q, dq)
    sq, sdq = v[o[at.S_SAMPLE_Q]:o[at.S_SAMPLE_Q] + n], v[o[at.S_SAMPLE_DQ]:o[at.S_SAMPLE_DQ] + n]
    sddx, sy = v[o[at.S_SAMPLE_DDX]:o[at.S_SAMPLE_DDX] + 3], v[o[at.S_SAMPLE_Y]:o[at.S_SAMPLE_Y] + 3]
    jac_cols, tip = np.empty((n, 6)), np.empty(3)  # J (6×n) column by column, as rbf_plant_kinematics writes it
    mass, coriolis, gravity, jac_dot = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty((6, n))
    lam, mu, p, jbar = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((n, 3))
    if (call_kinematics(kin_fn, model, sq, jac_cols, tip) != 0
            or call_dynamics(dynamics_fn, model, sq, sdq, 1, mass, coriolis, gravity, jac_dot) != 0):
        return at.PLANT_FAILED
    if n == 3:
        inverse_3x3(jac_cols.T[:3], jbar)
    else:
        operational_space(mass, coriolis, gravity, jac_cols.T[:3], jac_dot[:3], lam, mu, p, jbar)
    ddq = v[o[at.S_DDQ_R]:o[at.S_DDQ_R] + n]
    joint_reference(jbar, jac_dot[:3], sdq, v[0:0], sddx, ddq)  # the task's share of q̈ (all of it on 3 joints)
    y_sl = v[o[at.S_Y_SL]:o[at.S_THETA_FULL]].reshape((n, -1))
    if call_regressor(regressor_fn, model, sq, sdq, sdq, ddq, y_sl) != 0:
        return at.PLANT_FAILED
    size = theta.shape[0]
    psi, err = v[o[at.S_PSI]:o[at.S_PSI] + 3 * size].reshape((3, size)), v[o[at.S_ERR]:o[at.S_ERR] + 3]
    task_regressor(y_sl, v[o[at.S_COLUMNS]:o[at.S_DQ_R]], sdq, buf[at.P_FRICTION_V], jbar, psi)
    parametric_error(psi, theta, sy, err)  # [N]
    if law == at.LAW_COMPOSITE:
        parametric_composite(psi, err, theta, dt * buf[at.P_COMPOSITE])
    else:
        p_psi = v[o[at.S_P_PSI]:o[at.S_GAIN]].reshape((size, 3))
        gain = v[o[at.S_GAIN]:o[at.S_COLUMNS]].reshape((size, 3))
        parametric_rls(psi, err, theta, cov, buf[at.P_RLS_GAIN], buf[at.P_FORGETTING], buf[at.P_MAX_COV], p_psi, gain)
    return at.OK


@kernel("i8(i8, i8, f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[:, :], f8[::1], f8[::1], f8[:, ::1], i8, i8, i8, i8)")
def parametric_torque(k, bound_checked, buf, ix, q, dq, jac, ref, theta, rates, cov, kin_fn, dynamics_fn,
                      regressor_fn, model):
    """Period ``k``'s τ [N m] into ``buf`` (slot S_TAU) for the parametric controller, as
    :func:`rbfcontrol.control.torque_step.task_torque` does for the others (the same arguments, D, C, G, J̇ of the
    current state in the buffer): the step's start, the law's own term (:func:`parametric_learn`), eqs. (18)-(20),
    q̇_r = J̄ ẋ_r, q̈_r = J̄ (ẍ_r − J̇ q̇_r), Y_SL, the model terms J̄ᵀ Y_SL θ̂ and θ̂'s rate, eq. (21), the sample held
    and the step's end. ``theta``, ``rates``, ``cov``: θ̂, its rate and rls's P. Nothing advances. Returns OK,
    SINGULAR_BOUND (as task_torque) or PLANT_FAILED (a C++ call failed)."""
    status = task_front(k, bound_checked, buf, ix, q, dq, jac, ref)
    if status != at.OK:
        return status
    status = parametric_learn(buf, ix, q, dq, theta, cov, kin_fn, dynamics_fn, regressor_fn, model)
    if status != at.OK:
        return status
    n, v, o = q.shape[0], buf, ix
    x, dx, f_e = v[o[at.S_X]:o[at.S_X] + 3], v[o[at.S_DX]:o[at.S_DX] + 3], v[o[at.S_F_E]:o[at.S_F_E] + 3]
    x_d, dx_d, ddx_d = v[o[at.S_X_D]:o[at.S_X_D] + 3], v[o[at.S_DX_D]:o[at.S_DX_D] + 3], \
        v[o[at.S_DDX_D]:o[at.S_DDX_D] + 3]
    f_x, r, model_f = v[o[at.S_F_X]:o[at.S_F_X] + 3], v[o[at.S_R]:o[at.S_R] + 3], v[o[at.S_MODEL]:o[at.S_MODEL] + 3]
    dx_r, ddx_r = v[o[at.S_DX_R]:o[at.S_DX_R] + 3], v[o[at.S_DDX_R]:o[at.S_DDX_R] + 3]
    tracking(x_d, dx_d, ddx_d, x, dx, buf[at.P_LAM], v[o[at.S_E]:o[at.S_E] + 3], r, dx_r, ddx_r)  # eqs. (18)-(20)
    jbar = v[o[at.S_JBAR]:o[at.S_JBAR] + 3 * n].reshape((n, 3))
    if n == 3:  # J⁻¹ (on more joints, task_front's J̄ of the model)
        inverse_3x3(jac[:3], jbar)
    dq_r, ddq_r = v[o[at.S_DQ_R]:o[at.S_DQ_R] + n], v[o[at.S_DDQ_R]:o[at.S_DDQ_R] + n]
    joint_reference(jbar, v[o[at.S_JAC_DOT]:o[at.S_JAC_DOT] + 3 * n].reshape((3, n)), dq_r, dx_r, ddx_r, ddq_r)
    y_sl = v[o[at.S_Y_SL]:o[at.S_THETA_FULL]].reshape((n, -1))
    if call_regressor(regressor_fn, model, q, dq, dq_r, ddq_r, y_sl) != 0:
        return at.PLANT_FAILED
    size = theta.shape[0]
    psi = v[o[at.S_PSI]:o[at.S_PSI] + 3 * size].reshape((3, size))
    task_regressor(y_sl, v[o[at.S_COLUMNS]:o[at.S_DQ_R]], dq, buf[at.P_FRICTION_V], jbar, psi)
    parametric_force(psi, theta, r, buf[at.P_GAMMA], model_f, rates)
    control_law(model_f, f_e, r, buf[at.P_K], buf[at.P_KS], buf[at.P_BOUNDARY], f_x)  # eq. (21)
    hold_sample(buf, ix, q, dq)
    task_back(buf, ix, q, dq, jac)
    return at.OK


@kernel("i8(f8[::1], i8[::1], f8[:], f8[:], f8[:, :], f8[::1], i8, i8, f8[:])")
def parametric_matrices(buf, ix, q, dq, jac, theta, matrices_fn, model, out):
    """θ̂'s D̂_x, Ĉ_x, Ĝ_x at (q, q̇) into ``out`` (21: D̂_x, Ĉ_x row by row, then Ĝ_x; NaN where J D̂⁻¹ Jᵀ cannot be
    inverted), as ParametricController.learned_matrices gives them (ParameterModel.matrices: D, C, G of θ̂'s full θ
    by the regressor, rbf_plant_parameter_matrices, then the workspace's with the model's J and the J̇ in the
    buffer): the log's learned matrices. Returns OK or PLANT_FAILED."""
    n, v, o = q.shape[0], buf, ix
    full = v[o[at.S_THETA_FULL]:o[at.S_END]]
    expand_theta(theta, v[o[at.S_COLUMNS]:o[at.S_DQ_R]], full)
    mass, coriolis, gravity = np.empty((n, n)), np.empty((n, n)), np.empty(n)
    lam, mu, p, jbar = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((n, 3))
    if call_parameter_matrices(matrices_fn, model, q, dq, full, mass, coriolis, gravity) != 0:
        return at.PLANT_FAILED
    bound = operational_space(mass, coriolis, gravity, jac[:3], v[o[at.S_JAC_DOT]:o[at.S_JAC_DOT] + 3 * n].reshape(
        (3, n)), lam, mu, p, jbar)
    if not math.isfinite(bound):
        for i in range(21):
            out[i] = np.nan
        return at.OK
    for i in range(9):
        out[i], out[9 + i] = lam[i // 3, i % 3], mu[i // 3, i % 3]
    for i in range(3):
        out[18 + i] = p[i]
    return at.OK
