"""Compiled kernel (numba) of the workspace matrices, eqs. (6)-(8), for a square 3×3 Jacobian.

numba's explicit signature (float64 arrays of any layout: Pinocchio returns column-major and strided
views) compiles it, or loads it from numba's cache, when this module is imported. It replaces some
30 NumPy calls of 0.5-2 µs each on 3×3 matrices with a few hundred nanoseconds of compiled loops.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit("f8(f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:, :], f8[:])", cache=True)
def workspace_matrices_3x3(mass, coriolis, gravity, jac, jac_dot, dx_out, cx_out, gx_out):
    """Eqs. (6)-(8), eq. (7) corrected, for a 3×3 J; returns the Frobenius condition number
    ‖J‖_F ‖J⁻¹‖_F (inf for a singular J, outputs then untouched)."""
    a00, a01, a02 = jac[0, 0], jac[0, 1], jac[0, 2]
    a10, a11, a12 = jac[1, 0], jac[1, 1], jac[1, 2]
    a20, a21, a22 = jac[2, 0], jac[2, 1], jac[2, 2]
    c00 = a11 * a22 - a12 * a21
    c01 = a12 * a20 - a10 * a22
    c02 = a10 * a21 - a11 * a20
    det = a00 * c00 + a01 * c01 + a02 * c02
    if det == 0.0:
        return np.inf
    inv = np.empty((3, 3))
    inv[0, 0], inv[0, 1], inv[0, 2] = c00, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11
    inv[1, 0], inv[1, 1], inv[1, 2] = c01, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12
    inv[2, 0], inv[2, 1], inv[2, 2] = c02, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10
    norm_j = 0.0
    norm_inv = 0.0
    for i in range(3):
        for j in range(3):
            inv[i, j] /= det
            norm_j += jac[i, j] * jac[i, j]
            norm_inv += inv[i, j] * inv[i, j]
    # D J⁻¹ and (C - D J⁻¹ J̇), then J⁻ᵀ (·) J⁻¹ -- explicit loops: no BLAS call for 3×3
    d_jinv = np.zeros((3, 3))
    inner = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += mass[i, m] * inv[m, j]
            d_jinv[i, j] = acc
    for i in range(3):
        for j in range(3):
            acc = coriolis[i, j]
            for m in range(3):
                acc -= d_jinv[i, m] * jac_dot[m, j]
            inner[i, j] = acc
    for i in range(3):
        g_acc = 0.0
        for m in range(3):
            g_acc += inv[m, i] * gravity[m]
        gx_out[i] = g_acc  # (8)
        for j in range(3):
            d_acc = 0.0
            c_acc = 0.0
            for m in range(3):
                d_acc += inv[m, i] * d_jinv[m, j]  # (6): J⁻ᵀ D J⁻¹
                for p in range(3):
                    c_acc += inv[m, i] * inner[m, p] * inv[p, j]  # (7), corrected
            dx_out[i, j] = d_acc
            cx_out[i, j] = c_acc
    return math.sqrt(norm_j * norm_inv)
