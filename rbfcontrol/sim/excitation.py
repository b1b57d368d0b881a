"""How well a run excited the arm's dynamics, from its logged joint states (the numbers of ``ur5-excite`` and
``panda-excite``, docs/learning.md).

- :func:`excitation_condition`: the condition number of the stacked base regressor along the run. At every
  ``every``-th logged state (10 control periods: 100 Hz at dt = 1 ms), Pinocchio's joint-torque regressor
  Y(q, q̇, q̈) (n × 10 bodies; τ = Y θ), q̈ the central difference of the logged q̇ (``np.gradient``); the rows
  stacked, reduced to the arm's base columns (:func:`rbfcontrol.model.regressor.base_parameters` on random states:
  the structural base, the same for every run of the arm), each column scaled to unit norm, and cond of the result
  (:func:`rbfcontrol.model.regressor.stacked_condition`). A base chosen by a pivoted QR of the run's own stack
  would pick among columns that are sums of others by round-off: on excite, the compiled and the reference run,
  whose q agree to 1e-13 rad, gave 426 and 466 that way, and 92 and 91 this way. Identification's usual figure of
  an excitation (Gautier and Khalil, "Exciting trajectories for the identification of base inertial parameters
  of robots", IJRR 11(4), 1992, minimise it); the normalisation takes the parameters' units (kg against kg m²)
  out of it.
- :func:`planned_excitation`: the same figures on a planned joint path (the plan's q sampled at 100 Hz, q̇ and q̈
  its central differences, every sample stacked: the same 100 Hz as a run's), to choose an excitation before
  running it (the scenarios' headers say how theirs were chosen).
- :func:`joint_limit_margin_deg`: the smallest distance [deg] of any logged joint angle to its limit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.regressor import base_parameters, stacked_condition
from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]
EVERY = 10  #: [-] logged states between two stacked regressors (100 Hz at 1 kHz: the rls law's update rate)


@dataclass(frozen=True)
class Excitation:
    """The figures of an excitation: ``condition`` (cond of the column-normalised stacked base regressor, [-]),
    ``rank`` (its base parameters), ``rows`` (stacked torque rows) and ``margin_deg`` (smallest joint-limit
    margin [deg])."""

    condition: float
    rank: int
    rows: int
    margin_deg: float


def excitation_condition(robot: Robot, q_rad: FloatArray, dq_rad_s: FloatArray, dt_s: float, *, every: int = EVERY
                         ) -> tuple[float, int, int]:
    """cond of the stacked base regressor along the logged states q (N, n) [rad], q̇ (N, n) [rad/s] logged every
    ``dt_s`` [s] (module docstring); with the base rank and the number of stacked rows."""
    q, dq = np.asarray(q_rad, dtype=float), np.asarray(dq_rad_s, dtype=float)
    ddq = np.gradient(dq, dt_s, axis=0)  # [rad/s²]
    rows = [np.asarray(pin.computeJointTorqueRegressor(robot.model, robot.data, robot.config(q[i]), dq[i], ddq[i]),
                       dtype=float) for i in range(0, len(q), every)]
    stack = np.vstack(rows)
    base = base_parameters(robot)
    return stacked_condition(stack[:, base.columns]), base.rank, int(stack.shape[0])


def joint_limit_margin_deg(robot: Robot, q_rad: FloatArray) -> float:
    """The smallest margin [deg] of the joint angles q (N, n) [rad] to their limits (an unbounded joint: inf)."""
    q = np.asarray(q_rad, dtype=float)
    margin = np.minimum(q - robot.q_lower_rad, robot.q_upper_rad - q)
    return float(np.degrees(np.min(margin)))


def excitation(robot: Robot, log: dict[str, FloatArray], dt_s: float, *, every: int = EVERY) -> Excitation:
    """:class:`Excitation` of a run's log (``q``, ``dq``, logged every period ``dt_s`` [s])."""
    condition, rank, rows = excitation_condition(robot, log["q"], log["dq"], dt_s, every=every)
    return Excitation(condition, rank, rows, joint_limit_margin_deg(robot, log["q"]))


def planned_excitation(robot: Robot, q_path_rad: FloatArray, sample_period_s: float) -> Excitation:
    """:class:`Excitation` of a planned joint path q (N, n) [rad] sampled every ``sample_period_s`` [s]: q̇ its
    central difference [rad/s] (``np.gradient``; q̈ that of q̇ in :func:`excitation_condition`), every sample's
    regressor stacked."""
    q = np.asarray(q_path_rad, dtype=float)
    dq = np.gradient(q, sample_period_s, axis=0)
    condition, rank, rows = excitation_condition(robot, q, dq, sample_period_s, every=1)
    return Excitation(condition, rank, rows, joint_limit_margin_deg(robot, q))
