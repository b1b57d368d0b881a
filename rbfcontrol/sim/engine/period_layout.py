"""The layout of :func:`rbfcontrol.sim.engine.period_kernels.rbf_period`'s buffer ``buf`` and index array ``ix``, apart
from the kernels so that :mod:`rbfcontrol.sim.engine.fused_period` can lay them out without loading the kernels."""

# scalars of buf (indices)
P_DT, P_INV_M, P_B_M, P_K_M, P_LAM, P_K, P_KS, P_BOUNDARY, P_GAMMA, P_M, P_N = range(11)
P_WALL_K, P_WALL_POS, P_MAX_COND, P_MAX_WEIGHT, P_MAX_RATE_SQ, P_MAX_ERROR_SQ, P_WEIGHT_NORM, P_STATUS = range(11, 19)
SCALARS = 19
# slots of ix: the offsets in buf of its vectors, then the columns of rows
(S_PHI, S_GAM, S_NORMAL, S_EPS, S_EPS_NEXT, S_X, S_DX, S_F_TRUE, S_X_D, S_DX_D, S_DDX_D, S_F_X, S_R, S_TAU,
 S_PHI_Q, S_PHI_Z, S_Z, S_PHI_CQ, S_END) = range(19)
(C_X_D, C_X, C_F_E, C_F_E_MEASURED, C_F_X, C_Q, C_DQ, C_TAU, C_WEIGHT_NORM, C_END) = range(19, 29)
SLOTS = 29
#: what rbf_period returns (and rbf_periods leaves in buf[P_STATUS])
OK, SINGULAR_BOUND, WEIGHTS_RAN_AWAY, STATE_RAN_AWAY, PLANT_FAILED = 0, 1, 2, 3, 4
