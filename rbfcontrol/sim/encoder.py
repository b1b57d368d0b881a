"""The joint sensors (the scenario's ``[encoder]`` table; ``[sensor]`` is the force sensor's): what the controller
reads of q and q̇. The plant's q and q̇ stay in the log as ``q`` and ``dq``; the readings are ``q_measured`` and
``dq_measured``. The controller's x and J come from the measured q, the wall's from the true one.

- ``noise_std`` σ [rad]: white Gaussian noise on each joint's angle, drawn before the run from ``default_rng(seed)``
  (one block of (steps, n) draws), so a run is repeatable on either path;
- ``resolution`` r [rad]: the angle quantized to the nearest multiple of r (after the noise);
- ``velocity``: ``plant`` (the plant's q̇, as a perfect tachometer) or ``difference``: the measured q's finite
  difference (q_k − q_k−1)/dt through a first-order low-pass filter of cut-off ``velocity_cutoff`` f_c [Hz], as a
  drive computes it. Discretized exactly for a held input: f ← f + α (raw − f), α = 1 − e^(−2π f_c dt). It starts
  at the plant's q̇ in period 0 (the drive knows the arm's rate at the start). f_c must be below the Nyquist
  frequency 1/(2 dt).

One kernel reads them on both paths (:func:`rbfcontrol.sim.kernels.measure_joints`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
VELOCITIES = ("plant", "difference")


@dataclass(frozen=True)
class Encoders:
    """The ``[encoder]`` table (module docstring): σ and r one value for every joint or one per joint."""

    noise_std_rad: tuple[float, ...] = (0.0,)
    resolution_rad: tuple[float, ...] = (0.0,)
    velocity: str = "plant"
    velocity_cutoff_hz: float = 100.0
    seed: int = 0

    @property
    def none(self) -> bool:
        """Whether the controller reads the plant's q and q̇ as they are."""
        return not any(self.noise_std_rad) and not any(self.resolution_rad) and self.velocity == "plant"

    def alpha(self, dt_s: float) -> float:
        """The filter's α over one control period ``dt_s`` [s]."""
        return 1.0 - math.exp(-2.0 * math.pi * self.velocity_cutoff_hz * dt_s)

    def noise(self, steps: int, n: int) -> FloatArray:
        """The angle noise [rad] of every period, (steps, n), drawn now."""
        std = np.broadcast_to(np.asarray(self.noise_std_rad, dtype=float), (n,))
        if not std.any():
            return np.zeros((steps, n))
        return np.random.default_rng(self.seed).normal(0.0, 1.0, (steps, n)) * std


class JointSensors:
    """The joint sensors' state on the general path, reading through
    :func:`rbfcontrol.sim.kernels.measure_joints`; the fused period keeps the same arrays."""

    def __init__(self, encoders: Encoders, n: int, steps: int, dt_s: float) -> None:
        from .kernels import measure_joints  # the kernels load with the first loop

        self._measure, self.dt = measure_joints, dt_s
        self.noise = encoders.noise(steps, n)
        self.resolution = np.broadcast_to(np.asarray(encoders.resolution_rad, dtype=float), (n,)).copy()
        self.alpha, self.difference = encoders.alpha(dt_s), int(encoders.velocity == "difference")
        self.prev_q, self.filtered = np.zeros(n), np.zeros(n)

    def read(self, k: int, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(q [rad], q̇ [rad/s]) as the sensors read them in period ``k`` (new arrays)."""
        q_out, dq_out = np.empty_like(q), np.empty_like(dq)
        self._measure(k, q, dq, self.noise[k], self.resolution, self.alpha, self.dt, self.difference, self.prev_q,
                      self.filtered, q_out, dq_out)
        return q_out, dq_out
