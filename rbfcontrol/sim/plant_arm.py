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


def plant_urdf(robot: Robot, changes: ArmChanges) -> str:
    """The plant's arm as URDF text (the run folder's ``plant.urdf``): ``robot``'s URDF with each link's
    ``<inertial>`` changed as :func:`plant_arm` changes the bodies, so that Pinocchio builds the same D and G from
    it. A link belongs to the joint that moves it (links under fixed or locked joints too: scaling each and moving
    each centre of mass by the same δ is what scaling and moving their merged body does); δ, given in the joint's
    frame, is turned into the link's. URDF has no rotor inertia: the armature is written in a comment."""
    import xml.etree.ElementTree as ET

    n = robot.n
    scale = _per(np.asarray(changes.mass_scale, dtype=float), n, "mass_scale", "link")
    offset = _per(np.asarray(changes.com_offset_m, dtype=float).reshape(-1, 3), n, "com_offset", "link")
    armature = _per(np.asarray(changes.armature_kg_m2, dtype=float), n, "armature", "joint")
    root = ET.fromstring(robot.urdf_xml)
    frames = {f.name: f for f in robot.model.frames if f.type == pin.FrameType.BODY}
    for link in root.iter("link"):
        frame, inertial = frames.get(link.get("name", "")), link.find("inertial")
        if frame is None or frame.parentJoint == 0 or inertial is None:  # the base, or a link without mass
            continue
        i = frame.parentJoint - 1
        mass = inertial.find("mass")
        if mass is not None:
            mass.set("value", repr(float(scale[i] * float(mass.get("value", "0")))))
        tensor = inertial.find("inertia")
        if tensor is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                tensor.set(key, repr(float(scale[i] * float(tensor.get(key, "0")))))
        origin = inertial.find("origin")
        if origin is None:
            origin = ET.SubElement(inertial, "origin")
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()], dtype=float)
        xyz += np.asarray(frame.placement.rotation, dtype=float).T @ offset[i]
        origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    def numbers(values: FloatArray) -> str:
        return "[" + ", ".join(f"{v:g}" for v in values) + "]"

    note = (f"<!-- The plant's arm of an rbfcontrol run: {robot.name} with the scenario's [plant] changes, per joint "
            f"{robot.joint_names}: mass_scale {numbers(scale)}; com_offset [m] "
            f"{'[' + ', '.join(numbers(row) for row in offset) + ']'}; armature (rotor inertia, which URDF cannot "
            f"hold) [kg m2] {numbers(armature)}. -->\n")
    return note + ET.tostring(root, encoding="unicode") + "\n"
