"""An independent reference for DH tables, written for the tests from docs/dh-file.md alone.

It reads the TOML file with ``tomllib`` (not :mod:`rbfcontrol.model.dh`), multiplies the DH matrices with
NumPy, and computes the rigid-body dynamics directly in the DH frames: a Lagrangian mass matrix
``D = Σ m J_vᵀ J_v + J_ωᵀ R I Rᵀ J_ω``, the gravity torque as the gradient of the potential energy, and
a recursive Newton-Euler inverse dynamics in world axes. Nothing here imports rbfcontrol.model.urdf or
Pinocchio, so an agreement with :class:`rbfcontrol.model.robot.Robot` cross-checks the DH-to-URDF frames,
the COM and inertia placement and the Pinocchio wrapper at once.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
DEFAULT_GRAVITY_M_S2 = (0.0, 0.0, -9.81)


# --- elementary 4×4 transforms -------------------------------------------------------------------
def rx(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def rz(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1]])


def ry(angle_rad: float) -> FloatArray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0, s, 0], [0, 1.0, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])


def tx(dist_m: float) -> FloatArray:
    out = np.eye(4)
    out[0, 3] = dist_m
    return out


def tz(dist_m: float) -> FloatArray:
    out = np.eye(4)
    out[2, 3] = dist_m
    return out


def xyz_rpy(xyz_m: list[float], rpy_rad: list[float]) -> FloatArray:
    """URDF pose: translation, then ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    out = rz(rpy_rad[2]) @ ry(rpy_rad[1]) @ rx(rpy_rad[0])
    out[:3, 3] = xyz_m
    return out


# --- the table, read from TOML ---------------------------------------------------------------------
@dataclass(frozen=True)
class RefLink:
    a_m: float
    alpha_rad: float
    d_m: float
    offset_rad: float
    mass_kg: float
    com_m: FloatArray | None  # in DH link frame i
    inertia_kg_m2: FloatArray | None  # about the COM, DH link frame i axes


@dataclass(frozen=True)
class RefTable:
    convention: str
    links: tuple[RefLink, ...]
    gravity_m_s2: FloatArray
    base: FloatArray
    tool: FloatArray

    @property
    def n(self) -> int:
        return len(self.links)


def _angle(row: dict, name: str) -> float:
    if f"{name}_deg" in row:
        return math.radians(row[f"{name}_deg"])
    return float(row.get(name, 0.0))


def _pose(raw: dict | None) -> FloatArray:
    raw = raw or {}
    return xyz_rpy(raw.get("xyz", [0.0, 0.0, 0.0]), raw.get("rpy", [0.0, 0.0, 0.0]))


def read_table(path: str | Path) -> RefTable:
    """Parse a DH TOML file (format of docs/dh-file.md) with tomllib only."""
    with Path(path).open("rb") as fh:
        raw = tomllib.load(fh)
    links = []
    for row in raw["link"]:
        com = inertia = None
        if "com" in row:
            com = np.array(row["com"], dtype=float)
            ixx, iyy, izz, ixy, iyz, ixz = row["inertia"]
            inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
        links.append(RefLink(a_m=float(row["a"]), alpha_rad=_angle(row, "alpha"), d_m=float(row["d"]),
                             offset_rad=_angle(row, "offset"), mass_kg=float(row["mass"]), com_m=com,
                             inertia_kg_m2=inertia))
    return RefTable(convention=raw["convention"], links=tuple(links),
                    gravity_m_s2=np.array(raw.get("gravity", DEFAULT_GRAVITY_M_S2), dtype=float),
                    base=_pose(raw.get("base")), tool=_pose(raw.get("tool")))


# --- kinematics ------------------------------------------------------------------------------------
def dh_matrix(convention: str, link: RefLink, q_rad: float) -> FloatArray:
    """``Rz(θ) Tz(d) Tx(a) Rx(α)`` (standard) or ``Rx(α) Tx(a) Rz(θ) Tz(d)`` (modified), θ = q + offset."""
    theta = q_rad + link.offset_rad
    if convention == "standard":
        return rz(theta) @ tz(link.d_m) @ tx(link.a_m) @ rx(link.alpha_rad)
    if convention == "modified":
        return rx(link.alpha_rad) @ tx(link.a_m) @ rz(theta) @ tz(link.d_m)
    raise ValueError(convention)


def dh_frames(table: RefTable, q_rad: FloatArray) -> list[FloatArray]:
    """World poses ``[base, F_1, ..., F_n, ee]`` (4×4): F_i = base · T_1 ⋯ T_i, ee = F_n · tool."""
    out = [table.base.copy()]
    for link, q in zip(table.links, q_rad, strict=True):
        out.append(out[-1] @ dh_matrix(table.convention, link, float(q)))
    out.append(out[-1] @ table.tool)
    return out


def joint_axes(table: RefTable, frames: list[FloatArray]) -> tuple[FloatArray, FloatArray]:
    """Unit axes z_i (n×3) and a point o_i on each (n×3), world frame, of joints 1..n.

    Standard DH: joint i turns about z of frame i-1; modified DH: about z of frame i.
    """
    shift = 0 if table.convention == "standard" else 1
    axes = np.array([frames[i + shift][:3, 2] for i in range(table.n)])
    points = np.array([frames[i + shift][:3, 3] for i in range(table.n)])
    return axes, points


@dataclass(frozen=True)
class Body:
    """Inertial data of link i in the world: mass [kg], COM [m], inertia about the COM [kg m²]."""

    mass_kg: float
    com_m: FloatArray
    inertia_kg_m2: FloatArray


def bodies_from_table(table: RefTable, frames: list[FloatArray]) -> list[Body]:
    """COM and inertia given in DH link frame i (F_i) moved into the world."""
    out = []
    for i, link in enumerate(table.links):
        if link.com_m is None or link.inertia_kg_m2 is None:
            raise ValueError("the reference needs com/inertia on every link (or pass bodies)")
        frame = frames[i + 1]
        rot = frame[:3, :3]
        out.append(Body(link.mass_kg, rot @ link.com_m + frame[:3, 3], rot @ link.inertia_kg_m2 @ rot.T))
    return out


def com_jacobians(axes: FloatArray, points: FloatArray, bodies: list[Body]
                  ) -> list[tuple[FloatArray, FloatArray]]:
    """Per link, (J_v, J_ω) (3×n each) of its COM: column j ≤ i is (z_j × (c_i - o_j), z_j)."""
    n = len(bodies)
    out = []
    for i, body in enumerate(bodies):
        jv, jw = np.zeros((3, n)), np.zeros((3, n))
        for j in range(i + 1):
            jv[:, j] = np.cross(axes[j], body.com_m - points[j])
            jw[:, j] = axes[j]
        out.append((jv, jw))
    return out


# --- dynamics --------------------------------------------------------------------------------------
def lagrangian_mass_matrix(axes: FloatArray, points: FloatArray, bodies: list[Body]) -> FloatArray:
    """``D = Σ_i m_i J_v,iᵀ J_v,i + J_ω,iᵀ I_i J_ω,i`` (I_i in world axes) [kg m²]."""
    n = len(bodies)
    mass = np.zeros((n, n))
    for body, (jv, jw) in zip(bodies, com_jacobians(axes, points, bodies), strict=True):
        mass += body.mass_kg * jv.T @ jv + jw.T @ body.inertia_kg_m2 @ jw
    return mass


def potential_energy(bodies: list[Body], gravity_m_s2: FloatArray) -> float:
    """``V = -Σ m_i gᵀ c_i`` [J]."""
    return float(-sum(b.mass_kg * gravity_m_s2 @ b.com_m for b in bodies))


def gravity_torque(axes: FloatArray, points: FloatArray, bodies: list[Body], gravity_m_s2: FloatArray
                   ) -> FloatArray:
    """``G = ∂V/∂q = -Σ_i m_i J_v,iᵀ g`` [N m]."""
    out = np.zeros(len(bodies))
    for body, (jv, _) in zip(bodies, com_jacobians(axes, points, bodies), strict=True):
        out -= body.mass_kg * jv.T @ gravity_m_s2
    return out


def rnea(axes: FloatArray, points: FloatArray, bodies: list[Body], dq: FloatArray, ddq: FloatArray,
         gravity_m_s2: FloatArray) -> FloatArray:
    """Recursive Newton-Euler in world axes: ``τ = D q̈ + C q̇ + G`` [N m].

    Forward pass: ω_i = ω_{i-1} + q̇_i z_i, ω̇_i = ω̇_{i-1} + q̈_i z_i + q̇_i ω_{i-1} × z_i; the joint point
    o_i moves with link i-1, the COM c_i with link i; the base accelerates by -g (gravity).
    Backward pass: force f_i and moment n_i about o_i that link i-1 exerts on link i; τ_i = z_iᵀ n_i.
    """
    n = len(bodies)
    omega = np.zeros(3)
    omega_dot = np.zeros(3)
    acc_point = -np.asarray(gravity_m_s2, dtype=float)  # acceleration of o_{i-1} (moving with link i-1)
    prev_point = points[0].copy()
    omegas, omega_dots, acc_coms = [], [], []
    for i in range(n):
        r = points[i] - prev_point  # both on link i-1
        acc_point = acc_point + np.cross(omega_dot, r) + np.cross(omega, np.cross(omega, r))
        omega_dot = omega_dot + ddq[i] * axes[i] + dq[i] * np.cross(omega, axes[i])
        omega = omega + dq[i] * axes[i]
        rc = bodies[i].com_m - points[i]
        acc_coms.append(acc_point + np.cross(omega_dot, rc) + np.cross(omega, np.cross(omega, rc)))
        omegas.append(omega.copy())
        omega_dots.append(omega_dot.copy())
        prev_point = points[i]
    tau = np.zeros(n)
    force_next = np.zeros(3)
    moment_next = np.zeros(3)  # about o_{i+1}
    for i in reversed(range(n)):
        body = bodies[i]
        inertia = body.inertia_kg_m2
        f_body = body.mass_kg * acc_coms[i]
        force = f_body + force_next
        lever_next = points[i + 1] - points[i] if i + 1 < n else np.zeros(3)
        moment = (moment_next + np.cross(lever_next, force_next) + np.cross(body.com_m - points[i], f_body)
                  + inertia @ omega_dots[i] + np.cross(omegas[i], inertia @ omegas[i]))
        tau[i] = axes[i] @ moment
        force_next, moment_next = force, moment
    return tau


# --- the slender-rod model (docs/dh-file.md, docs/paper.md), for one straight segment ---------------------------
def rod_body(p0_m: FloatArray, p1_m: FloatArray, mass_kg: float, radius_m: float) -> Body:
    """A solid cylinder of radius ``radius_m`` from p0 to p1 (world): COM at the middle,
    ``I = m (3r² + L²)/12`` across the axis and ``m r²/2`` about it."""
    axis = p1_m - p0_m
    length = float(np.linalg.norm(axis))
    u = axis / length
    across = mass_kg * (3 * radius_m**2 + length**2) / 12
    along = mass_kg * radius_m**2 / 2
    inertia = across * (np.eye(3) - np.outer(u, u)) + along * np.outer(u, u)
    return Body(mass_kg, (p0_m + p1_m) / 2, inertia)


def composite_body(parts: list[Body]) -> Body:
    """Bodies rigidly joined: masses add, the COM is mass-weighted, inertias move to it (parallel axis)."""
    mass = sum(p.mass_kg for p in parts)
    com = sum(p.mass_kg * p.com_m for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        r = p.com_m - com
        inertia += p.inertia_kg_m2 + p.mass_kg * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return Body(mass, com, inertia)


def rod_bodies(table: RefTable, frames: list[FloatArray], radius_m: float) -> list[Body]:
    """The slender-rod model of every link, in the world, built from the DH frames.

    Standard DH: link i runs along its own DH segments, from the origin o_{i-1} of frame i-1 up
    ``d_i z_{i-1}`` to the knee, then to the origin of frame i. Modified DH: link i (at joint i) carries
    the segments to the next joint, from o_i along ``a_{i+1} x_i`` to the knee, then to o_{i+1}; the
    last link reaches the tool origin. Mass is spread uniformly by length; a link of zero length is a
    solid sphere of radius ``radius_m`` at its first point.
    """
    out = []
    for i, link in enumerate(table.links):
        if table.convention == "standard":
            start = frames[i]
            p0 = start[:3, 3]
            knee = p0 + link.d_m * start[:3, 2]
            end = frames[i + 1][:3, 3]
        else:
            start = frames[i + 1]
            p0 = start[:3, 3]
            if i + 1 < table.n:
                knee = p0 + table.links[i + 1].a_m * start[:3, 0]
                end = frames[i + 2][:3, 3]
            else:
                knee = end = frames[-1][:3, 3]
        pieces = [(a, b) for a, b in ((p0, knee), (knee, end)) if np.linalg.norm(b - a) > 1e-12]
        if not pieces:
            out.append(Body(link.mass_kg, p0.copy(), np.eye(3) * 0.4 * link.mass_kg * radius_m**2))
            continue
        total = sum(float(np.linalg.norm(b - a)) for a, b in pieces)
        out.append(composite_body([rod_body(a, b, link.mass_kg * float(np.linalg.norm(b - a)) / total,
                                            radius_m) for a, b in pieces]))
    return out
