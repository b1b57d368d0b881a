"""States sampled around a planned path, with Pinocchio's workspace matrices there: the data of the
offline fits (:mod:`rbfcontrol.control.fitting`) and of the approximation benchmark."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..control.fitting import Samples
from ..model.robot import Robot
from .feasibility import inverse_kinematics
from .planning import Plan, joint_velocity

FloatArray = npt.NDArray[np.float64]
TUBE_RADIUS_M = 0.05  # [m] default radius of the tube of positions around the path
TUBE_SPEED_M_S = 0.2  # [m/s] default radius of the ball of velocities around the path's


def tube_samples(robot: Robot, plan: Plan, count: int, *, radius_m: float = TUBE_RADIUS_M,
                 speed_m_s: float = TUBE_SPEED_M_S, seed: int = 0) -> Samples:
    """``count`` states around the planned path: a uniform random path sample, its point moved uniformly
    within a ball of ``radius_m`` [m], its velocity plus a uniform random velocity within ``speed_m_s``
    [m/s]; joint states by IK (continued from the planned joint path, the null space of a redundant arm
    at the plan's rest posture) and J⁻¹ (J⁺ on a redundant arm)."""
    rng = np.random.default_rng(seed)
    path = plan.path
    qs: list[FloatArray] = []
    dqs: list[FloatArray] = []
    dxs: list[FloatArray] = []
    cxs: list[FloatArray] = []
    gxs: list[FloatArray] = []
    while len(qs) < count:
        i = int(rng.integers(len(path.times_s)))
        x = path.x_m[i] + radius_m * _in_ball(rng)
        q, residual = inverse_kinematics(robot, x, plan.q_path_rad[i], plan.rest_rad)
        if residual > 1e-8:
            continue
        dq = joint_velocity(robot, q, path.dx_m_s[i] + speed_m_s * _in_ball(rng))
        dx, cx, gx = robot.workspace_dynamics(q, dq)
        qs.append(q)
        dqs.append(dq)
        dxs.append(dx)
        cxs.append(cx)
        gxs.append(gx)
    return Samples(*(np.array(a) for a in (qs, dqs, dxs, cxs, gxs)))


def _in_ball(rng: np.random.Generator) -> FloatArray:
    """A point drawn uniformly in the unit ball (3,)."""
    direction = rng.normal(size=3)
    return direction / np.linalg.norm(direction) * rng.uniform() ** (1 / 3)
