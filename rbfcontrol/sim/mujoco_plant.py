"""MuJoCo as a second, independent plant (``[plant] engine = "mujoco"``): its URDF importer, its own rigid-body
dynamics, the package's plant effects and wall around them.

The arm: the plant's URDF (the scenario's arm with the ``[plant]`` changes: the run folder's ``plant.urdf``), read by
MuJoCo's URDF importer with a ``<mujoco><compiler .../></mujoco>`` block (:func:`mujoco_urdf`):

- the meshes and every ``<visual>`` and ``<collision>`` are dropped (``discardvisual``; an arm of
  example-robot-data names its meshes by ``package://`` paths MuJoCo cannot resolve), so nothing collides: not
  the arm with itself, nor with the wall;
- bodies joined by fixed joints are fused into their parent (``fusestatic``), their inertias added, as Pinocchio's
  model merges them; a locked joint (``robot.locked_joints``) becomes a fixed one at its locked value first, and
  its ``mimic`` goes with it;
- after compiling: no joint limit is a constraint (``jnt_limited`` 0), URDF's ``<dynamics damping friction>`` are
  zeroed (the package's own friction, :mod:`.friction`, applies to both plants alike), the rotor inertia is MuJoCo's
  own joint armature (``dof_armature``, from the plant's ``model.armature``), gravity is the plant's.

A step: the package's RK4 (:func:`rbfcontrol.sim.plant.rk4_step`, the Pinocchio plant's own) on MuJoCo's forward
dynamics, q̈ = ``mj_forward``'s ``qacc`` with ``qfrc_applied`` = τ − τ_f(q̇) − Jᵀ F_e, where F_e is eq. (25)'s
spring wall at the tip that MuJoCo's kinematics place (a site on the tip's body: ``mj_jacSite``). Only the dynamics
differ between the two plants, so the comparison isolates them (``tests/test_mujoco_plant.py``: 1e-8 rad over 1 s).
The same step in C++ (:mod:`rbfcontrol.sim.engine.native_mujoco`, ``mujoco_step.cpp``, on this plant's mjModel and
mjData) is what runs, where it is built: its functions have the Pinocchio plant's signatures, so the compiled
engine's fused period runs whole stretches on it. MuJoCo's contact (:mod:`.mujoco_contact`) and ``implicitfast``
step from Python.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..control.environment import Wall
from ..errors import ScenarioError, URDFError
from ..model.robot import Robot
from .engine.declaration import Engine
from .engine.native_mujoco import MujocoNativeStep, library
from .friction import Friction
from .plant import rk4_step

FloatArray = npt.NDArray[np.float64]
ENGINES = ("pinocchio", "mujoco")
#: rk4: the package's RK4 on MuJoCo's forward dynamics; implicitfast: MuJoCo's own mj_step, the forces held
MUJOCO_INTEGRATORS = ("rk4", "implicitfast")
INSTALL = "pip install 'rbfcontrol[mujoco]' (or pip install mujoco)"
COMPILER = {"discardvisual": "true", "fusestatic": "true", "balanceinertia": "false", "strippath": "true",
            "angle": "radian"}


def mujoco_module() -> Any:
    """The ``mujoco`` module, or the one-line refusal of ``plant.engine`` that says how to install it."""
    try:
        import mujoco
    except ImportError as err:
        raise ScenarioError(f"'mujoco' needs the MuJoCo package, which is not installed: {INSTALL}",
                            key="plant.engine") from err
    return mujoco


def _fixed_origin(joint: ET.Element, value: float) -> None:
    """A joint's ``<origin>`` composed with its motion at ``value`` [rad or m], the joint made fixed."""
    origin = joint.find("origin")
    xyz = np.array([float(x) for x in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
    rpy = np.array([float(x) for x in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()])
    axis_el = joint.find("axis")
    axis = np.array([float(x) for x in (axis_el.get("xyz", "1 0 0") if axis_el is not None else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    rotation = pin.rpy.rpyToMatrix(*rpy)
    if joint.get("type") == "prismatic":
        xyz = xyz + rotation @ (axis * value)
    else:
        rotation = rotation @ pin.AngleAxis(value, axis).matrix()
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    origin.set("xyz", " ".join(repr(float(x)) for x in xyz))
    origin.set("rpy", " ".join(repr(float(x)) for x in pin.rpy.matrixToRpy(rotation)))
    joint.set("type", "fixed")
    for child in ("limit", "mimic", "dynamics", "axis", "safety_controller", "calibration"):
        for element in joint.findall(child):
            joint.remove(element)


def mujoco_urdf(urdf_xml: str, locked: Mapping[str, float]) -> str:
    """The URDF text MuJoCo reads (module docstring): no visuals or collisions, locked joints fixed, and the
    compiler block."""
    root = ET.fromstring(urdf_xml)
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    for joint in root.iter("joint"):
        if joint.get("name") in locked:
            _fixed_origin(joint, float(locked[joint.get("name", "")]))
        else:
            for element in joint.findall("mimic"):
                joint.remove(element)
    block = ET.Element("mujoco")
    ET.SubElement(block, "compiler", COMPILER)
    root.insert(0, block)
    return ET.tostring(root, encoding="unicode")


class MujocoPlant:
    """The plant's arm in MuJoCo, stepped by RK4 on its forward dynamics with the spring wall (module docstring).

    Args:
        robot: the plant's arm (its joints, tip frame, armature and gravity; its URDF text is ``urdf_xml``).
        urdf_xml: the plant's URDF (:func:`rbfcontrol.sim.plant_arm.plant_urdf`, or the arm's own).
        wall: eq. (25)'s wall, or None.
        friction: the joints' friction τ_f(q̇), or None.
        integrator: ``rk4`` or ``implicitfast`` (:data:`MUJOCO_INTEGRATORS`).
    """

    def __init__(self, robot: Robot, urdf_xml: str, wall: Wall | None, friction: Friction | None = None,
                 integrator: str = "rk4", *, native: bool = True) -> None:
        if integrator not in MUJOCO_INTEGRATORS:
            raise ValueError(f"integrator must be one of {MUJOCO_INTEGRATORS}, got {integrator!r}")
        mujoco = mujoco_module()
        self.integrator = integrator
        self._mj = mujoco
        frame = robot.model.frames[robot.ee_id]
        self._point = np.asarray(frame.placement.translation, dtype=float).copy()  # [m] in the tip body's frame
        tip_joint = robot.model.names[frame.parentJoint]
        try:
            spec = mujoco.MjSpec.from_string(mujoco_urdf(urdf_xml, robot.locked_joints))
            tip_body = spec.compile().joint(tip_joint).bodyid[0]
            spec.bodies[tip_body].add_site(name="rbf_tip", pos=self._point)  # the tip frame's origin
            self._extend(spec, tip_body, wall)
            self.model = spec.compile()
        except ValueError as err:  # MuJoCo's own message: a zero principal inertia, say
            raise URDFError(f"MuJoCo cannot compile the arm {robot.name!r}: {str(err).strip()}",
                            key="plant.engine") from err
        m = self.model
        names = [m.joint(i).name for i in range(m.njnt)]
        ours = [robot.model.names[j] for j in range(1, robot.model.njoints)]
        if names != ours or m.nq != robot.n or m.nv != robot.n:
            raise URDFError(f"MuJoCo's joints {names} are not the arm's {ours} (revolute or prismatic joints only)",
                            key="plant.engine")
        m.jnt_limited[:] = 0
        m.dof_damping[:] = 0.0
        m.dof_frictionloss[:] = 0.0
        m.dof_armature[:] = np.asarray(robot.model.armature, dtype=float)
        m.opt.gravity[:] = np.asarray(robot.model.gravity.linear, dtype=float)
        m.opt.disableflags |= self._disabled()
        m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_IMPLICITFAST)  # used by implicitfast's mj_step only
        self.data = mujoco.MjData(m)
        self._body = int(m.joint(tip_joint).bodyid[0])  # the body the tip's joint moves
        self._site = int(m.site("rbf_tip").id)
        self.robot, self.n = robot, robot.n
        self.wall = wall if wall is not None and wall.stiffness_n_m > 0 else None
        self.friction = friction if friction is not None and not friction.none else None
        self._jacp = np.zeros((3, m.nv))
        #: the C++ step (:mod:`rbfcontrol.sim.engine.native_mujoco`), or None; else why not (the run's path)
        self._configure()
        self._native, self.engine_gap = self._compiled(native)

    def _configure(self) -> None:
        """Set the compiled model's own options (the contact's: :mod:`.mujoco_contact`); nothing here."""

    def _extend(self, spec: Any, tip_body: int, wall: Wall | None) -> None:
        """Add to the arm's spec before it compiles (the contact's geoms: :mod:`.mujoco_contact`); nothing here."""

    def _disabled(self) -> int:
        """MuJoCo's disable flags: no contact and no constraint (the spring wall is the package's)."""
        bits = self._mj.mjtDisableBit
        return int(bits.mjDSBL_CONTACT) | int(bits.mjDSBL_CONSTRAINT)

    def _compiled(self, native: bool) -> tuple[MujocoNativeStep | None, Engine | None]:
        """The C++ step where it applies (RK4, the spring wall, the library built), else None and why."""
        if not native:
            return None, Engine.fallback("option", "MujocoPlant(native=False)")
        if self.integrator != "rk4":
            return None, Engine.fallback("integrator", f"{self.integrator!r} (MuJoCo's own mj_step, from Python)")
        wall, _, contact = self._native_wall()
        if contact is None and wall is not None and wall.damping_n_s_m > 0:
            return None, Engine.fallback("wall", f"{wall.damping_n_s_m:g} N s/m (the compiled spring wall is eq. 25's)")
        lib = library()
        if lib is None:
            return None, Engine.fallback("library", "the compiled MuJoCo plant is not built here (no C++ compiler, "
                                                    "or the build failed: its log is beside the kernels)")
        return MujocoNativeStep(lib, self.model, self.data, self._site, *self._native_wall()), None

    def _native_wall(self) -> tuple[Wall | None, Friction | None, tuple[int, int, float, float] | None]:
        """The C++ step's wall, friction and contact (:mod:`.mujoco_contact` overrides it)."""
        return self.wall, self.friction, None

    def verify_native(self) -> bool:
        """Whether the steps are the C++ ones (else :attr:`engine_gap` says why)."""
        return self._native is not None

    @property
    def compiled_step(self) -> MujocoNativeStep | None:
        """The C++ step, which a compiled loop calls itself, or None."""
        return self._native

    def joint_torque(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """τ − τ_f(q̇) [N m]: the torque MuJoCo's joints receive (``qfrc_applied``), before any wall."""
        return np.asarray(tau - self.friction.torque(dq), dtype=float) if self.friction is not None else \
            np.array(tau, dtype=float)

    def tip_jacobian(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The tip's position [m] and translational J (3×n) where MuJoCo's kinematics put them."""
        mj, m, d = self._mj, self.model, self.data
        tip = self.tip(q)
        mj.mj_comPos(m, d)
        mj.mj_jacSite(m, d, self._jacp, None, self._site)
        return tip, self._jacp

    def tip(self, q_rad: FloatArray) -> FloatArray:
        """The tip's position [m] where MuJoCo's kinematics put it."""
        d = self.data
        d.qpos[:] = q_rad
        self._mj.mj_kinematics(self.model, d)
        return np.array(d.site_xpos[self._site], dtype=float)

    def accel(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """q̈ [rad/s²] of MuJoCo's ``D q̈ + C q̇ + G = τ − τ_f(q̇) − Jᵀ F_e`` (eq. 22's plant, eq. 25's wall): the
        stages of ``mj_forward``, with the wall's force set between the position stage (which places the tip) and
        the velocity stage."""
        mj, m, d = self._mj, self.model, self.data
        d.qpos[:], d.qvel[:] = q, dq
        mj.mj_fwdPosition(m, d)
        applied = self.joint_torque(q, dq, tau)
        wall = self.wall
        if wall is not None and wall.penetration_m(d.site_xpos[self._site]) > 0.0:
            mj.mj_jacSite(m, d, self._jacp, None, self._site)
            push = wall.push_n(d.site_xpos[self._site], self._jacp @ dq if wall.damping_n_s_m else None)
            applied -= push * (wall.normal_array @ self._jacp)
        d.qfrc_applied[:] = applied
        mj.mj_fwdVelocity(m, d)
        mj.mj_fwdActuation(m, d)
        mj.mj_fwdAcceleration(m, d)
        mj.mj_fwdConstraint(m, d)
        return np.array(d.qacc, dtype=float)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """Advance (q, q̇) by ``h`` [s] with τ held: the Pinocchio plant's RK4 on MuJoCo's dynamics, or MuJoCo's own
        ``implicitfast`` step, with the friction and the wall's forces (and the contact's solref) of the step's start
        held over it."""
        if not math.isfinite(h):
            raise ValueError(f"step must be finite, got {h}")
        if self._native is not None:
            return self._native.step(q, dq, tau, h)
        if self.integrator == "rk4":
            return rk4_step(self.accel, q, dq, tau, h)
        self.accel(q, dq, tau)  # the state, qfrc_applied and the contact's parameters at the step's start
        self.model.opt.timestep = h
        self._mj.mj_step(self.model, self.data)
        return np.array(self.data.qpos, dtype=float), np.array(self.data.qvel, dtype=float)
