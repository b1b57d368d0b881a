"""Which part of a URDF is the arm: its chain of joints from the base to the tool frame, the tool frame a URDF's
arm gets when ``ee_frame`` is not given, and the joints off that chain, which are locked by default.

Read from the URDF's XML, before Pinocchio sees it (a prismatic or mimic joint off the arm would be refused by
:func:`rbfcontrol.model.urdf_check.check_urdf` unless locked):

- **the chain** is the revolute and continuous joints on the path from the URDF's root link to ``ee_frame``'s
  link (a joint name stands for its child link), less those locked by hand (``locked_joints``);
- **the default tool frame** (no ``ee_frame``): a link named ``ee`` where there is one (:data:`DH_TIP`: the tip of
  the package's DH URDFs, and the default before there was a choice, so that such a URDF keeps its frame); else
  the arm's joints are the revolute and continuous joints that are
  neither a tool's (a name with one of :data:`TOOL_WORDS`, the joint's or its child link's) nor a mimic nor
  mimicked, nor locked by hand, and the prismatic ones past the first of them (which the URDF check then
  refuses, as the workspace controllers move revolute joints; a torso's lift before them is off the arm). The
  last arm joint is the one with the most arm joints on its path from the root (the first in the file on a tie:
  the first of two arms); the tool frame is the deepest link fixed to its child link through fixed joints only
  (or joints locked by hand), not a tool's (:data:`TOOL_FRAME_WORDS`), the last in the file on a tie (the UR5's
  ``tool0`` beside its ``ee_link``), or that child link itself;
- **locked by default**: every joint that is neither fixed, on the chain, nor locked by hand (wheels, a head, a
  torso, a gripper, another arm), at its neutral value: 0 (the nearest limit where 0 lies outside them; a mimic
  of a joint locked by hand at the value it mimics). A prismatic or mimic joint on the chain's path past its
  first joint is not locked: it is part of the arm, which the workspace controllers cannot move (refused by the
  URDF check);
- **the links the arm moves**: those past the chain's first joint. A physically impossible inertia on any other
  link (on the base, on a branch that stays put) does not enter the arm's dynamics: a warning, not a refusal.

A mobile base (example-robot-data's Tiago) is the URDF's root link, held fixed in the world: its wheels are
locked like any other joint off the chain. A URDF that cannot be read this way (not XML, a loop) gets no defaults
here; its check says what is wrong with it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from xml.etree import ElementTree

#: Words in a moving joint's or its child link's name (any case) that make it a tool's (a gripper's jaws, a hand's
#: fingers), not the arm's: the default tool frame stops before them ...
TOOL_WORDS = ("gripper", "finger", "hand", "thumb")
#: ... and in a fixed link's name: no default tool frame (the Panda's fixed ``panda_hand_tcp`` is a tool frame).
TOOL_FRAME_WORDS = ("gripper", "finger")
_MOVING = ("revolute", "continuous")
DH_TIP = "ee"  #: the tip link of every URDF rbfcontrol.model.dh generates, taken where a URDF has one


@dataclass(frozen=True)
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    lower_upper: tuple[float, float] | None
    mimic: str | None
    multiplier_offset: tuple[float, float] = (1.0, 0.0)  # a mimic's value = multiplier × its master's + offset


@dataclass(frozen=True)
class ArmChain:
    """The arm in a URDF: its tool frame (``chosen``: by the default of the module docstring), its chain of
    joints, the joints locked by default (name: value [rad or m]) and the links its joints move."""

    ee_frame: str
    chosen: bool
    chain: tuple[str, ...]
    locked: dict[str, float] = field(default_factory=dict)
    moved_links: frozenset[str] = frozenset()


def _tool(name: str, words: tuple[str, ...] = TOOL_WORDS) -> bool:
    return any(word in name.lower() for word in words)


def _limits(element: ElementTree.Element) -> tuple[float, float] | None:
    limit = element.find("limit")
    if limit is None or element.get("type") == "continuous":
        return None
    try:
        return float(limit.get("lower", "0")), float(limit.get("upper", "0"))
    except ValueError:
        return None


def _joints(root: ElementTree.Element) -> list[_Joint] | None:
    out = []
    for el in root.findall("joint"):
        parent, child = el.find("parent"), el.find("child")
        names = (el.get("name"), parent.get("link") if parent is not None else None,
                 child.get("link") if child is not None else None)
        if not all(names):
            return None
        mimic = el.find("mimic")
        try:
            factors = (float(mimic.get("multiplier", "1")), float(mimic.get("offset", "0"))) if mimic is not None \
                else (1.0, 0.0)
        except ValueError:
            return None
        out.append(_Joint(str(names[0]), str(el.get("type")), str(names[1]), str(names[2]), _limits(el),
                          mimic.get("joint") if mimic is not None else None, factors))
    return out


def _path(link: str, above: Mapping[str, _Joint]) -> list[_Joint] | None:
    """The joints from the root to ``link`` (None on a loop)."""
    path: list[_Joint] = []
    while link in above:
        joint = above[link]
        if len(path) > len(above):
            return None
        path.append(joint)
        link = joint.parent
    return path[::-1]


def _default_tip(joints: list[_Joint], above: Mapping[str, _Joint], hand_locked: Mapping[str, float]) -> str | None:
    """The link of the default tool frame (module docstring), or None for a URDF without an arm joint."""
    mimicked = {j.mimic for j in joints if j.mimic}

    def arm(j: _Joint) -> bool:  # a prismatic joint too: counted past a revolute one, for the check to refuse
        return j.kind in (*_MOVING, "prismatic") and not (_tool(j.name) or _tool(j.child)) and j.mimic is None \
            and j.name not in mimicked and j.name not in hand_locked

    def count(path: list[_Joint]) -> int:
        first = next((k for k, j in enumerate(path) if arm(j) and j.kind in _MOVING), len(path))
        return sum(arm(j) for j in path[first:])

    best, best_count = None, 0
    for joint in joints:
        path = _path(joint.child, above)
        if arm(joint) and path is not None and (c := count(path)) > best_count:
            best, best_count = joint, c
    if best is None:
        return None
    order = {j.child: k for k, j in enumerate(joints)}
    candidates, stack = [(0, -1, best.child)], [(best.child, 0)]
    while stack:  # the links fixed to the last arm joint's child, not a tool's: (depth, place in the file, name)
        link, depth = stack.pop()
        for joint in joints:
            held = joint.kind == "fixed" or joint.name in hand_locked
            if joint.parent == link and held and not (_tool(joint.name, TOOL_FRAME_WORDS)
                                                      or _tool(joint.child, TOOL_FRAME_WORDS)):
                stack.append((joint.child, depth + 1))
                candidates.append((depth + 1, order[joint.child], joint.child))
    return max(candidates)[2]


def arm_chain(xml: str, ee_frame: str | None, hand_locked: Mapping[str, float]) -> ArmChain | None:
    """The arm of the URDF text ``xml`` for the tool frame ``ee_frame`` (None: the default one) with the joints
    ``hand_locked`` locked by hand; None where the URDF cannot be read so (its check then says why), where it has
    no arm joint to choose a tool frame after, or where ``ee_frame`` is no frame of it."""
    try:
        root = ElementTree.fromstring(xml)
    except ElementTree.ParseError:
        return None
    joints = _joints(root)
    if joints is None:
        return None
    above: dict[str, _Joint] = {}
    for joint in joints:
        if joint.child in above:
            return None  # a link with two parents: a loop, refused by the check
        above[joint.child] = joint
    links = {el.get("name") for el in root.findall("link")}
    if ee_frame is None and DH_TIP in links:  # the package's DH URDFs' tip: the default before one was chosen
        ee_frame = DH_TIP
    chosen = ee_frame is None
    if ee_frame is None:
        tip = _default_tip(joints, above, hand_locked)
        if tip is None:
            return None
        ee_frame = tip
    else:
        by_name = {j.name: j for j in joints}
        if ee_frame in links:
            tip = ee_frame
        elif ee_frame in by_name:
            tip = by_name[ee_frame].child
        else:
            return None
    path = _path(tip, above)
    if path is None:
        return None
    chain = [j for j in path if j.kind in _MOVING and j.name not in hand_locked]
    inside: set[str] = set()
    if chain:
        first = path.index(chain[0])
        inside = {j.name for j in path[first:]}
    locked = {j.name: _neutral(j, hand_locked) for j in joints  # (none where the frame is before every joint)
              if chain and j.kind != "fixed" and j.name not in hand_locked and j.name not in inside}
    moved = {link for link in above if chain and any(j.name == chain[0].name for j in _path(link, above) or [])}
    return ArmChain(ee_frame, chosen, tuple(j.name for j in chain), locked, frozenset(moved))


def _neutral(joint: _Joint, hand_locked: Mapping[str, float]) -> float:
    """A locked joint's value [rad or m]: 0, or the limit nearest to it where 0 lies outside the limits; a mimic
    of a joint locked by hand follows it (multiplier × its value + offset)."""
    value = 0.0
    if joint.mimic in hand_locked:
        multiplier, offset = joint.multiplier_offset
        value = multiplier * float(hand_locked[str(joint.mimic)]) + offset
    if joint.lower_upper is None:
        return value
    lower, upper = joint.lower_upper
    return min(max(value, lower), upper) if lower <= upper else value


def notes(ee_frame: str, chosen: bool, locked: Mapping[str, float]) -> list[str]:
    """What a run says about its arm: the tool frame it chose, the joints it locked by default [rad or m]."""
    out = [f"tool frame {ee_frame!r} (no ee_frame given: the last frame of the chain of revolute joints from the "
           "base)"] if chosen else []
    if locked:
        out.append("locked at their neutral value, off the chain from the base to the tool frame: "
                   + ", ".join(f"{name} = {value:g}" for name, value in locked.items()))
    return out
