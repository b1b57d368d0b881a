"""Reference trajectories x_c(t) in the workspace."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Spiral:
    """The paper's spiral, eq. (24), about ``center`` in the x-y plane, rising along z:

    ``x_c = cx + R cos(ω t)``, ``y_c = cy + R sin(ω t)``, ``z_c = cz + ż t``.
    The paper's values: centre (1, 1, 0) m, R = 0.3 m, ω = π rad/s, ż = 0.05 m/s. With ``z_rate_m_s = 0``
    it is a flat circle.

    Attributes:
        center_m: centre (3,) [m].
        radius_m: radius R [m].
        omega_rad_s: angular rate ω [rad/s].
        z_rate_m_s: rise rate ż [m/s].
    """

    center_m: tuple[float, float, float] = (1.0, 1.0, 0.0)
    radius_m: float = 0.3
    omega_rad_s: float = math.pi
    z_rate_m_s: float = 0.05

    def evaluate_many(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`evaluate` at many times ``t_s`` (N,): positions, velocities, accelerations (N, 3) each."""
        t = np.asarray(t_s, dtype=float)
        w, r = self.omega_rad_s, self.radius_m
        c, s = np.cos(w * t), np.sin(w * t)
        cx, cy, cz = self.center_m
        pos = np.column_stack((cx + r * c, cy + r * s, cz + self.z_rate_m_s * t))
        vel = np.column_stack((-r * w * s, r * w * c, np.full_like(t, self.z_rate_m_s)))
        acc = np.column_stack((-r * w * w * c, -r * w * w * s, np.zeros_like(t)))
        return pos, vel, acc

    def evaluate(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], velocity [m/s] and acceleration [m/s²] (3,) each at time ``t_s`` [s]."""
        w, r = self.omega_rad_s, self.radius_m
        c, s = math.cos(w * t_s), math.sin(w * t_s)
        cx, cy, cz = self.center_m
        pos = np.array([cx + r * c, cy + r * s, cz + self.z_rate_m_s * t_s])
        vel = np.array([-r * w * s, r * w * c, self.z_rate_m_s])
        acc = np.array([-r * w * w * c, -r * w * w * s, 0.0])
        return pos, vel, acc
