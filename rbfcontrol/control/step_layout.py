"""The buffer of the compiled task-space step (:mod:`.torque_step`) and of the fused period built on it
(:mod:`rbfcontrol.sim.engine.period_kernels`): one float array ``buf`` of scalars and small vectors at the
offsets of an index array ``ix``, and the columns of a logged row. It lives apart from the kernels, so that a
buffer can be laid out without loading them; :func:`lay_out` lays one out and fills what is fixed for a run.

A compiled call pays for each argument it is given (about 0.3 µs an array), so the step takes one buffer, not 30.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..model.regressor import PER_BODY
from .controllers import Controller, RBFAdaptiveController
from .parametric import ParametricController
from .posture import PostureTask

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

# scalars of buf (indices)
P_DT, P_INV_M, P_B_M, P_K_M, P_LAM, P_K, P_KS, P_BOUNDARY, P_GAMMA, P_M, P_N = range(11)
P_WALL_K, P_WALL_POS, P_MAX_COND, P_MAX_WEIGHT, P_MAX_RATE_SQ, P_MAX_ERROR_SQ, P_WEIGHT_NORM, P_STATUS = range(11, 19)
#: the force law (KIND_*), the adaptation's options (σ [1/s], the projection's radius, the dead zone [m/s]), the
#: posture task (0 off, 1 on) and its gravity compensation (0, 1)
P_KIND, P_SIGMA, P_PROJECTION, P_DEAD_ZONE, P_POSTURE, P_GRAVITY_COMP = range(19, 25)
#: the force sensor (the fused period's): the noise's σ [N], and whether a dropout holds the last value (1) or
#: reads 0 (0)
P_NOISE, P_DROP_HOLD = range(25, 27)
#: the adaptive law with a prediction error (LAW_*), its gains (laws.PredictionGains: γ_p [1/s], ρ, λ, the periods
#: between two rls updates, the bound on P's mean diagonal), the periods it has counted (Law.due), whether the
#: previous period's sample is held (0, 1), t [s] of this step and of the held sample
P_LAW, P_COMPOSITE, P_RLS_GAIN, P_FORGETTING, P_EVERY, P_MAX_COV, P_LAW_COUNT, P_HAS_PREV, P_T, P_T_PREV = range(27, 37)
#: the plant's drives (sim/actuator.py): whether a limit or a delay acts (0, 1), whether a joint has a velocity limit
P_DRIVES, P_REFLEX = range(37, 39)
#: the joint sensors (sim/encoder.py): whether they change what the controller reads (0, 1), the velocity filter's α,
#: whether the rates are the filtered difference (0, 1), and the period they last read (a period run again reads
#: nothing new)
P_ENCODER, P_ALPHA, P_DIFFERENCE, P_ENCODER_K = range(39, 43)
#: the parametric controller's friction columns: their v [rad/s] (0: none)
P_FRICTION_V = 43
SCALARS = 44
#: the adaptive laws (laws.LAWS), by the code P_LAW holds
LAW_TRACKING, LAW_COMPOSITE, LAW_RLS = 0, 1, 2
LAW_CODES = {"tracking": LAW_TRACKING, "composite": LAW_COMPOSITE, "rls": LAW_RLS}
#: the force laws, by the code P_KIND holds
KIND_PD, KIND_EXACT, KIND_RBF, KIND_PARAMETRIC = 0, 1, 2, 3
KINDS = {"pd": KIND_PD, "exact": KIND_EXACT, "nominal": KIND_EXACT, "rbf": KIND_RBF,  # nominal: exact's law
         "parametric": KIND_PARAMETRIC}
# slots of ix: the offsets in buf of its vectors, then the columns of rows
(S_PHI, S_GAM, S_NORMAL, S_EPS, S_EPS_NEXT, S_X, S_DX, S_F_E, S_X_D, S_DX_D, S_DDX_D, S_F_X, S_R, S_TAU,
 S_PHI_Q, S_PHI_Z, S_Z, S_PHI_CQ, S_F_WALL, S_LAST, S_E, S_DX_R, S_DDX_R, S_MODEL, S_MASS, S_CORIOLIS, S_GRAVITY,
 S_JAC_DOT, S_LAMBDA, S_MU, S_P, S_JBAR, S_REST, S_KP, S_KD, S_TAU0, S_TAU_TASK, S_PREV_Q, S_PREV_DQ, S_PREV_DX,
 S_PREV_FE, S_PREV_FX, S_SAMPLE_Q, S_SAMPLE_DQ, S_SAMPLE_DX, S_SAMPLE_DDX, S_SAMPLE_Y, S_PSI, S_ERR, S_P_PSI,
 S_GAIN, S_COLUMNS, S_DQ_R, S_DDQ_R, S_Y_SL, S_THETA_FULL, S_END) = range(57)
(C_X_D, C_X, C_F_E, C_F_E_MEASURED, C_F_X, C_Q, C_DQ, C_TAU, C_TAU_CMD, C_WEIGHT_NORM, C_DRIVE_FLAGS, C_Q_MEASURED,
 C_DQ_MEASURED, C_END) = range(57, 71)
SLOTS = 71
#: what the step and the period return (and the periods leave in buf[P_STATUS])
OK, SINGULAR_BOUND, WEIGHTS_RAN_AWAY, STATE_RAN_AWAY, PLANT_FAILED, VELOCITY_LIMIT = 0, 1, 2, 3, 4, 5

#: the vectors of ``buf``, in the order of the S_* slots (sizes in :func:`lay_out`, 3 where not named there):
#: ``f_e`` holds the F_e [N] the step reads (the sensor's), ``f_wall`` the wall's (the fused period's), ``last`` the
#: sensor's last reading; ``mass``, ``coriolis``, ``gravity``, ``jac_dot`` the model's D, C, G, J̇ (row by row) and
#: ``lam``, ``mu``, ``p``, ``jbar`` its Λ_x, μ_x, p_x, J̄ for a model-based law or the posture task; ``rest``,
#: ``k_p``, ``k_d`` the posture task's q_rest, K_p, K_d and ``tau0`` its τ₀; ``prev_*`` the previous period's
#: measured q, q̇, ẋ, F_e and its F_x, ``sample_*`` the period's sample (laws.PeriodSample: mid-period q, q̇, ẋ, the
#: mean ẍ, y = F_x − F_e), ``psi`` and ``err`` its regressor Ψ and prediction error ε (a law with one), ``p_psi`` and
#: ``gain`` the rls update's P Ψ and gain; for parametric, ``psi`` is J̄ᵀ Y (3×p), ``p_psi`` and ``gain`` p×3,
#: ``columns`` Y_SL's columns θ̂ adapts (as floats), ``dq_r``, ``ddq_r`` the joint reference, ``y_sl`` Y_SL
#: (n × 10 bodies), ``theta_full`` θ̂'s full θ (for the log's D̂_x)
VECTOR_SLOTS = ("phi", "gam", "normal", "eps", "eps_next", "x", "dx", "f_e", "x_d", "dx_d", "ddx_d", "f_x", "r",
                "tau", "phi_q", "phi_z", "z", "phi_cq", "f_wall", "last", "e", "dx_r", "ddx_r", "model", "mass",
                "coriolis", "gravity", "jac_dot", "lam", "mu", "p", "jbar", "rest", "k_p", "k_d", "tau0", "tau_task",
                "prev_q", "prev_dq", "prev_dx", "prev_fe", "prev_fx", "sample_q", "sample_dq", "sample_dx",
                "sample_ddx", "sample_y", "psi", "err", "p_psi", "gain", "columns", "dq_r", "ddq_r", "y_sl",
                "theta_full")
#: the logged quantities of a row, in the order of the C_* slots (3 columns each, n for joints)
ROW_COLUMNS = ("x_d", "x", "F_e", "F_e_measured", "F_x", "q", "dq", "tau", "tau_cmd", "weight_norm", "drive_flags",
               "q_measured", "dq_measured")


@dataclass
class StepBuffer:
    """A laid-out buffer: ``buf`` and ``ix`` (module docstring), and :meth:`view` of a vector by name."""

    buf: FloatArray
    ix: IntArray

    def view(self, name: str) -> FloatArray:
        slot = VECTOR_SLOTS.index(name)
        return self.buf[self.ix[slot]:self.ix[slot + 1]]

    def matrix(self, name: str, rows: int) -> FloatArray:
        """The vector ``name`` as the matrix of ``rows`` rows it holds row by row (a view)."""
        return self.view(name).reshape(rows, -1)

    @property
    def row_width(self) -> int:
        return int(self.ix[C_END])


def lay_out(n: int, basis_q: int, basis_z: int, basis_cq: int, scalars: dict[int, float], regressor: int = 0,
            parametric: tuple[int, int] = (0, 0)) -> StepBuffer:
    """The buffer for an arm of ``n`` joints and networks of ``basis_q`` nodes in q, ``basis_z`` activations of
    Ĉ_x and ``basis_cq`` nodes of Ĉ_x's layer, a law's regressor of ``regressor`` entries (0: no law with a
    prediction error), the parametric controller's Y_SL columns and θ̂'s bodies' entries (``parametric``; 0, 0 for
    the others), with the scalars ``{P_*: value}`` set and every vector zero."""
    full, bodies = parametric
    sizes = {"phi": 4, "gam": 2, "eps": 6, "eps_next": 6, "tau": n, "phi_q": basis_q, "phi_z": basis_z, "z": 2 * n,
             "phi_cq": basis_cq, "mass": n * n, "coriolis": n * n, "gravity": n, "jac_dot": 6 * n, "lam": 9, "mu": 9,
             "jbar": 3 * n, "rest": n, "k_p": n * n, "k_d": n * n, "tau0": n, "tau_task": n, "prev_q": n,
             "prev_dq": n, "sample_q": n, "sample_dq": n, "psi": regressor,
             "p_psi": regressor, "gain": regressor, "columns": bodies, "dq_r": n if full else 0,
             "ddq_r": n if full else 0, "y_sl": n * full, "theta_full": full}
    ix = np.zeros(SLOTS, dtype=np.int64)
    offset = SCALARS
    for slot, name in enumerate(VECTOR_SLOTS):
        ix[slot] = offset
        offset += sizes.get(name, 3)
    ix[S_END] = offset
    widths = {"q": n, "dq": n, "tau": n, "tau_cmd": n, "weight_norm": 1, "drive_flags": 1, "q_measured": n,
              "dq_measured": n}
    column = 0
    for slot, name in enumerate(ROW_COLUMNS, start=C_X_D):
        ix[slot] = column
        column += widths.get(name, 3)
    ix[C_END] = column
    buf = np.zeros(offset)
    for index, value in scalars.items():
        buf[index] = value
    return StepBuffer(buf, ix)


def lay_out_law(law: Controller, n: int, dt_s: float, impedance: tuple[float, float, float], max_condition: float,
                posture: PostureTask | None) -> StepBuffer:
    """The buffer of a task-space step of ``law`` (pd, exact, rbf or parametric: its gains, an rbf law's networks,
    adaptation options and adaptive law, parametric's Γ_θ, law, friction columns and Y_SL's columns) on an arm of
    ``n`` joints at the period ``dt_s`` [s], with the impedance model's 1/M, B, K (``impedance``), the singularity
    limit and a redundant arm's posture task (or None)."""
    g = law.gains
    inv_m, b_m, k_m = impedance
    scalars = {P_DT: dt_s, P_INV_M: inv_m, P_B_M: b_m, P_K_M: k_m, P_LAM: g.lambda_1_s, P_K: g.k_n_s_m,
               P_KS: g.k_s_n, P_BOUNDARY: g.boundary_layer_m_s, P_MAX_COND: max_condition, P_KIND: KINDS[law.name],
               P_POSTURE: float(posture is not None),
               P_GRAVITY_COMP: float(posture is not None and posture.gravity_compensation)}
    sizes, regressor, parametric = (0, 0, 0), 0, (0, 0)
    if isinstance(law, ParametricController):
        pg = law.prediction
        scalars.update({P_GAMMA: law.gamma_theta, P_LAW: LAW_CODES[law.law], P_COMPOSITE: pg.composite_1_s,
                        P_RLS_GAIN: pg.rls_gain, P_FORGETTING: pg.forgetting, P_EVERY: pg.every,
                        P_MAX_COV: pg.max_covariance, P_FRICTION_V: law.friction_velocity_rad_s or 0.0})
        regressor, parametric = 3 * law.theta.size, (PER_BODY * (law.robot.model.njoints - 1), law.bodies)
    if isinstance(law, RBFAdaptiveController):
        a, net, pg = law.adaptation, law.networks, law.law.gains
        scalars.update({P_GAMMA: a.gamma, P_M: a.m, P_N: a.n, P_SIGMA: a.sigma_1_s, P_PROJECTION: a.projection,
                        P_DEAD_ZONE: a.dead_zone_m_s, P_LAW: LAW_CODES[law.law.name], P_COMPOSITE: pg.composite_1_s,
                        P_RLS_GAIN: pg.rls_gain, P_FORGETTING: pg.forgetting, P_EVERY: pg.every,
                        P_MAX_COV: pg.max_covariance})
        sizes = (net.d.layer.size, net.c_size, net.c.layer.size)
        regressor = net.flat.size // 3 if law.law.name != "tracking" else 0
    layout = lay_out(n, *sizes, scalars, regressor, parametric)
    if isinstance(law, ParametricController):
        layout.view("columns")[:] = law.base.columns if law.base is not None else np.arange(parametric[0])
    if posture is not None:
        layout.view("rest")[:] = posture.rest_rad
        layout.matrix("k_p", n)[:] = posture.k_p
        layout.matrix("k_d", n)[:] = posture.k_d
    return layout
