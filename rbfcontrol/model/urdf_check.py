"""Structural checks of a URDF, run before Pinocchio sees it.

Pinocchio segfaults on a kinematic loop, silently gives zero inertia to a link without
``<inertial>``, accepts negative masses, zero joint axes and NaN, and ignores ``<mimic>`` (the mimicking
joint becomes an independent one); yourdfpy's ``validate()`` is shallow. So the XML is checked here:
one ``<robot>``, unique names, every joint's parent and child present, each link the child of at most
one joint, exactly one root, every link reachable from it (a tree, hence no loop), finite numbers
everywhere, unit joint axes, an ``<inertial>`` with a non-negative mass and a symmetric positive
semi-definite inertia on every link a joint moves (a link fixed to its parent, or behind a locked joint, may have
none; a bad one on a link the arm does not move, on its base or on a branch off it, is a warning), and joint
types an arm fixed to the ground can have: ``revolute``, ``continuous`` (an angle without limits) and
``fixed`` move or hold; a ``prismatic`` joint and a joint with ``<mimic>`` (and its master) are accepted
only when they are locked (held at a given value, ``locked``; a ``fixed`` joint's ``<mimic>`` moves nothing and is
ignored); so are ``floating`` and ``planar`` joints (a mobile base), at their neutral pose only (value 0).
Every failure is a :class:`URDFError` naming the element.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import tempfile
import warnings
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass
from xml.etree import ElementTree

import numpy as np

from .. import validate
from ..errors import PhysicallyImplausibleInertia, UnknownNameError, URDFError

MOVING_JOINTS = ("revolute", "continuous")  # the arm's joints
#: accepted only when locked: a gripper's fingers, a torso's lift; a mobile base's joint, held at its neutral pose
LOCKABLE_JOINTS = ("prismatic", "floating", "planar")
BASE_JOINTS = ("floating", "planar")  # several coordinates: locked only at the neutral pose (value 0)
SUPPORTED_JOINTS = (*MOVING_JOINTS, "fixed", *LOCKABLE_JOINTS)
AXIS_UNIT_TOLERANCE = 1e-6  # [-] allowed | |axis| - 1 |
LIMIT_SLACK = 1e-9  # [rad or m] a locked value may sit this far outside its joint's limits


@dataclass(frozen=True)
class JointInfo:
    """A joint of the URDF: its type, its limits (lower, upper) [rad or m] or None, and the joint it mimics."""

    kind: str
    limits: tuple[float, float] | None
    mimics: str | None


def _numbers(text: str | None, count: int, *, source: str, key: str, default: str | None = None) -> np.ndarray:
    raw = text if text is not None else default
    if raw is None:
        raise URDFError("attribute is missing", source=source, key=key)
    try:
        values = np.array([float(tok) for tok in raw.split()])
    except ValueError as err:
        raise URDFError(f"not a list of numbers: {raw!r}", source=source, key=key) from err
    if values.shape != (count,):
        raise URDFError(f"want {count} numbers, got {raw!r}", source=source, key=key)
    if not np.all(np.isfinite(values)):
        raise URDFError(f"must be finite, got {raw!r}", source=source, key=key)
    return values


def _origin(element: ElementTree.Element, source: str, key: str) -> None:
    origin = element.find("origin")
    if origin is not None:
        xyz = _numbers(origin.get("xyz"), 3, source=source, key=f"{key}/origin@xyz", default="0 0 0")
        if np.any(np.abs(xyz) > validate.MAX_LENGTH_M):
            raise URDFError(f"must be within ±{validate.MAX_LENGTH_M:g} m, got {xyz.tolist()}", source=source,
                            key=f"{key}/origin@xyz")
        _numbers(origin.get("rpy"), 3, source=source, key=f"{key}/origin@rpy", default="0 0 0")


def _inertial(link: ElementTree.Element, name: str, source: str) -> None:
    key = f"link '{name}'"
    inertial = link.find("inertial")
    if inertial is None:
        raise URDFError("has no <inertial> (Pinocchio would give it zero inertia)", source=source, key=key)
    _origin(inertial, source, f"{key}/inertial")
    mass_el = inertial.find("mass")
    if mass_el is None:
        raise URDFError("<inertial> has no <mass>", source=source, key=key)
    (mass,) = _numbers(mass_el.get("value"), 1, source=source, key=f"{key}/mass@value")
    if mass < 0:
        raise URDFError(f"mass must be >= 0 kg, got {mass:g}", source=source, key=f"{key}/mass@value")
    inertia_el = inertial.find("inertia")
    if inertia_el is None:
        raise URDFError("<inertial> has no <inertia>", source=source, key=key)
    names = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    ixx, ixy, ixz, iyy, iyz, izz = (
        _numbers(inertia_el.get(n), 1, source=source, key=f"{key}/inertia@{n}")[0] for n in names)
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    validate.inertia(tensor, source=source, key=f"{key}/inertia", error=URDFError, stacklevel=4)


def check_urdf(xml: str, *, source: str = "<URDF>", locked: Mapping[str, float] | None = None,
               moved: Collection[str] | None = None) -> ElementTree.Element:
    """Check the URDF text ``xml`` with the joints ``locked`` (name: value [rad or m]) held fixed; return
    its parsed root, or raise :class:`URDFError` (:class:`UnknownNameError` for a locked joint that does
    not exist). ``moved``: the links the arm's joints move (:mod:`.arm_tree`), where known; a bad inertia on
    another link is a warning (:class:`PhysicallyImplausibleInertia`): it does not enter the arm's dynamics."""
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError as err:
        raise URDFError(f"not well-formed XML ({err})", source=source) from err
    if root.tag != "robot":
        raise URDFError(f"root element must be <robot>, got <{root.tag}>", source=source)
    links = root.findall("link")
    if not links:
        raise URDFError("has no <link>", source=source)
    link_names: list[str] = []
    for link in links:
        name = link.get("name")
        if not name:
            raise URDFError("a <link> has no name", source=source)
        if name in link_names:
            raise URDFError("link name used twice", source=source, key=f"link '{name}'")
        link_names.append(name)
    parent_of: dict[str, str] = {}
    moved_by: dict[str, str] = {}  # child link: the type of the joint above it ("fixed" when it is locked)
    children: dict[str, list[str]] = {n: [] for n in link_names}
    joints: dict[str, JointInfo] = {}
    for joint in root.findall("joint"):
        name, info, parent, child = _joint(joint, source, set(children), parent_of, joints)
        joints[name] = info
        parent_of[child] = parent
        moved_by[child] = "fixed" if name in (locked or {}) else info.kind
        children[parent].append(child)
    _check_tree(link_names, parent_of, children, source)
    _check_locked(joints, dict(locked or {}), source)
    for link in links:
        name = link.get("name", "")
        if name in moved_by and (moved_by[name] != "fixed" or link.find("inertial") is not None):
            try:
                _inertial(link, name, source)
            except URDFError as err:
                if moved is None or name in moved:
                    raise
                warnings.warn(f"{err}; kept as given: the arm does not move this link",
                              PhysicallyImplausibleInertia, stacklevel=3)
        for k, visual in enumerate(link.findall("visual")):
            _origin(visual, source, f"link '{name}'/visual[{k}]")
    return root


def _joint(joint: ElementTree.Element, source: str, link_names: set[str], parent_of: Mapping[str, str],
           seen: Mapping[str, JointInfo]) -> tuple[str, JointInfo, str, str]:
    name = joint.get("name")
    if not name:
        raise URDFError("a <joint> has no name", source=source)
    key = f"joint '{name}'"
    if name in seen:
        raise URDFError("joint name used twice", source=source, key=key)
    jtype = joint.get("type")
    if jtype not in SUPPORTED_JOINTS:
        raise URDFError(f"type {jtype!r} is not supported; supported: {', '.join(SUPPORTED_JOINTS)}",
                        source=source, key=key)
    parent_el, child_el = joint.find("parent"), joint.find("child")
    parent = parent_el.get("link") if parent_el is not None else None
    child = child_el.get("link") if child_el is not None else None
    if not parent or not child:
        raise URDFError(f"has no <{'parent' if not parent else 'child'} link=...>", source=source, key=key)
    for role, link_name in (("parent", parent), ("child", child)):
        if link_name not in link_names:
            raise URDFError(f"{role} link {link_name!r} does not exist", source=source, key=key)
    if child in parent_of:
        raise URDFError(f"link {child!r} is the child of two joints (a kinematic loop)", source=source, key=key)
    if child == parent:
        raise URDFError(f"link {child!r} is its own parent (a kinematic loop)", source=source, key=key)
    _origin(joint, source, key)
    limits = None
    if jtype != "fixed":
        axis_el = joint.find("axis")
        axis = _numbers(axis_el.get("xyz") if axis_el is not None else None, 3, source=source,
                        key=f"{key}/axis@xyz", default="1 0 0")
        if abs(math.hypot(*axis) - 1.0) > AXIS_UNIT_TOLERANCE:  # hypot: no overflow warning at 1e300
            raise URDFError(f"axis must be a unit vector, got {axis.tolist()}", source=source, key=f"{key}/axis@xyz")
        limit = joint.find("limit")
        if limit is not None and jtype != "continuous":
            lower = _numbers(limit.get("lower"), 1, source=source, key=f"{key}/limit@lower", default="0")[0]
            upper = _numbers(limit.get("upper"), 1, source=source, key=f"{key}/limit@upper", default="0")[0]
            if lower > upper:
                raise URDFError(f"limit lower {lower:g} > upper {upper:g}", source=source, key=f"{key}/limit")
            limits = (float(lower), float(upper))
    mimic = joint.find("mimic")
    master = mimic.get("joint") if mimic is not None else None
    if mimic is not None and not master:
        raise URDFError("<mimic> names no joint", source=source, key=key)
    return name, JointInfo(str(jtype), limits, master), parent, child


def _check_tree(link_names: list[str], parent_of: Mapping[str, str], children: Mapping[str, list[str]],
                source: str) -> None:
    roots = [n for n in link_names if n not in parent_of]
    if len(roots) != 1:
        detail = ", ".join(roots) if roots else "none: every link has a parent, so the joints form a loop"
        raise URDFError(f"must have exactly one root link, has {detail}", source=source)
    reached, stack = set(), [roots[0]]
    while stack:
        name = stack.pop()
        if name in reached:
            raise URDFError(f"link {name!r} is reached twice (a kinematic loop)", source=source)
        reached.add(name)
        stack.extend(children[name])
    if len(reached) != len(link_names):
        missing = sorted(set(link_names) - reached)
        raise URDFError(f"links not connected to the root {roots[0]!r}: {', '.join(missing)} (a loop)",
                        source=source)


def _check_locked(joints: Mapping[str, JointInfo], locked: Mapping[str, float], source: str) -> None:
    """Locked joints exist, move, hold values within their limits; prismatic and mimic joints are locked."""
    movable = [n for n, j in joints.items() if j.kind != "fixed"]
    for name, value in locked.items():
        if name not in joints or joints[name].kind == "fixed":
            raise UnknownNameError("joint to lock", name, movable, source=f"{source}: locked_joints")
        number = validate.real(value, source=source, key=f"locked_joints.{name}", error=URDFError)
        if joints[name].kind in BASE_JOINTS and number != 0.0:
            raise URDFError(f"a {joints[name].kind} joint (a mobile base) is locked at its neutral pose only: give 0, "
                            f"got {number:g}", source=source, key=f"locked_joints.{name}")
        lim = joints[name].limits
        if lim is not None and not lim[0] - LIMIT_SLACK <= number <= lim[1] + LIMIT_SLACK:
            unit = "m" if joints[name].kind == "prismatic" else "rad"
            raise URDFError(f"{number:g} {unit} is outside the joint's limits [{lim[0]:g}, {lim[1]:g}] {unit}",
                            source=source, key=f"locked_joints.{name}")
    for name, info in joints.items():
        if info.mimics is not None and info.kind != "fixed" and (name not in locked or info.mimics not in locked):
            raise URDFError(f"mimics joint {info.mimics!r}: lock both it and {info.mimics!r} (locked_joints); "
                            "Pinocchio would make it an independent joint", source=source, key=f"joint '{name}'")
        if info.kind in BASE_JOINTS and name not in locked:
            raise URDFError(f"a {info.kind} joint (a mobile base) is supported only when locked, as it is by default "
                            "off the arm's chain: here it lies between the arm's joints", source=source,
                            key=f"joint '{name}'")
        if info.kind in LOCKABLE_JOINTS and name not in locked:
            raise URDFError(f"a {info.kind} joint is supported only when locked (give it in locked_joints with "
                            "its value in m): the workspace controllers move revolute joints", source=source,
                            key=f"joint '{name}'")


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Keep what compiled code writes on file descriptor 2 meanwhile out of the user's terminal (urdfdom
    prints an "Error: ..." line for each element it cannot parse): the text is in the yielded list after."""
    said: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as capture:
            os.dup2(capture.fileno(), 2)
            try:
                yield said
            finally:
                os.dup2(saved, 2)
                capture.seek(0)
                said.append(capture.read(4096).decode("utf-8", errors="replace"))
    finally:
        os.close(saved)
