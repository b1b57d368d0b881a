"""The ``[trajectory]`` table: the paper's spiral (eq. 24, ``kind = "spiral"``) or an exciting multisine
(``kind = "multisine"``), each with its own keys (:data:`KIND_KEYS`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import validate as v
from ..errors import ScenarioError
from ..sim.trajectories import MultiSine, Reference, Spiral

KINDS = ("spiral", "multisine")
KIND_KEYS = {"spiral": ("kind", "center", "radius", "omega", "z_rate", "z_amplitude", "z_omega"),
             "multisine": ("kind", "center", "omega", "harmonics", "amplitudes", "phases")}
MAX_HARMONIC = 1000  # [-] highest harmonic of a multisine


def trajectory(tr: Mapping[str, Any], s: str) -> Reference:
    """The reference the table describes (its keys checked against its kind)."""
    kind = v.choice(tr.get("kind", "spiral"), KINDS, source=s, key="trajectory.kind", error=ScenarioError)
    v.check_keys(tr, KIND_KEYS[kind], source=s, prefix="trajectory.", error=ScenarioError)
    center = tuple(v.vector(tr.get("center", [1.0, 1.0, 0.0]), 3, source=s, key="trajectory.center",
                            error=ScenarioError))
    if kind == "spiral":
        amplitude = _num(tr, "z_amplitude", 0.0, s, minimum=0.0)
        if amplitude > 0 and _num(tr, "z_rate", 0.0, s) != 0:
            raise ScenarioError("give z_rate (rise) or z_amplitude (oscillation), not both", source=s,
                                key="trajectory.z_amplitude")
        z_omega = _num(tr, "z_omega", 0.0, s, minimum=0.0)
        if amplitude > 0 and z_omega <= 0:
            raise ScenarioError("must be > 0 rad/s with z_amplitude", source=s, key="trajectory.z_omega")
        return Spiral(center_m=center, radius_m=_num(tr, "radius", 0.3, s, minimum=0.0),
                      omega_rad_s=_num(tr, "omega", math.pi, s),
                      z_rate_m_s=_num(tr, "z_rate", 0.0 if amplitude > 0 else 0.05, s),
                      z_amplitude_m=amplitude, z_omega_rad_s=z_omega)
    for key in ("omega", "harmonics", "amplitudes"):
        if key not in tr:
            raise ScenarioError("required key is missing (kind = 'multisine')", source=s, key=f"trajectory.{key}")
    omega = _num(tr, "omega", 0.0, s, minimum=0.0, strict=True)
    harmonics = tr["harmonics"]
    if (not isinstance(harmonics, list) or not harmonics
            or not all(isinstance(h, int) and not isinstance(h, bool) and 1 <= h <= MAX_HARMONIC for h in harmonics)
            or len(set(harmonics)) != len(harmonics)):  # whole numbers first: a list in the list is unhashable
        raise ScenarioError(f"must be distinct whole numbers from 1 to {MAX_HARMONIC}, got {harmonics!r}", source=s,
                            key="trajectory.harmonics")
    amplitudes = _rows(tr["amplitudes"], len(harmonics), s, "amplitudes")
    phases = _rows(tr.get("phases", [[0.0] * len(harmonics)] * 3), len(harmonics), s, "phases")
    return MultiSine(center_m=center, omega_rad_s=omega, harmonics=tuple(harmonics),
                     amplitudes_m=tuple(map(tuple, amplitudes)), phases_rad=tuple(map(tuple, phases)))


def _rows(value: Any, count: int, s: str, key: str) -> np.ndarray:
    """3 rows (x, y, z) of ``count`` finite numbers."""
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError as err:  # an integer past a float's range
        raise ScenarioError(f"must be 3 lists of {count} finite numbers (x, y, z; one per harmonic), got an integer "
                            "too large for a float", source=s, key=f"trajectory.{key}") from err
    except (TypeError, ValueError) as err:
        raise ScenarioError(f"must be 3 lists of {count} numbers (x, y, z; one per harmonic), got {value!r}",
                            source=s, key=f"trajectory.{key}") from err
    if arr.shape != (3, count) or not np.all(np.isfinite(arr)):
        raise ScenarioError(f"must be 3 lists of {count} finite numbers (x, y, z; one per harmonic), got "
                            f"shape {arr.shape}", source=s, key=f"trajectory.{key}")
    return arr


def _num(tab: Mapping[str, Any], key: str, default: float, s: str, *, minimum: float | None = None,
         strict: bool = False) -> float:
    from .keys import SCHEMA

    text = SCHEMA["trajectory"].get(key, "")
    unit = text.split("]")[0].lstrip("[") if text.startswith("[") else ""
    return v.real(tab.get(key, default), source=s, key=f"trajectory.{key}", error=ScenarioError, minimum=minimum,
                  strict_minimum=strict, unit=unit)
