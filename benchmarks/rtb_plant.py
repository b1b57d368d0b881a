"""The same plant on Robotics Toolbox for Python's dynamics (benchmark-only extra `bench`).

A `DHRobot` built from the same DH table (link masses, COMs and inertias in DH link frame i, so the rod
model too), integrated exactly like rbfcontrol.sim.plant.Plant: RK4 on `DHRobot.accel` with the wall's
reaction -Jᵀ F_e from `fkine`/`jacob0` at every stage.
"""

from __future__ import annotations

import numpy as np
import roboticstoolbox as rtb
from spatialmath import SE3

from rbfcontrol.control.environment import Wall
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.urdf import dh_frame_inertial
from rbfcontrol.sim.plant import rk4_step


def dh_robot(table: DHTable) -> rtb.DHRobot:
    links = []
    for i, link in enumerate(table.links):
        mass, com, inertia = dh_frame_inertial(table, i)
        cls = rtb.RevoluteDH if table.convention == "standard" else rtb.RevoluteMDH
        links.append(cls(a=link.a_m, alpha=link.alpha_rad, d=link.d_m, offset=link.offset_rad, m=mass, r=com,
                         I=inertia, Jm=0.0, G=1.0, B=0.0, Tc=[0.0, 0.0]))
    robot = rtb.DHRobot(links, name=table.name, base=SE3(table.base), tool=SE3(table.tool))
    robot.gravity = np.asarray(table.gravity_m_s2)  # [m/s²], the same convention as the DH table
    return robot


class RTBPlant:
    """`step(q, dq, tau, h)` like rbfcontrol.sim.plant.Plant, on Robotics Toolbox dynamics."""

    def __init__(self, table: DHTable, wall: Wall | None) -> None:
        self.robot = dh_robot(table)
        self.wall = wall
        self.normal = wall.normal_array if wall is not None else np.zeros(3)

    def accel(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        wall = self.wall
        if wall is not None:
            x = self.robot.fkine(q).t
            depth = float(self.normal @ x) - wall.position_m
            if depth > 0.0:
                jac = self.robot.jacob0(q)[:3]
                tau = tau - (wall.stiffness_n_m * depth) * (self.normal @ jac)
        return np.asarray(self.robot.accel(q, dq, tau), dtype=float)

    def step(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        return rk4_step(self.accel, q, dq, tau, h)  # the same RK4 as rbfcontrol.sim.plant.Plant.step
