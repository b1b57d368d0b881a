"""Compiled kernel (numba) of the plant's RK4 combination of stage rates (the 1 kHz path).

An explicit signature: compiled, or loaded from numba's cache, when this module is imported.
"""

from __future__ import annotations

from numba import njit


@njit("UniTuple(f8[:], 2)(" + ", ".join(["f8[:]"] * 9) + ", f8)", cache=True)
def rk4_combine(q, dq, v2, v3, v4, a1, a2, a3, a4, h):
    """The RK4 update of (q, q̇) from the stage rates (q̇ stages v, q̈ stages a)."""
    s = h / 6.0
    return q + s * (dq + 2.0 * v2 + 2.0 * v3 + v4), dq + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
