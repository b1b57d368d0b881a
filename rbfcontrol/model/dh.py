"""Denavit-Hartenberg tables: conventions, forward kinematics, inertial data, validation.

Conventions (one per table, named in the file, no default):

- ``standard``: ``T_i = Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i)``; joint i turns about z of frame i-1 and link
  frame i sits at the link's distal end.
- ``modified`` (Craig): ``T_i = Rx(α_i) Tx(a_i) Rz(θ_i) Tz(d_i)`` where row i holds Craig's
  ``a_{i-1}, α_{i-1}``; joint i turns about z of frame i, which sits at joint i.

In both, ``θ_i = q_i + offset_i`` and ``world_T_ee = base · T_1 ⋯ T_n · tool``. The centre of mass
``com`` [m] and the inertia [kg m²] about it are given in link frame i (Corke's Robotics Toolbox
convention), so published tables copy as they are. A link without them is a uniform slender rod
along its DH segments (see :func:`rod_inertial`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import files
from .. import validate as v
from ..errors import DHTableError, PhysicallyImplausibleInertia

FloatArray = npt.NDArray[np.float64]
CONVENTIONS = ("standard", "modified")
DEFAULT_GRAVITY_M_S2 = (0.0, 0.0, -9.81)
#: Radius [m] of the solid cylinder that stands for a link without inertial data (NOTES.md: "uniform
#: slender rod, solid cylinder of small radius"); it keeps the inertia about the rod axis non-zero.
ROD_RADIUS_M = 0.02
MAX_LENGTH_M = v.MAX_LENGTH_M  # [m] bound on a, d, the base and tool offsets and com

__all__ = ["DHLink", "DHTable", "PhysicallyImplausibleInertia", "inertia_matrix", "rod_inertial"]
_TOP_KEYS = ("name", "convention", "gravity", "base", "tool", "link")
_LINK_KEYS = ("a", "alpha", "alpha_deg", "d", "offset", "offset_deg", "qlim", "qlim_deg", "mass", "com",
              "inertia")
_POSE_KEYS = ("xyz", "rpy")


# --- elementary transforms -------------------------------------------------------------------------
def rot_x(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def rot_z(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def trans(x_m: float, y_m: float, z_m: float) -> FloatArray:
    out = np.eye(4)
    out[:3, 3] = (x_m, y_m, z_m)
    return out


def rpy_to_matrix(rpy_rad: Sequence[float] | FloatArray) -> FloatArray:
    """URDF roll-pitch-yaw: ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (3×3)."""
    r, p, y = rpy_rad
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_to_rpy(rot: FloatArray) -> FloatArray:
    """Inverse of :func:`rpy_to_matrix` (pitch in [-π/2, π/2])."""
    pitch = math.atan2(-rot[2, 0], math.hypot(rot[0, 0], rot[1, 0]))
    if abs(abs(pitch) - math.pi / 2) < 1e-12:  # gimbal lock: put everything in yaw
        yaw = math.atan2(-rot[0, 1], rot[1, 1])
        return np.array([0.0, pitch, yaw])
    return np.array([math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])])


def pose(xyz_m: Sequence[float] | FloatArray, rpy_rad: Sequence[float] | FloatArray) -> FloatArray:
    out = np.eye(4)
    out[:3, :3] = rpy_to_matrix(rpy_rad)
    out[:3, 3] = xyz_m
    return out


# --- the table -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class DHLink:
    """One revolute joint and the link it moves.

    Attributes:
        a_m: link length a [m].
        alpha_rad: link twist α [rad].
        d_m: link offset d [m].
        offset_rad: joint angle offset [rad], θ = q + offset.
        qlim_rad: joint limits (lower, upper) [rad], or None.
        mass_kg: link mass [kg].
        com_m: centre of mass in link frame i [m], or None for the rod model.
        inertia_kg_m2: 3×3 inertia about the COM, link frame i axes [kg m²], or None for the rod model.
    """

    a_m: float
    alpha_rad: float
    d_m: float
    offset_rad: float = 0.0
    qlim_rad: tuple[float, float] | None = None
    mass_kg: float = 0.0
    com_m: FloatArray | None = None
    inertia_kg_m2: FloatArray | None = None


@dataclass(frozen=True)
class DHTable:
    """A serial arm of revolute joints described by DH parameters (see the module docstring)."""

    name: str
    convention: str
    links: tuple[DHLink, ...]
    gravity_m_s2: FloatArray = field(default_factory=lambda: np.array(DEFAULT_GRAVITY_M_S2))
    base: FloatArray = field(default_factory=lambda: np.eye(4))
    tool: FloatArray = field(default_factory=lambda: np.eye(4))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.links)

    # loading
    @classmethod
    def from_toml(cls, path: str | Path) -> DHTable:
        """Load a DH table file (format in DESIGN.md); every value is validated."""
        return cls.from_dict(files.read_toml(path, DHTableError), source=files.describe(path))

    @classmethod
    def from_preset(cls, name: str) -> DHTable:
        """A built-in arm: see :func:`rbfcontrol.model.presets.preset_names`."""
        from .presets import preset_path  # presets are DH files shipped in the package

        return cls.from_toml(preset_path(name))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<DH table>") -> DHTable:
        """Build and validate a table from the parsed TOML structure."""
        err = DHTableError
        if not isinstance(data, Mapping):
            raise err("must be a table of keys", source=source)
        v.check_keys(data, _TOP_KEYS, source=source, prefix="", error=err, required=("name", "convention",
                                                                                       "link"))
        name = data["name"]
        if not isinstance(name, str) or not name.strip() or not name.replace("_", "").replace("-", "").isalnum():
            raise err(f"must be a non-empty name of letters, digits, '-' or '_', got {name!r}",
                      source=source, key="name")
        convention = v.choice(data["convention"], CONVENTIONS, source=source, key="convention", error=err)
        gravity = v.vector(data.get("gravity", DEFAULT_GRAVITY_M_S2), 3, source=source, key="gravity",
                           error=err)
        base = _pose_from(data.get("base", {}), source, "base")
        tool = _pose_from(data.get("tool", {}), source, "tool")
        rows = data["link"]
        if not isinstance(rows, list) or not rows:
            raise err("must be one or more [[link]] tables", source=source, key="link")
        links = tuple(_link_from(row, i + 1, source) for i, row in enumerate(rows))
        return cls(name=name, convention=convention, links=links, gravity_m_s2=gravity, base=base, tool=tool)

    # kinematics
    def link_transform(self, i: int, q_rad: float) -> FloatArray:
        """``T_i`` (4×4) of joint ``i`` (0-based) at joint angle ``q_rad`` [rad]."""
        link = self.links[i]
        theta = q_rad + link.offset_rad
        if self.convention == "standard":
            return rot_z(theta) @ trans(0, 0, link.d_m) @ trans(link.a_m, 0, 0) @ rot_x(link.alpha_rad)
        return rot_x(link.alpha_rad) @ trans(link.a_m, 0, 0) @ rot_z(theta) @ trans(0, 0, link.d_m)

    def frames(self, q_rad: npt.ArrayLike) -> list[FloatArray]:
        """World poses (4×4) of link frames 1..n, then of the tool (``ee``) frame."""
        q = v.finite_array("q", q_rad, (self.n,))
        out = []
        current = self.base.copy()
        for i in range(self.n):
            current = current @ self.link_transform(i, float(q[i]))
            out.append(current)
        out.append(current @ self.tool)
        return out

    def forward_kinematics(self, q_rad: npt.ArrayLike) -> FloatArray:
        """World pose (4×4) of the tool frame: ``base · T_1 ⋯ T_n · tool``."""
        return self.frames(q_rad)[-1]

    def reach_m(self) -> float:
        """Upper bound [m] of the tool's distance from the first joint axis origin: Σ(|a| + |d|) + |tool|."""
        return float(sum(abs(k.a_m) + abs(k.d_m) for k in self.links) + np.linalg.norm(self.tool[:3, 3]))


def _pose_from(table: Any, source: str, key: str) -> FloatArray:
    if not isinstance(table, Mapping):
        raise DHTableError("must be a table { xyz = [...], rpy = [...] }", source=source, key=key)
    v.check_keys(table, _POSE_KEYS, source=source, prefix=f"{key}.", error=DHTableError)
    xyz = v.vector(table.get("xyz", [0, 0, 0]), 3, source=source, key=f"{key}.xyz", error=DHTableError,
                   minimum=-MAX_LENGTH_M, maximum=MAX_LENGTH_M)
    rpy = v.vector(table.get("rpy", [0, 0, 0]), 3, source=source, key=f"{key}.rpy", error=DHTableError)
    return pose(xyz, rpy)


def _angle(row: Mapping[str, Any], name: str, source: str, prefix: str, *, required: bool) -> float:
    """An angle given once, either ``name`` [rad] or ``name_deg`` [deg]."""
    has_rad, has_deg = name in row, f"{name}_deg" in row
    if has_rad and has_deg:
        raise DHTableError(f"give {name!r} [rad] or {name + '_deg'!r} [deg], not both", source=source,
                           key=f"{prefix}{name}")
    if has_deg:
        return math.radians(v.real(row[f"{name}_deg"], source=source, key=f"{prefix}{name}_deg",
                                   error=DHTableError))
    if has_rad:
        return v.real(row[name], source=source, key=f"{prefix}{name}", error=DHTableError)
    if required:
        raise DHTableError(f"required: {name!r} [rad] or {name + '_deg'!r} [deg]", source=source,
                           key=f"{prefix}{name}")
    return 0.0


def _link_from(row: Any, index: int, source: str) -> DHLink:
    err = DHTableError
    prefix = f"link[{index}]."
    if not isinstance(row, Mapping):
        raise err("must be a table", source=source, key=f"link[{index}]")
    v.check_keys(row, _LINK_KEYS, source=source, prefix=prefix, error=err, required=("a", "d", "mass"))
    a, d = (v.real(row[k], source=source, key=prefix + k, error=err, minimum=-MAX_LENGTH_M, maximum=MAX_LENGTH_M,
                   unit="m") for k in ("a", "d"))
    alpha = _angle(row, "alpha", source, prefix, required=True)
    offset = _angle(row, "offset", source, prefix, required=False)
    qlim: tuple[float, float] | None = None
    if "qlim" in row and "qlim_deg" in row:
        raise err("give 'qlim' [rad] or 'qlim_deg' [deg], not both", source=source, key=prefix + "qlim")
    for key, scale in (("qlim", 1.0), ("qlim_deg", math.pi / 180)):
        if key in row:
            lim = v.vector(row[key], 2, source=source, key=prefix + key, error=err) * scale
            if not lim[0] < lim[1]:
                raise err(f"lower limit must be below upper, got {row[key]}", source=source, key=prefix + key)
            qlim = (float(lim[0]), float(lim[1]))
    mass = v.real(row["mass"], source=source, key=prefix + "mass", error=err, minimum=0.0, unit="kg")
    com = inertia = None
    if ("com" in row) != ("inertia" in row):
        raise err("give both 'com' and 'inertia', or neither (rod model)", source=source,
                  key=prefix + ("inertia" if "com" in row else "com"))
    if "com" in row:
        com = v.vector(row["com"], 3, source=source, key=prefix + "com", error=err, minimum=-MAX_LENGTH_M,
                       maximum=MAX_LENGTH_M)
        inertia = inertia_matrix(v.vector(row["inertia"], 6, source=source, key=prefix + "inertia", error=err))
        v.inertia(inertia, source=source, key=prefix + "inertia", error=err, stacklevel=4)
    return DHLink(a_m=a, alpha_rad=alpha, d_m=d, offset_rad=offset, qlim_rad=qlim, mass_kg=mass, com_m=com,
                  inertia_kg_m2=inertia)


def inertia_matrix(six: Sequence[float] | FloatArray) -> FloatArray:
    """``[Ixx, Iyy, Izz, Ixy, Iyz, Ixz]`` [kg m²] to the symmetric 3×3 matrix."""
    ixx, iyy, izz, ixy, iyz, ixz = six
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)


# --- the rod model ---------------------------------------------------------------------------------
def rod_inertial(segments: Sequence[tuple[FloatArray, FloatArray]], mass_kg: float,
                 radius_m: float = ROD_RADIUS_M) -> tuple[FloatArray, FloatArray]:
    """COM [m] and inertia about it [kg m²] of mass spread uniformly (by length) over solid cylinders
    of radius ``radius_m`` along ``segments`` (pairs of end points in one frame).

    Each cylinder of mass m, length L along unit axis u has ``I = m (3r² + L²)/12 (1 - u uᵀ) + m r²/2 u uᵀ``
    about its middle; the parts are combined with the parallel-axis theorem. Zero total length gives
    a solid sphere of radius ``radius_m`` at the first point.
    """
    lengths = np.array([np.linalg.norm(p1 - p0) for p0, p1 in segments])
    total = float(lengths.sum())
    if total < 1e-12:
        centre = segments[0][0] if segments else np.zeros(3)
        return np.array(centre, dtype=float), np.eye(3) * 0.4 * mass_kg * radius_m**2
    masses = mass_kg * lengths / total
    mids = [(p0 + p1) / 2 for p0, p1 in segments]
    com = sum(m * c for m, c in zip(masses, mids, strict=True)) / mass_kg if mass_kg > 0 else mids[0]
    inertia = np.zeros((3, 3))
    for m, length, (p0, p1), mid in zip(masses, lengths, segments, mids, strict=True):
        if length < 1e-12:
            continue
        u = (p1 - p0) / length
        uu = np.outer(u, u)
        inertia += m * (3 * radius_m**2 + length**2) / 12 * (np.eye(3) - uu) + m * radius_m**2 / 2 * uu
        r = mid - com
        inertia += m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return np.asarray(com, dtype=float), inertia
