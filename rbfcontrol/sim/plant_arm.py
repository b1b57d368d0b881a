"""The plant's arm: the scenario's arm with the ``[plant]`` table's changes to its masses, centres of mass and rotor
inertias. The controllers' model stays the arm the scenario names; the plant steps this one, and "true" means this
one everywhere: the log's D_x, C_x, G_x, the held-out states and the ``exact`` controller, the oracle. Its
kinematics are the model's (no key changes a length or an axis), so both arms give the same J and x at a q.

- ``mass_scale`` s [-]: each link's mass and its rotational inertia about its centre of mass multiplied by s, the
  centre of mass unchanged. Every inertial parameter of the link scales, so where every link has the same s, D, C
  and G scale by s exactly (the armature apart).
- ``com_offset`` δ [m]: each link's centre of mass moved by δ in the link's frame (the frame of the joint that moves
  it), its mass and rotational inertia about the centre of mass unchanged.
- ``armature`` [kg m²]: each joint's rotor inertia, added to D's diagonal (Pinocchio's ``model.armature``, which
  ABA and CRBA include).

A link is the body a joint moves (on an arm with locked joints, the bodies they carry merged into it): one per
joint.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..errors import InputError
from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ArmChanges:
    """The ``[plant]`` table's changes of the arm (module docstring): each one value for every link or joint, or
    one per link or joint (checked against the arm by :func:`plant_arm`)."""

    mass_scale: tuple[float, ...] = (1.0,)
    com_offset_m: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    armature_kg_m2: tuple[float, ...] = (0.0,)

    @property
    def none(self) -> bool:
        """Whether the plant's arm is the model itself."""
        return (all(s == 1.0 for s in self.mass_scale) and not np.any(self.com_offset_m)
                and not np.any(self.armature_kg_m2))


def _per(values: FloatArray, n: int, key: str, what: str) -> FloatArray:
    """``values`` (one, or one per link or joint) as n rows."""
    if len(values) not in (1, n):
        raise InputError(f"must hold one value or {n} (one per {what} of the arm), got {len(values)}",
                         key=f"plant.{key}")
    return np.repeat(values, n, axis=0) if len(values) == 1 else values


def plant_arm(robot: Robot, changes: ArmChanges, *, copy: bool = False) -> Robot:
    """The plant's arm: ``robot`` itself where ``changes`` change nothing (and ``copy`` is False: a payload, which
    changes the plant's arm mid-run, asks for a copy), else a copy with the changes."""
    if changes.none and not copy:
        return robot
    arm = robot.copy()
    model, n = arm.model, arm.n
    scale = _per(np.asarray(changes.mass_scale, dtype=float), n, "mass_scale", "link")
    offset = _per(np.asarray(changes.com_offset_m, dtype=float).reshape(-1, 3), n, "com_offset", "link")
    armature = _per(np.asarray(changes.armature_kg_m2, dtype=float), n, "armature", "joint")
    for i, joint in enumerate(range(1, model.njoints)):  # each joint's body: its link
        body = model.inertias[joint]
        model.inertias[joint] = pin.Inertia(scale[i] * body.mass, body.lever + offset[i], scale[i] * body.inertia)
    model.armature = np.asarray(model.armature, dtype=float) + armature
    arm.model_revision += 1
    return arm


def kinematics_fingerprint(robot: Robot) -> bytes:
    """The numbers of ``robot`` that its J and tip position depend on (each joint's parent, kind and placement, the
    end-effector frame's parent and placement): the plant's arm shares them with the controllers' model (module
    docstring), which the compiled period relies on, as it measures on the plant's copy."""
    model, frame = robot.model, robot.model.frames[robot.ee_id]
    parts = [np.array([model.nq, model.nv, frame.parentJoint], dtype=float), _numbers(frame.placement)]
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname().encode()
        parts += [np.array([model.parents[j], len(kind)], dtype=float), np.frombuffer(kind, np.uint8).astype(float),
                  _numbers(model.jointPlacements[j])]
    return np.concatenate(parts).tobytes()


def _numbers(se3: pin.SE3) -> FloatArray:
    return np.concatenate((np.asarray(se3.rotation, dtype=float).ravel(), np.asarray(se3.translation, dtype=float)))
