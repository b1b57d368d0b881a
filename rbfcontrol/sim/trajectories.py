"""Reference trajectories x_c(t) in the workspace: the paper's spiral (eq. 24) and a multisine for exciting
the networks. Anything with ``evaluate(t)`` and ``evaluate_many(t)`` (:class:`Reference`) can be a reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

from ..errors import InputError

FloatArray = npt.NDArray[np.float64]


class Reference(Protocol):
    """x_c(t): position [m], velocity [m/s], acceleration [m/s²]."""

    def evaluate(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def evaluate_many(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]: ...


@dataclass(frozen=True)
class Spiral:
    """The paper's spiral, eq. (24), about ``center`` in the x-y plane, rising along z:

    ``x_c = cx + R cos(ω t)``, ``y_c = cy + R sin(ω t)``, ``z_c = cz + ż t``.
    The paper's values: centre (1, 1, 0) m, R = 0.3 m, ω = π rad/s, ż = 0.05 m/s. With ``z_rate_m_s = 0``
    it is a flat circle. Beyond the paper, ``z_amplitude_m`` > 0 makes z oscillate instead of rising
    (``z_c = cz + A_z sin(ω_z t)``), so that a long run stays within reach.

    Attributes:
        center_m: centre (3,) [m].
        radius_m: radius R [m].
        omega_rad_s: angular rate ω [rad/s].
        z_rate_m_s: rise rate ż [m/s].
        z_amplitude_m: A_z [m] of the z oscillation (0: none).
        z_omega_rad_s: ω_z [rad/s] of the z oscillation.
    """

    center_m: tuple[float, float, float] = (1.0, 1.0, 0.0)
    radius_m: float = 0.3
    omega_rad_s: float = math.pi
    z_rate_m_s: float = 0.05
    z_amplitude_m: float = 0.0
    z_omega_rad_s: float = 0.0

    def evaluate_many(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`evaluate` at many times ``t_s`` (N,): positions, velocities, accelerations (N, 3) each."""
        t = np.asarray(t_s, dtype=float)
        w, r = self.omega_rad_s, self.radius_m
        c, s = np.cos(w * t), np.sin(w * t)
        cx, cy, cz = self.center_m
        pos = np.column_stack((cx + r * c, cy + r * s, cz + self.z_rate_m_s * t))
        vel = np.column_stack((-r * w * s, r * w * c, np.full_like(t, self.z_rate_m_s)))
        acc = np.column_stack((-r * w * w * c, -r * w * w * s, np.zeros_like(t)))
        if self.z_amplitude_m:
            a, wz = self.z_amplitude_m, self.z_omega_rad_s
            pos[:, 2] += a * np.sin(wz * t)
            vel[:, 2] += a * wz * np.cos(wz * t)
            acc[:, 2] -= a * wz * wz * np.sin(wz * t)
        return pos, vel, acc

    def evaluate(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], velocity [m/s] and acceleration [m/s²] (3,) each at time ``t_s`` [s]."""
        if self.z_amplitude_m:
            pos, vel, acc = self.evaluate_many(np.array([t_s]))
            return pos[0], vel[0], acc[0]
        w, r = self.omega_rad_s, self.radius_m
        c, s = math.cos(w * t_s), math.sin(w * t_s)
        cx, cy, cz = self.center_m
        pos = np.array([cx + r * c, cy + r * s, cz + self.z_rate_m_s * t_s])
        vel = np.array([-r * w * s, r * w * c, self.z_rate_m_s])
        acc = np.array([-r * w * w * c, -r * w * w * s, 0.0])
        return pos, vel, acc


@dataclass(frozen=True)
class MultiSine:
    """An exciting reference: per axis a finite Fourier series of one base frequency,

    ``x_c,i(t) = c_i + Σ_k A_ik sin(h_k ω₀ t + φ_ik)``,   i = x, y, z, k = 1..K,

    periodic with period 2π/ω₀. Beyond the paper: one periodic circle does not excite the networks enough to
    identify D_x and G_x; several harmonics per axis, out of phase, make the arm visit a volume.

    Attributes:
        center_m: c (3,) [m].
        omega_rad_s: ω₀ [rad/s], the base frequency.
        harmonics: h_k (K,) [-], whole numbers ≥ 1.
        amplitudes_m: A (3, K) [m].
        phases_rad: φ (3, K) [rad].
    """

    center_m: tuple[float, float, float]
    omega_rad_s: float
    harmonics: tuple[int, ...]
    amplitudes_m: tuple[tuple[float, ...], ...]
    phases_rad: tuple[tuple[float, ...], ...]

    def __post_init__(self) -> None:
        amps, phases = np.asarray(self.amplitudes_m, dtype=float), np.asarray(self.phases_rad, dtype=float)
        k = len(self.harmonics)
        if k == 0 or amps.shape != (3, k) or phases.shape != (3, k):
            raise InputError(f"amplitudes and phases must be 3 rows of {k} (one per harmonic), got "
                             f"{amps.shape} and {phases.shape}", key="trajectory")

    def evaluate_many(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Positions [m], velocities [m/s], accelerations [m/s²] (N, 3) at the times ``t_s`` (N,) [s]."""
        t = np.asarray(t_s, dtype=float)[:, None, None]
        w = np.asarray(self.harmonics, dtype=float)[None, None, :] * self.omega_rad_s  # (1, 1, K)
        amps = np.asarray(self.amplitudes_m, dtype=float)[None]  # (1, 3, K)
        angle = w * t + np.asarray(self.phases_rad, dtype=float)[None]
        pos = np.asarray(self.center_m, dtype=float) + np.sum(amps * np.sin(angle), axis=2)
        vel = np.sum(amps * w * np.cos(angle), axis=2)
        acc = -np.sum(amps * w * w * np.sin(angle), axis=2)
        return pos, vel, acc

    def evaluate(self, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position [m], velocity [m/s] and acceleration [m/s²] (3,) each at time ``t_s`` [s]."""
        pos, vel, acc = self.evaluate_many(np.array([t_s]))
        return pos[0], vel[0], acc[0]
