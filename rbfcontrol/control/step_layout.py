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

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

# scalars of buf (indices)
P_DT, P_INV_M, P_B_M, P_K_M, P_LAM, P_K, P_KS, P_BOUNDARY, P_GAMMA, P_M, P_N = range(11)
P_WALL_K, P_WALL_POS, P_MAX_COND, P_MAX_WEIGHT, P_MAX_RATE_SQ, P_MAX_ERROR_SQ, P_WEIGHT_NORM, P_STATUS = range(11, 19)
SCALARS = 19
# slots of ix: the offsets in buf of its vectors, then the columns of rows
(S_PHI, S_GAM, S_NORMAL, S_EPS, S_EPS_NEXT, S_X, S_DX, S_F_TRUE, S_X_D, S_DX_D, S_DDX_D, S_F_X, S_R, S_TAU,
 S_PHI_Q, S_PHI_Z, S_Z, S_PHI_CQ, S_END) = range(19)
(C_X_D, C_X, C_F_E, C_F_E_MEASURED, C_F_X, C_Q, C_DQ, C_TAU, C_WEIGHT_NORM, C_END) = range(19, 29)
SLOTS = 29
#: what the step and the period return (and rbf_periods leaves in buf[P_STATUS])
OK, SINGULAR_BOUND, WEIGHTS_RAN_AWAY, STATE_RAN_AWAY, PLANT_FAILED = 0, 1, 2, 3, 4

#: the vectors of ``buf``, in the order of the S_* slots (sizes in :func:`lay_out`); ``f_true`` holds the F_e [N]
#: the step reads (the wall's, measured or true)
VECTOR_SLOTS = ("phi", "gam", "normal", "eps", "eps_next", "x", "dx", "f_true", "x_d", "dx_d", "ddx_d", "f_x", "r",
                "tau", "phi_q", "phi_z", "z", "phi_cq")
#: the logged quantities of a row, in the order of the C_* slots (3 columns each, n for joints)
ROW_COLUMNS = ("x_d", "x", "F_e", "F_e_measured", "F_x", "q", "dq", "tau", "weight_norm")


@dataclass
class StepBuffer:
    """A laid-out buffer: ``buf`` and ``ix`` (module docstring), and :meth:`view` of a vector by name."""

    buf: FloatArray
    ix: IntArray

    def view(self, name: str) -> FloatArray:
        slot = VECTOR_SLOTS.index(name)
        return self.buf[self.ix[slot]:self.ix[slot + 1]]

    @property
    def row_width(self) -> int:
        return int(self.ix[C_END])


def lay_out(n: int, basis_q: int, basis_z: int, basis_cq: int, scalars: dict[int, float]) -> StepBuffer:
    """The buffer for an arm of ``n`` joints and networks of ``basis_q`` nodes in q, ``basis_z`` activations of
    Ĉ_x and ``basis_cq`` nodes of Ĉ_x's layer, with the scalars ``{P_*: value}`` set and every vector zero."""
    sizes = {"phi": 4, "gam": 2, "eps": 6, "eps_next": 6, "tau": n, "phi_q": basis_q, "phi_z": basis_z, "z": 2 * n,
             "phi_cq": basis_cq}
    ix = np.zeros(SLOTS, dtype=np.int64)
    offset = SCALARS
    for slot, name in enumerate(VECTOR_SLOTS):
        ix[slot] = offset
        offset += sizes.get(name, 3)
    ix[S_END] = offset
    widths = {"q": n, "dq": n, "tau": n, "weight_norm": 1}
    column = 0
    for slot, name in enumerate(ROW_COLUMNS, start=C_X_D):
        ix[slot] = column
        column += widths.get(name, 3)
    ix[C_END] = column
    buf = np.zeros(offset)
    for index, value in scalars.items():
        buf[index] = value
    return StepBuffer(buf, ix)
