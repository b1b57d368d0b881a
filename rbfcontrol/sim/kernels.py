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


@kernel("i8(i8, f8[:], f8[:], f8[:], f8[:, :], f8[:], f8[:])")
def actuate(k, tau_cmd, tau_max, rate_dt, ring, last, out):
    """The torque [N m] the plant receives in period ``k`` from the controller's ``tau_cmd`` (sim/actuator.py): the
    command of period k − d (d = the ``ring``'s rows − 1; the first command before k = d), moved by at most
    ``rate_dt`` (τ̇_max dt [N m]) from the last applied torque ``last`` (from period 1 on), then clipped to
    ±``tau_max``; into ``out`` and ``last``. ``inf`` is no limit. Returns 1 where a joint was clipped, plus 2 where the
    rate limit moved one."""
    rows = ring.shape[0]
    ring[k % rows, :] = tau_cmd
    source = ring[(k - rows + 1) % rows] if k >= rows - 1 else ring[0]
    flags = 0
    for j in range(tau_cmd.shape[0]):
        t = source[j]
        if k > 0:
            if t > last[j] + rate_dt[j]:
                t = last[j] + rate_dt[j]
                flags |= 2
            elif t < last[j] - rate_dt[j]:
                t = last[j] - rate_dt[j]
                flags |= 2
        if t > tau_max[j]:
            t = tau_max[j]
            flags |= 1
        elif t < -tau_max[j]:
            t = -tau_max[j]
            flags |= 1
        out[j] = t
        last[j] = t
    return flags


@kernel("void(i8, f8[:], f8[:], f8[:], f8[:], f8, f8, i8, f8[:], f8[:], f8[:], f8[:])")
def measure_joints(k, q, dq, noise, resolution, alpha, dt, difference, prev_q, filtered, q_out, dq_out):
    """The joint sensors' reading in period ``k`` (sim/encoder.py): q + ``noise`` [rad] quantized to ``resolution``
    [rad] (0: not), into ``q_out``; the rates q̇ [rad/s] as they are, or (``difference``) the measured q's finite
    difference through the first-order filter ``f ← f + alpha (raw − f)``, which starts at the true q̇ in period 0;
    ``prev_q`` and ``filtered`` hold the sensors' state."""
    n = q.shape[0]
    for j in range(n):
        value = q[j] + noise[j]
        if resolution[j] > 0.0:
            value = resolution[j] * math.floor(value / resolution[j] + 0.5)
        q_out[j] = value
    for j in range(n):
        if difference == 0:
            dq_out[j] = dq[j]
            continue
        if k == 0:
            filtered[j] = dq[j]
        else:
            filtered[j] += alpha * ((q_out[j] - prev_q[j]) / dt - filtered[j])
        dq_out[j] = filtered[j]
        prev_q[j] = q_out[j]
