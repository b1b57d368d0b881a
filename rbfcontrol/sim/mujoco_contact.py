"""MuJoCo's own soft contact as the wall (``[environment] contact = "mujoco"``, with ``[plant] engine = "mujoco"``):
a sphere at the tip against a static box, with the stiffness mapped so that the force follows eq. (25)'s K_e.

The geometry (added to the arm's spec before it compiles):

- a sphere of radius r = :data:`SPHERE_RADIUS_M` centred on the tip, on the body the tip's joint moves, with
  ``contype`` 1 and ``conaffinity`` 0; the wall a box with ``contype`` 0 and ``conaffinity`` 1, so that only the
  sphere touches the wall (the arm has no other geom: :mod:`.mujoco_plant` drops them);
- the box's face is the wall's plane moved by r along the normal, so that the sphere touches it when the tip
  reaches the plane, and MuJoCo's penetration is eq. (25)'s δ; it is :data:`WALL_HALF_THICKNESS_M` × 2 thick
  (the paper's tip goes 0.16 m deep) and 2 × :data:`WALL_HALF_WIDTH_M` wide;
- with μ = 0 the contact is frictionless (``condim`` 1), with μ > 0 it has tangential friction (``condim`` 3,
  elliptic cones, so the normal row stays one row). Its rows would share the normal row's small impedance d, whose
  large R leaves friction a few millinewtons; ``impratio`` = R_normal / R_friction gives them the regulariser of
  MuJoCo's usual d = 0.9 (:data:`FRICTION_IMPEDANCE`): measured on the paper's exact run at μ = 0.5, the
  tangential force reaches 63.6 N, μ times the 127 N peak, and the normal force stays within 0.43 % of the
  Pinocchio plant's.

**The mapping of K_e and B_e.** MuJoCo's contact force is normalised by mass. On its normal row, with A = nᵀ J D⁻¹
Jᵀ n the tip's inverse mass along the normal, R = (1 − d)/d Â its regulariser (d the impedance, Â MuJoCo's
diagonal approximation of A, the tip body's ``body_invweight0``), a₀ the contact point's acceleration without the
contact and a direct ``solref = (−k, −b)``:

    f = (k δ / d + b δ̇ / d − a₀) / (A + R)

(measured to 1e-13 N against this formula at rest, a₀ = 0). So each time the dynamics are evaluated the solref is
set from the state's own A: k = d K_e (A + R), b = d B_e (A + R), and f = K_e δ + B_e δ̇ − a₀ / (A + R). The last term is
what remains of the mass normalisation: d = :data:`IMPEDANCE` = 1e-3 (solimp's dmin = dmax, independent of δ)
makes R ≫ A, so it is a share of about d A / Â of the force a₀ would take (0.04 % measured with a torque pushing
the arm). MuJoCo's time constant of that spring is 1/ω, ω = √(K_e / m_n); the plant's step keeps ω h ≤ 0.5
(:data:`rbfcontrol.sim.plant.MAX_OMEGA_STEP`), which is MuJoCo's own rule that the time constant be at least 2 steps:
a count of substeps that breaks it is refused before the run (``simulation.substeps``).

F_e (the force the robot exerts on the wall, the log's and the force sensor's) is MuJoCo's: ``mj_contactForce`` in
the contact frame, turned into the world's. The integrator stays the package's RK4 (each of its four evaluations
a full ``mj_forward``, constraints included, as MuJoCo's own RK4 does). The same mapping and reading in C++
(``sim/engine/mujoco_step.cpp``: ``map_stiffness``, ``rbf_mujoco_contact``) is what runs where it is built: the
compiled period then reads F_e from it; this module's Python is the reference it is tested against. Two things
there cost nothing in the numbers: a step's first evaluation is at the state F_e was just read at, so it runs only
MuJoCo's stages that depend on the torque (``mj_forwardSkip`` past the velocity stage), and MuJoCo's profiling
timers (``mjcb_time``, which the Python bindings install) are off inside the C++ calls.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from ..control.environment import Wall
from ..model.robot import Robot
from .friction import Friction
from .mujoco_plant import MujocoPlant

FloatArray = npt.NDArray[np.float64]
SPHERE_RADIUS_M = 0.005  #: [m] the tip's sphere
WALL_HALF_THICKNESS_M = 1.0  #: [m] half the box's thickness along the normal
WALL_HALF_WIDTH_M = 10.0  #: [m] half its extent along the plane
IMPEDANCE = 1e-3  #: [-] d of solimp (dmin = dmax): R ≫ A (module docstring)
#: [-] the impedance the friction rows act with (MuJoCo's usual 0.9), through impratio (module docstring)
FRICTION_IMPEDANCE = 0.9


def _quat_x_to(normal: FloatArray) -> FloatArray:
    """The unit quaternion (w, x, y, z) turning the x axis onto ``normal``."""
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(x, normal)
    s, c = float(np.linalg.norm(axis)), float(x @ normal)
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 0.0, 0.0, 1.0])
    half = 0.5 * np.arctan2(s, c)
    return np.r_[np.cos(half), np.sin(half) * axis / s]


class MujocoContactPlant(MujocoPlant):
    """The MuJoCo plant whose wall is MuJoCo's soft contact (module docstring); ``contact_force`` gives F_e."""

    def __init__(self, robot: Robot, urdf_xml: str, wall: Wall, friction: Friction | None = None,
                 integrator: str = "rk4", *, native: bool = True) -> None:
        self._wall = wall
        self._applied = np.zeros(robot.n)  # [N m] the last qfrc_applied (a₀ of the force's reading)
        self._force = np.zeros(6)
        super().__init__(robot, urdf_xml, None, friction, integrator, native=native)  # MuJoCo's contact is the wall

    def _configure(self) -> None:
        """The contact's impedance, cones and impratio on the compiled model (module docstring)."""
        m = self.model
        self._sphere, self._box = m.geom("rbf_tip_sphere").id, m.geom("rbf_wall").id
        self._regulariser = (1.0 - IMPEDANCE) / IMPEDANCE * float(m.body_invweight0[self._body][0])  # R
        for geom in (self._sphere, self._box):
            m.geom_solimp[geom] = [IMPEDANCE, IMPEDANCE, 0.001, 0.5, 2.0]
        if self._wall.friction > 0.0:
            m.opt.cone = int(self._mj.mjtCone.mjCONE_ELLIPTIC)
            m.opt.impratio = (1.0 - IMPEDANCE) / IMPEDANCE * FRICTION_IMPEDANCE / (1.0 - FRICTION_IMPEDANCE)

    def _native_wall(self) -> tuple[Wall | None, Friction | None, tuple[int, int, float, float] | None]:
        return self._wall, self.friction, (self._sphere, self._box, IMPEDANCE, self._regulariser)

    def _extend(self, spec: Any, tip_body: int, wall: Wall | None) -> None:
        mj, wall = self._mj, self._wall
        normal = wall.normal_array
        condim = 3 if wall.friction > 0.0 else 1
        spec.bodies[tip_body].add_geom(name="rbf_tip_sphere", type=mj.mjtGeom.mjGEOM_SPHERE,
                                       size=[SPHERE_RADIUS_M, 0.0, 0.0], pos=self._point, contype=1, conaffinity=0,
                                       condim=condim, friction=[wall.friction, 0.0, 0.0], mass=0.0)
        centre = (wall.position_m + SPHERE_RADIUS_M + WALL_HALF_THICKNESS_M) * normal
        spec.worldbody.add_geom(name="rbf_wall", type=mj.mjtGeom.mjGEOM_BOX,
                                size=[WALL_HALF_THICKNESS_M, WALL_HALF_WIDTH_M, WALL_HALF_WIDTH_M], pos=centre,
                                quat=_quat_x_to(normal), contype=0, conaffinity=1, condim=condim,
                                friction=[wall.friction, 0.0, 0.0])

    def _disabled(self) -> int:
        return 0  # the contact is a constraint (the joint limits are off: jnt_limited)

    def _map_stiffness(self, q: FloatArray) -> None:
        """Set both geoms' solref from the state's inverse mass A along the normal (module docstring)."""
        mj, m, d = self._mj, self.model, self.data
        _, jac = self.tip_jacobian(q)
        mj.mj_crb(m, d)
        mj.mj_factorM(m, d)
        row = np.ascontiguousarray((self._wall.normal_array @ jac)[None, :])
        solved = np.zeros_like(row)
        mj.mj_solveM(m, d, solved, row)
        scale = IMPEDANCE * (float(row[0] @ solved[0]) + self._regulariser)
        solref = [-scale * self._wall.stiffness_n_m, -scale * self._wall.damping_n_s_m]
        m.geom_solref[self._sphere] = m.geom_solref[self._box] = solref

    def accel(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """q̈ [rad/s²] with MuJoCo's contact (module docstring)."""
        mj, m, d = self._mj, self.model, self.data
        self._applied = self.joint_torque(q, dq, tau)
        d.qvel[:] = dq
        self._map_stiffness(q)
        d.qfrc_applied[:] = self._applied
        mj.mj_forward(m, d)
        return np.array(d.qacc, dtype=float)

    def contact_force(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """F_e [N] (3,) in the world frame, the robot's force on the wall at (q, q̇), under the last torque (the C++
        step's, where it steps)."""
        if self._native is not None:
            return self._native.contact_force(q, dq)
        mj, m, d = self._mj, self.model, self.data
        d.qvel[:] = dq
        self._map_stiffness(q)
        d.qfrc_applied[:] = self._applied
        mj.mj_forward(m, d)
        out = np.zeros(3)
        for i in range(d.ncon):
            contact = d.contact[i]
            mj.mj_contactForce(m, d, i, self._force)
            on_second = contact.frame.reshape(3, 3).T @ self._force[:3]  # geom1's force on geom2, world frame
            out += on_second if contact.geom1 == self._sphere else -on_second
        return out
