"""The compiled check of the loop's state, each period (:func:`rbfcontrol.sim.guards.guard` says which quantity ran
away).

An explicit signature: from the compiled library, or numba's cache (:mod:`rbfcontrol.compiled`), when this
module is imported. The kernels write into arrays the caller gives and return nothing: a compiled function that
returns arrays pays the boxing of each (about 1 µs a call from Python), more than its arithmetic.
"""

from __future__ import annotations

import math

from ..compiled import kernel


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
