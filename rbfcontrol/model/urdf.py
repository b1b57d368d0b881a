"""DH table to URDF text (built with yourdfpy's object model).

Frames. URDF puts each child link's frame at its joint, rotating with it, so:

- ``standard``: URDF ``link{i}`` is DH frame i-1 turned by θ_i; DH frame i is ``Tz(d_i) Tx(a_i) Rx(α_i)``
  further on (the rest of the link). Joint i's origin is the rest of link i-1 (or ``base``) times
  ``Rz(offset_i)``.
- ``modified``: URDF ``link{i}`` is DH frame i; joint i's origin is ``Rx(α_i) Tx(a_i) Tz(d_i) Rz(offset_i)``.

The fixed link ``ee`` sits at the last DH frame times ``tool``. Inertial data given in DH frame i is
moved into the URDF link frame (COM transformed, inertia rotated). Links without inertial data get
the slender-rod model along their DH segments, which are also drawn as cylinders for the viewer.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import yourdfpy
from lxml import etree

from ..errors import PhysicallyImplausibleInertia
from .dh import ROD_RADIUS_M, UNLIMITED_RANGE_RAD, DHTable, FloatArray, rod_inertial, rot_x, rot_z, rpy_to_matrix, trans

#: Effort [N m] and velocity [rad/s] limits written to satisfy the URDF schema; not used by the simulator.
NOMINAL_EFFORT_NM, NOMINAL_VELOCITY_RAD_S = 1000.0, 10.0
VISUAL_RADIUS_M = 0.03  # [m] radius of the cylinders drawn along the DH segments
JOINT_VISUAL = (0.05, 0.12)  # [m] radius and length of the cylinder drawn along each joint axis
_GREY = yourdfpy.Material(name="link_grey", color=yourdfpy.Color(rgba=np.array([0.7, 0.72, 0.75, 1.0])))
_ORANGE = yourdfpy.Material(name="joint_orange", color=yourdfpy.Color(rgba=np.array([0.95, 0.55, 0.1, 1.0])))
#: A committed URDF and a regeneration agree when they are the same XML tree, with the same text outside the
#: numbers, every number within this relative tolerance [-] (the last bits of the inertias' rotations and the
#: masses' products differ between CPUs, libm's and NumPy's SIMD paths: about 1e-16 relative; an edit of a
#: table moves a number far more) ...
URDF_NUMBER_RTOL = 1e-12
#: ... and this absolute floor, in each number's SI unit (m, kg, kg m²): the round-off of a zero (a rotated
#: inertia's product of inertia of 9.7e-18 kg m²) has no relative scale of its own.
URDF_NUMBER_ATOL = 1e-15
#: An origin's ``rpy`` is compared as the rotation it names, each entry of the matrix within this [-]: at a
#: pitch of ±π/2 (gimbal lock; the Panda's frames) a last-bit change of the matrix flips the angles written to
#: another triple of the same rotation.
URDF_ROTATION_ATOL = 1e-12
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def link_rest(table: DHTable, i: int) -> FloatArray:
    """Pose (4×4) of DH frame i in URDF ``link{i+1}``'s frame (``i`` 0-based)."""
    link = table.links[i]
    if table.convention == "standard":
        return trans(0, 0, link.d_m) @ trans(link.a_m, 0, 0) @ rot_x(link.alpha_rad)
    return np.eye(4)


def joint_origin(table: DHTable, i: int) -> FloatArray:
    """Origin (4×4) of URDF ``joint{i+1}`` in its parent link's frame (``i`` 0-based)."""
    link = table.links[i]
    parent = table.base if i == 0 else link_rest(table, i - 1)
    if table.convention == "standard":
        return parent @ rot_z(link.offset_rad)
    return parent @ rot_x(link.alpha_rad) @ trans(link.a_m, 0, 0) @ trans(0, 0, link.d_m) @ rot_z(link.offset_rad)


def link_segments(table: DHTable, i: int) -> list[tuple[FloatArray, FloatArray]]:
    """The DH segments of link ``i`` (0-based; -1 for ``base_link``) as point pairs in its URDF frame."""
    origin = np.zeros(3)
    if table.convention == "standard":
        if i < 0:
            return []
        link = table.links[i]
        knee = np.array([0.0, 0.0, link.d_m])
        return [(origin, knee), (knee, np.array([link.a_m, 0.0, link.d_m]))]
    # modified: a link carries the segments up to the next joint (or the tool)
    if i + 1 < table.n:
        nxt = table.links[i + 1]
        knee = np.array([nxt.a_m, 0.0, 0.0])
        end = knee + (rot_x(nxt.alpha_rad) @ np.array([0.0, 0.0, nxt.d_m, 0.0]))[:3]
        return [(origin, knee), (knee, end)]  # for base_link (i = -1): up to joint 1
    return [(origin, np.array(table.tool[:3, 3], dtype=float))]


def _segment_visual(p0: FloatArray, p1: FloatArray, name: str) -> yourdfpy.Visual | None:
    length = float(np.linalg.norm(p1 - p0))
    if length < 1e-9:
        return None
    return yourdfpy.Visual(name=name, origin=_z_to(p1 - p0, (p0 + p1) / 2),
                           geometry=yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=VISUAL_RADIUS_M,
                                                                                 length=length)),
                           material=_GREY)


def _z_to(direction: FloatArray, centre: FloatArray) -> FloatArray:
    """A pose whose z axis points along ``direction`` with origin ``centre``."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    out = np.eye(4)
    out[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    out[:3, 3] = centre
    return out


def _inertial(table: DHTable, i: int) -> yourdfpy.Inertial:
    link = table.links[i]
    if link.com_m is None or link.inertia_kg_m2 is None:
        com, inertia = rod_inertial(link_segments(table, i), link.mass_kg, ROD_RADIUS_M)
    else:  # given in DH frame i: move into the URDF link frame
        rest = link_rest(table, i)
        com = rest[:3, :3] @ link.com_m + rest[:3, 3]
        inertia = rest[:3, :3] @ link.inertia_kg_m2 @ rest[:3, :3].T
    return yourdfpy.Inertial(origin=trans(*com), mass=link.mass_kg, inertia=inertia)


def _visuals(table: DHTable, i: int) -> list[yourdfpy.Visual]:
    name = "base_link" if i < 0 else f"link{i + 1}"
    out = [vis for k, (p0, p1) in enumerate(link_segments(table, i))
           if (vis := _segment_visual(p0, p1, f"{name}_segment{k}")) is not None]
    if i >= 0:  # the joint axis is z of this link's frame
        radius, length = JOINT_VISUAL
        out.append(yourdfpy.Visual(name=f"{name}_axis", origin=np.eye(4), material=_ORANGE,
                                   geometry=yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=radius,
                                                                                         length=length))))
    return out


def dh_to_urdf(table: DHTable) -> str:
    """The URDF text of ``table``: links ``base_link``, ``link1``..``linkN``, ``ee``; joints
    ``joint1``..``jointN`` (revolute about z) and the fixed ``ee_joint``."""
    # base_link carries no dynamics (it is fixed), but URDF and Pinocchio want an inertial anyway
    base_inertial = yourdfpy.Inertial(origin=np.eye(4), mass=0.0, inertia=np.zeros((3, 3)))
    links = [yourdfpy.Link(name="base_link", inertial=base_inertial, visuals=_visuals(table, -1))]
    joints = []
    for i, link in enumerate(table.links):
        links.append(yourdfpy.Link(name=f"link{i + 1}", inertial=_inertial(table, i), visuals=_visuals(table, i)))
        lower, upper = link.qlim_rad if link.qlim_rad is not None else UNLIMITED_RANGE_RAD
        joints.append(yourdfpy.Joint(
            name=f"joint{i + 1}", type="revolute", parent="base_link" if i == 0 else f"link{i}",
            child=f"link{i + 1}", origin=joint_origin(table, i), axis=np.array([0.0, 0.0, 1.0]),
            limit=yourdfpy.Limit(effort=NOMINAL_EFFORT_NM, velocity=NOMINAL_VELOCITY_RAD_S, lower=lower,
                                 upper=upper)))
    links.append(yourdfpy.Link(name="ee", inertial=yourdfpy.Inertial(origin=np.eye(4), mass=0.0,
                                                                      inertia=np.zeros((3, 3)))))
    joints.append(yourdfpy.Joint(name="ee_joint", type="fixed", parent=f"link{table.n}", child="ee",
                                 origin=link_rest(table, table.n - 1) @ table.tool))
    robot = yourdfpy.Robot(name=table.name, links=links, joints=joints, materials=[_GREY, _ORANGE])
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    # yourdfpy's write_xml_string drops its keyword arguments (0.0.60), so pretty-print with lxml
    body = etree.tostring(urdf.write_xml(), pretty_print=True, encoding="unicode")
    return (f'<?xml version="1.0" encoding="utf-8"?>\n<!-- Generated by rbfcontrol from the DH table '
            f"'{table.name}' ({table.convention} DH). Do not edit: regenerate with `rbfcontrol urdf`. -->\n"
            + body)


def same_urdf_text(committed: str, generated: str) -> bool:
    """Whether two URDF texts describe the same file for this project's purposes. Both are parsed (comments
    kept) and walked together: the same elements in the same order, the same attribute names, every number
    within :data:`URDF_NUMBER_RTOL` (floor :data:`URDF_NUMBER_ATOL`), every ``rpy`` the same rotation within
    :data:`URDF_ROTATION_ATOL`, all the rest (names, comments, words) equal as text; the whitespace between
    elements is layout. Comparing as numbers, not as text, keeps a file written on one CPU up to date on
    another. Text that is not XML is never the same."""
    try:
        trees = [ElementTree.fromstring(text.encode("utf-8"), parser=ElementTree.XMLParser(
            target=ElementTree.TreeBuilder(insert_comments=True))) for text in (committed, generated)]
    except ElementTree.ParseError:
        return False
    return _same_element(*trees)


def _same_element(a: ElementTree.Element, b: ElementTree.Element) -> bool:
    if a.tag != b.tag or list(a.attrib) != list(b.attrib) or len(a) != len(b):
        return False
    if not _same_words((a.text or "").strip(), (b.text or "").strip()):
        return False
    for key, value in a.attrib.items():
        same = _same_rotation(value, b.attrib[key]) if key == "rpy" else _same_words(value, b.attrib[key])
        if not same:
            return False
    return all(_same_element(x, y) for x, y in zip(a, b, strict=True))


def _same_words(a: str, b: str) -> bool:
    """Text split at its numbers: the rest equal, the numbers within tolerance."""
    if _NUMBER.split(a) != _NUMBER.split(b):
        return False
    x = np.array([float(v) for v in _NUMBER.findall(a)])
    y = np.array([float(v) for v in _NUMBER.findall(b)])
    return bool(np.all(np.abs(x - y) <= URDF_NUMBER_RTOL * np.maximum(np.abs(x), np.abs(y)) + URDF_NUMBER_ATOL))


def _same_rotation(a: str, b: str) -> bool:
    try:
        rpy = [np.array([float(v) for v in text.split()]) for text in (a, b)]
    except ValueError:
        return a == b
    if any(r.shape != (3,) for r in rpy):
        return a == b
    return bool(np.abs(rpy_to_matrix(rpy[0]) - rpy_to_matrix(rpy[1])).max() <= URDF_ROTATION_ATOL)


def _committed_text(path: Path) -> str | None:
    """The text of a committed URDF, or None where there is none to compare (missing, a folder, not UTF-8)."""
    try:
        return path.read_bytes().decode("utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def write_preset_urdfs(folder: str | Path, *, check: bool = False) -> list[str]:
    """Write ``folder/<preset>.urdf`` for every preset, or with ``check`` only compare; return the
    names of the files that were (or, with ``check``, would be) changed. A file is unchanged when
    :func:`same_urdf_text` says so: it is not rewritten for a last-bit difference."""
    from .presets import preset_names

    folder = Path(folder)
    changed = []
    for name in preset_names():
        with warnings.catch_warnings():  # a preset's published oddities warn when it is used, not here
            warnings.simplefilter("ignore", PhysicallyImplausibleInertia)
            text = dh_to_urdf(DHTable.from_preset(name))
        path = folder / f"{name}.urdf"
        committed = _committed_text(path)
        if committed is None or not same_urdf_text(committed, text):
            changed.append(path.name)
            if not check:
                folder.mkdir(parents=True, exist_ok=True)
                path.write_text(text, encoding="utf-8")
    return changed


def dh_frame_inertial(table: DHTable, i: int) -> tuple[float, FloatArray, FloatArray]:
    """Mass [kg], COM [m] and inertia about the COM [kg m²] of link ``i`` (0-based) in DH link frame i,
    the convention of DH tables (and of Robotics Toolbox), for given data or the rod model alike."""
    link = table.links[i]
    if link.com_m is not None and link.inertia_kg_m2 is not None:
        return link.mass_kg, link.com_m.copy(), link.inertia_kg_m2.copy()
    com, inertia = rod_inertial(link_segments(table, i), link.mass_kg, ROD_RADIUS_M)  # URDF link frame
    rest = link_rest(table, i)  # DH frame i in the URDF link frame
    rot = rest[:3, :3]
    return link.mass_kg, rot.T @ (com - rest[:3, 3]), rot.T @ inertia @ rot
