"""Compiled kernels of the plant's RK4: the stage states and the combination of stage rates (the 1 kHz
path).

An explicit signature: from the compiled library, or numba's cache (:mod:`rbfcontrol.compiled`), when this
module is imported. The kernels write into arrays the caller gives and return nothing: a compiled function that
returns arrays pays the boxing of each (about 1 µs a call from Python), more than its arithmetic.
"""

from __future__ import annotations

import math

from ..compiled import kernel
from ..control.kernels import wall_push


@kernel("void(" + ", ".join(["f8[:]"] * 9) + ", f8, f8[:], f8[:])")
def rk4_combine(q, dq, v2, v3, v4, a1, a2, a3, a4, h, q_out, dq_out):
    """The RK4 update of (q, q̇) from the stage rates (q̇ stages v, q̈ stages a) into ``q_out``, ``dq_out``."""
    s = h / 6.0
    for i in range(q.size):
        q_out[i] = q[i] + s * (dq[i] + 2.0 * v2[i] + 2.0 * v3[i] + v4[i])
        dq_out[i] = dq[i] + s * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i])


@kernel("void(f8[:], f8[:], f8[:], f8[:], f8, f8[:], f8[:])")
def rk4_stage(q, dq, v, a, c, q_out, v_out):
    """An RK4 stage's state (q + c v, q̇ + c a) from the step's start (q, q̇) and the last stage's rates, into
    ``q_out``, ``v_out``."""
    for i in range(q.size):
        q_out[i] = q[i] + c * v[i]
        v_out[i] = dq[i] + c * a[i]


@kernel("void(f8[:], f8[:, :], f8[:], f8[:], f8, f8, f8[:])")
def wall_reaction(tau, jac, tip, normal, wall_pos, stiffness, out):
    """``out`` = τ − Jᵀ F_e with F_e = K_e δ n the wall's force (eq. 25, :func:`rbfcontrol.control.kernels.wall_push`)
    where the tip is inside it; τ itself outside. ``jac``: the tip's J (its first 3 rows: the linear part),
    ``tip``: x [m]."""
    push = wall_push(normal, wall_pos, stiffness, tip)
    if not push > 0.0:
        out[:] = tau
        return
    for j in range(tau.size):
        out[j] = tau[j] - push * (normal[0] * jac[0, j] + normal[1] * jac[1, j] + normal[2] * jac[2, j])


@kernel("b1(f8[:], f8[:], f8[:], f8[:], f8[:], f8, f8)")
def state_ok(q, dq, x, x_d, f_x, max_rate_sq, max_error_sq):
    """The fast check of :func:`rbfcontrol.sim.guards.guard`: |q̇|² < ``max_rate_sq``, |x_d − x|² <
    ``max_error_sq`` and q, F_x finite (NaN fails every comparison)."""
    rate = 0.0
    for v in dq:
        rate += v * v
    error = 0.0
    for i in range(3):
        e = x_d[i] - x[i]
        error += e * e
    total = 0.0
    for v in q:
        total += v * v
    for v in f_x:
        total += v * v
    return rate < max_rate_sq and error < max_error_sq and math.isfinite(total)
