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
    ``F_e = K_e δ n`` (eq. 25: ``F_e = K_e (x - x_e)`` along n, zero tangentially, frictionless), plus with a
    damping B_e [N s/m] ``B_e δ̇ n`` (δ̇ = n · ẋ), the sum never pulling (≥ 0).

    Attributes:
        position_m: p, the wall surface along the normal [m] (paper: x = 1 m).
        normal: unit normal n pointing into the wall (paper: +x).
        stiffness_n_m: K_e [N/m] (paper: 800 N/m).
        damping_n_s_m: B_e [N s/m] (paper: 0, a pure spring).
        contact: ``spring`` (eq. 25 applied at the tip, in either plant) or ``mujoco`` (MuJoCo's soft contact
            between a sphere at the tip and a box: :mod:`rbfcontrol.sim.mujoco_contact`).
        friction: μ [-] of MuJoCo's contact (the spring wall is frictionless).
    """

    position_m: float = 1.0
    normal: tuple[float, float, float] = (1.0, 0.0, 0.0)
    stiffness_n_m: float = 800.0
    damping_n_s_m: float = 0.0
    contact: str = "spring"
    friction: float = 0.0

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, dtype=float)
        norm = float(np.linalg.norm(n)) if n.shape == (3,) else 0.0
        if not (np.isfinite(norm) and norm > 1e-9):
            raise InputError(f"must be a finite non-zero 3-vector, got {self.normal!r}", key="wall.normal")
        if not (np.isfinite(self.stiffness_n_m) and self.stiffness_n_m >= 0 and np.isfinite(self.position_m)):
            raise InputError(f"stiffness must be finite and >= 0 N/m, position finite; got {self.stiffness_n_m!r}, "
                             f"{self.position_m!r}", key="wall")
        if not (np.isfinite(self.damping_n_s_m) and self.damping_n_s_m >= 0):
            raise InputError(f"must be finite and >= 0 N s/m, got {self.damping_n_s_m!r}", key="wall.damping")
        if not (np.isfinite(self.friction) and self.friction >= 0):
            raise InputError(f"must be finite and >= 0, got {self.friction!r}", key="wall.friction")
        object.__setattr__(self, "normal", tuple(float(c) for c in n / norm))  # a unit normal, always

    @property
    def normal_array(self) -> FloatArray:
        return np.asarray(self.normal, dtype=float)

    def penetration_m(self, x_m: FloatArray) -> float:
        """δ = n · x - p [m]; positive inside the wall."""
        n = self.normal
        return float(n[0] * x_m[0] + n[1] * x_m[1] + n[2] * x_m[2]) - self.position_m

    def push_n(self, x_m: FloatArray, dx_m_s: FloatArray | None = None) -> float:
        """K_e δ (+ B_e δ̇ at the tip's velocity ``dx_m_s`` [m/s], ≥ 0) [N], the magnitude of F_e along the normal
        where the tip ``x_m`` [m] is inside the wall, else 0."""
        depth = self.penetration_m(x_m)  # eq. 25
        if depth <= 0.0:
            return 0.0
        push = self.stiffness_n_m * depth
        if self.damping_n_s_m and dx_m_s is not None:
            n = self.normal
            push = max(push + self.damping_n_s_m * float(n[0] * dx_m_s[0] + n[1] * dx_m_s[1] + n[2] * dx_m_s[2]), 0.0)
        return push

    def force(self, x_m: FloatArray, dx_m_s: FloatArray | None = None) -> FloatArray:
        """F_e [N] (3,), the force the robot at ``x_m`` (moving at ``dx_m_s``) exerts on the wall: K_e δ n
        (+ B_e δ̇ n)."""
        push = self.push_n(x_m, dx_m_s)
        return push * self.normal_array if push > 0.0 else np.zeros(3)
