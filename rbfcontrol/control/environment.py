"""The environment: a stiff wall (eqs. 17 and 25).

Sign convention (the paper's F_e, eqs. 16, 21, 22): F_e is the force the robot exerts on the
environment; the robot feels ``-F_e``, i.e. ``τ_ext = -Jᵀ F_e``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import InputError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Wall:
    """A half-space ``n · x >= p`` of stiffness K_e (eq. 25), pushing back along its normal only.

    The robot is free where ``n · x < p``; past the surface, by ``δ = n · x - p > 0``, it presses with
    ``F_e = K_e δ n`` (eq. 25: ``F_e = K_e (x - x_e)`` along n, zero tangentially, frictionless).

    Attributes:
        position_m: p, the wall surface along the normal [m] (paper: x = 1 m).
        normal: unit normal n pointing into the wall (paper: +x).
        stiffness_n_m: K_e [N/m] (paper: 800 N/m).
    """

    position_m: float = 1.0
    normal: tuple[float, float, float] = (1.0, 0.0, 0.0)
    stiffness_n_m: float = 800.0

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        norm = float(np.linalg.norm(n)) if n.shape == (3,) else 0.0
        if not (np.isfinite(norm) and norm > 1e-9):
            raise InputError(f"must be a finite non-zero 3-vector, got {self.normal!r}", key="wall.normal")
        if not (np.isfinite(self.stiffness_n_m) and self.stiffness_n_m >= 0 and np.isfinite(self.position_m)):
            raise InputError(f"stiffness must be finite and >= 0 N/m, position finite; got {self.stiffness_n_m!r}, "
                             f"{self.position_m!r}", key="wall")
        object.__setattr__(self, "normal", tuple(float(c) for c in n / norm))  # a unit normal, always

    @property
    def normal_array(self) -> FloatArray:
        return np.asarray(self.normal, dtype=float)

    def penetration_m(self, x_m: FloatArray) -> float:
        """δ = n · x - p [m]; positive inside the wall."""
        n = self.normal
        return float(n[0] * x_m[0] + n[1] * x_m[1] + n[2] * x_m[2]) - self.position_m

    def push_n(self, x_m: FloatArray) -> float:
        """K_e δ [N], the magnitude of F_e along the normal where the tip ``x_m`` [m] is inside the wall, else 0."""
        depth = self.penetration_m(x_m)  # eq. 25
        return self.stiffness_n_m * depth if depth > 0.0 else 0.0

    def force(self, x_m: FloatArray) -> FloatArray:
        """F_e [N] (3,), the force the robot at ``x_m`` exerts on the wall: K_e δ n."""
        push = self.push_n(x_m)
        return push * self.normal_array if push > 0.0 else np.zeros(3)
