"""The drives between the controller and the plant (the ``[plant]`` table's ``torque_limit``, ``torque_rate_limit``,
``delay`` and ``velocity_limit``): what a real arm's joints do with a commanded torque.

In period k the plant receives τ_k = sat(rate(τ_cmd,k−d)):

1. ``delay`` d [periods]: the command computed from the measurement of period k − d (before period d, the first
   command: the drive holds it, as the arm starts at rest under its own gravity torques);
2. ``torque_rate_limit`` τ̇_max [N m/s]: at most τ̇_max dt from the last applied torque (from the second period);
3. ``torque_limit`` τ_max [N m]: clipped to ±τ_max (saturation).

``velocity_limit`` q̇_max [rad/s] is a reflex, as Franka's: a run whose joint rate passes it stops, naming when and
which joint. The controller's τ_cmd and the applied τ are both logged (``tau_cmd``, ``tau``), and the share of
periods with a joint at its torque limit or moved by the rate limit are metrics (``saturated_fraction``,
``rate_limited_fraction``). One kernel does steps 1-3 on both paths (:func:`rbfcontrol.sim.kernels.actuate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
SATURATED, RATE_LIMITED = 1, 2  #: the flags actuate returns
MAX_DELAY = 1000  #: [periods] at most (1 s at 1 kHz)


@dataclass(frozen=True)
class Drives:
    """The drives' limits (module docstring): each one value for every joint or one per joint (``inf``: none)."""

    torque_limit_n_m: tuple[float, ...] = (np.inf,)
    torque_rate_limit_n_m_s: tuple[float, ...] = (np.inf,)
    velocity_limit_rad_s: tuple[float, ...] = (np.inf,)
    delay: int = 0

    @property
    def none(self) -> bool:
        """Whether the plant receives the command as it is."""
        return self.delay == 0 and all(np.isinf(v).all() for v in (self.torque_limit_n_m,
                                                                    self.torque_rate_limit_n_m_s))

    @property
    def reflex(self) -> bool:
        """Whether a joint has a velocity limit."""
        return not np.isinf(self.velocity_limit_rad_s).all()

    def per_joint(self, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """τ_max [N m], τ̇_max [N m/s], q̇_max [rad/s] as (n,) arrays."""
        return tuple(np.broadcast_to(np.asarray(v, dtype=float), (n,)).copy()  # type: ignore[return-value]
                     for v in (self.torque_limit_n_m, self.torque_rate_limit_n_m_s, self.velocity_limit_rad_s))


class Actuator:
    """The drives' state on the general path (the command ring of the delay, the last applied torque), stepping
    :func:`rbfcontrol.sim.kernels.actuate`; the fused period keeps the same arrays in its buffer."""

    def __init__(self, drives: Drives, n: int, dt_s: float) -> None:
        from .kernels import actuate  # the kernels load with the first loop

        self._actuate = actuate
        self.tau_max, rate, _ = drives.per_joint(n)
        self.rate_dt = rate * dt_s  #: τ̇_max dt [N m]
        self.ring, self.last = np.zeros((drives.delay + 1, n)), np.zeros(n)

    def apply(self, k: int, tau_cmd: FloatArray) -> tuple[FloatArray, int]:
        """(τ [N m] the plant receives in period k, the flags of :func:`~rbfcontrol.sim.kernels.actuate`)."""
        out = np.empty_like(self.last)
        flags = int(self._actuate(k, np.ascontiguousarray(tau_cmd, dtype=float), self.tau_max, self.rate_dt,
                                  self.ring, self.last, out))
        return out, flags


def velocity_reflex(dq_rad_s: FloatArray, limit_rad_s: FloatArray, names: list[str]) -> str | None:
    """Why the reflex stops the arm at the joint rates q̇ [rad/s], or None while every joint is within its limit."""
    over = np.flatnonzero(~(np.abs(dq_rad_s) <= limit_rad_s))
    if not over.size:
        return None
    j = int(over[0])
    return (f"joint {j + 1} ({names[j]}) at {dq_rad_s[j]:.3g} rad/s passed its velocity limit "
            f"{limit_rad_s[j]:g} rad/s (plant.velocity_limit): the reflex stopped the arm")
