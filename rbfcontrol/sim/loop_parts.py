"""The closed loop's plain parts (:mod:`rbfcontrol.sim.loop`): its clock, the sampled reference, the start state,
the log's keys and what a run produced."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .trajectories import Reference

FloatArray = npt.NDArray[np.float64]
LOG_VECTOR_KEYS = ("x_c", "x_d", "x", "F_e", "F_e_measured", "F_x")
#: the joints' logged quantities: q, dq the plant's and q_measured, dq_measured what the controller read; tau what the
#: plant received, tau_cmd what the controller asked for
LOG_JOINT_KEYS = ("q", "dq", "tau", "tau_cmd", "q_measured", "dq_measured")


@dataclass(frozen=True)
class Timing:
    """The loop's clock: control period ``dt_s`` [s], ``steps`` control periods, ``substeps`` plant steps
    per period (h = dt / substeps)."""

    dt_s: float
    steps: int
    substeps: int = 1


@dataclass(frozen=True)
class SampledReference:
    """The reference x_c [m], ẋ_c [m/s], ẍ_c [m/s²] at t_k = k dt for k = 0..steps, (steps + 1, 3) each."""

    x_m: FloatArray
    dx_m_s: FloatArray
    ddx_m_s2: FloatArray

    @classmethod
    def of(cls, reference: Reference, timing: Timing) -> SampledReference:
        """Sample ``reference`` (anything with ``evaluate_many(t_s)``) at every control instant."""
        return cls(*reference.evaluate_many(np.arange(timing.steps + 1, dtype=float) * timing.dt_s))


@dataclass(frozen=True)
class StartState:
    """Joint state q [rad], q̇ [rad/s] (n,) and impedance trajectory x_d [m], ẋ_d [m/s] (3,) at t = 0."""

    q_rad: FloatArray
    dq_rad_s: FloatArray
    x_d_m: FloatArray
    dx_d_m_s: FloatArray


@dataclass
class LoopRun:
    """What a run of the loop produced: the log (one row per completed control step), the true and learned
    matrices per step, why it stopped (None if it completed) and the wall time of the stepping [s]."""

    log: dict[str, FloatArray]
    matrices: dict[str, FloatArray]
    stopped: str | None
    steps_done: int
    loop_seconds: float
    snapshots: list[tuple[float, FloatArray]] = field(default_factory=list)  # (t [s], the networks' weights)
