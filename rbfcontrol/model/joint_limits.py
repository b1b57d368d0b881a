"""Which joint limit a configuration breaks, and what set it: the lines of a joint-limit failure
(``rbfcontrol.sim.feasibility``) name the joint, its value, its limits [deg] and the file and key that
set them (a DH table's ``link[i].qlim_deg``, or a URDF joint's ``<limit>``)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from .dh import UNLIMITED_RANGE_RAD, DHTable

FloatArray = npt.NDArray[np.float64]


def dof_joint_names(model: Any) -> list[str]:
    """The joint name of each degree of freedom of the Pinocchio ``model``."""
    out: list[str] = []
    for joint, name in zip(model.joints[1:], list(model.names)[1:], strict=True):
        out += [name] * joint.nv
    return out


def urdf_limit_sources(model: Any, source: str) -> list[str]:
    """Per degree of freedom: the URDF joint whose ``<limit>`` set its range."""
    return [f"{source}: joint {name!r} <limit>" for name in dof_joint_names(model)]


def dh_limit_sources(table: DHTable) -> list[str]:
    """Per link of a DH table: its ``qlim_deg``/``qlim`` key, or the generated URDF's wide range."""
    lo, hi = (round(math.degrees(x)) for x in UNLIMITED_RANGE_RAD)
    return [f"{table.source}: link[{i + 1}].{link.qlim_key}" if link.qlim_key else
            f"{table.source}: link[{i + 1}] gives no qlim_deg, so the URDF's [{lo}, {hi}]°"
            for i, link in enumerate(table.links)]


def limit_violations(q_rad: FloatArray, lower_rad: FloatArray, upper_rad: FloatArray, names: Sequence[str],
                     sources: Sequence[str], tol_rad: float = 1e-9) -> list[str]:
    """One line per joint of ``q_rad`` outside [``lower_rad``, ``upper_rad``]: the joint, its value and
    limits [deg], and what set them."""
    out = []
    for i, (q, lo, hi) in enumerate(zip(q_rad, lower_rad, upper_rad, strict=True)):
        if q < lo - tol_rad or q > hi + tol_rad:
            out.append(f"joint {i + 1} ({names[i]}) at {math.degrees(q):.1f}°, outside "
                       f"[{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]° (set by {sources[i]})")
    return out


def angle_limits(model: Any) -> tuple[FloatArray, FloatArray]:
    """Joint limits [rad] per degree of freedom of ``model`` (±inf for a continuous joint)."""
    lower, upper = np.full(model.nv, -np.inf), np.full(model.nv, np.inf)
    for joint in model.joints[1:]:
        if joint.nq == joint.nv:
            lower[joint.idx_v: joint.idx_v + joint.nv] = model.lowerPositionLimit[joint.idx_q: joint.idx_q + joint.nq]
            upper[joint.idx_v: joint.idx_v + joint.nv] = model.upperPositionLimit[joint.idx_q: joint.idx_q + joint.nq]
    return lower, upper
