"""The ``[plant]`` table: the plant is the scenario's arm with these changes (:mod:`rbfcontrol.sim.plant_arm`) and
friction in its joints (:mod:`rbfcontrol.sim.friction`), the controllers' model the arm as the scenario names it.
Each key takes one number for every link or joint, or a list of one per link or joint, checked against the arm when
it is built (:func:`check_arm`)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from .. import validate as v
from ..errors import ScenarioError
from ..sim.actuator import MAX_DELAY, Drives
from ..sim.encoder import VELOCITIES, Encoders
from ..sim.friction import MODELS, PARAMETERS, Friction
from ..sim.plant_arm import ArmChanges

#: the keys of each friction model's own terms (friction_viscous belongs to both)
FRICTION_KEYS = {"coulomb_viscous": ("friction_coulomb", "friction_velocity"),
                 "sigmoid": ("friction_phi1", "friction_phi2", "friction_phi3")}


def _values(tab: Mapping[str, Any], key: str, default: float, s: str, *, minimum: float,
            strict: bool = False, unit: str = "", infinite: bool = False, table: str = "plant"
            ) -> tuple[float, ...]:
    """One number, or a flat list of them, each ``>= minimum`` (``> minimum`` if ``strict``); a key left out is
    ``default`` (``infinite``: inf, no limit, which a file cannot write)."""
    if infinite and key not in tab:
        return (default,)
    raw = tab.get(key, default)
    dotted = f"{table}.{key}"
    if isinstance(raw, list):
        if not raw:
            raise ScenarioError("must be a number or a non-empty list of numbers", source=s, key=dotted)
        return tuple(v.real(x, source=s, key=dotted, error=ScenarioError, minimum=minimum, strict_minimum=strict,
                            unit=unit) for x in raw)
    return (v.real(raw, source=s, key=dotted, error=ScenarioError, minimum=minimum, strict_minimum=strict,
                   unit=unit),)


def _point(value: Any, s: str) -> tuple[float, float, float]:
    x, y, z = v.vector(value, 3, source=s, key="plant.com_offset", error=ScenarioError)
    return float(x), float(y), float(z)


def plant(tab: Mapping[str, Any], s: str) -> ArmChanges:
    """The arm's changes of the ``[plant]`` table."""
    offset = tab.get("com_offset", [0.0, 0.0, 0.0])
    rows = offset if isinstance(offset, list) and offset and isinstance(offset[0], list) else [offset]
    offsets = tuple(_point(row, s) for row in rows)
    return ArmChanges(mass_scale=_values(tab, "mass_scale", 1.0, s, minimum=0.0, strict=True),
                      com_offset_m=offsets,
                      armature_kg_m2=_values(tab, "armature", 0.0, s, minimum=0.0, unit="kg m²"))


def friction(tab: Mapping[str, Any], s: str) -> Friction:
    """The joints' friction of the ``[plant]`` table (:mod:`rbfcontrol.sim.friction`)."""
    model = v.choice(tab.get("friction_model", "coulomb_viscous"), MODELS, source=s, key="plant.friction_model",
                     error=ScenarioError)
    other = "sigmoid" if model == "coulomb_viscous" else "coulomb_viscous"
    for key in FRICTION_KEYS[other]:
        if key in tab:
            raise ScenarioError(f"belongs to friction_model = {other!r}, but friction_model = {model!r}", source=s,
                                key=f"plant.{key}")
    return Friction(model=model, viscous=_values(tab, "friction_viscous", 0.0, s, minimum=0.0, unit="N m s/rad"),
                    coulomb=_values(tab, "friction_coulomb", 0.0, s, minimum=0.0, unit="N m"),
                    velocity=_values(tab, "friction_velocity", 0.01, s, minimum=0.0, strict=True, unit="rad/s"),
                    phi1=_values(tab, "friction_phi1", 0.0, s, minimum=0.0, unit="N m"),
                    phi2=_values(tab, "friction_phi2", 0.0, s, minimum=0.0, unit="s/rad"),
                    phi3=_values(tab, "friction_phi3", 0.0, s, minimum=-1e3, unit="rad/s"))


def drives(tab: Mapping[str, Any], s: str) -> Drives:
    """The drives' limits and delay of the ``[plant]`` table (:mod:`rbfcontrol.sim.actuator`)."""
    delay = tab.get("delay", 0)
    if isinstance(delay, bool) or not isinstance(delay, int) or not 0 <= delay <= MAX_DELAY:
        raise ScenarioError(f"must be a whole number of control periods from 0 to {MAX_DELAY}, got {delay!r}",
                            source=s, key="plant.delay")
    return Drives(torque_limit_n_m=_values(tab, "torque_limit", math.inf, s, minimum=0.0, strict=True,
                                           unit="N m", infinite=True),
                  torque_rate_limit_n_m_s=_values(tab, "torque_rate_limit", math.inf, s, minimum=0.0, strict=True,
                                                  unit="N m/s", infinite=True),
                  velocity_limit_rad_s=_values(tab, "velocity_limit", math.inf, s, minimum=0.0, strict=True,
                                               unit="rad/s", infinite=True),
                  delay=delay)


def encoder(tab: Mapping[str, Any], s: str, dt_s: float, seed: int) -> Encoders:
    """The ``[encoder]`` table, the joint sensors (:mod:`rbfcontrol.sim.encoder`), at the control period ``dt_s``
    [s]; the noise's seed defaults to the run's ``simulation.seed`` (an absent table: 0, and no sensor at all)."""
    def per_joint(key: str, strict: bool) -> tuple[float, ...]:
        return _values(tab, key, 0.0, s, minimum=0.0, strict=strict and key in tab, unit="rad", table="encoder")

    velocity = v.choice(tab.get("velocity", "plant"), VELOCITIES, source=s, key="encoder.velocity",
                        error=ScenarioError)
    nyquist = 0.5 / dt_s
    cutoff = v.real(tab.get("velocity_cutoff", min(100.0, 0.25 / dt_s)), source=s, key="encoder.velocity_cutoff",
                    error=ScenarioError, minimum=0.0, strict_minimum=True, unit="Hz")
    if not cutoff < nyquist:
        raise ScenarioError(f"must be below the Nyquist frequency 1/(2 dt) = {nyquist:g} Hz, got {cutoff:g} Hz",
                            source=s, key="encoder.velocity_cutoff")
    own_seed = tab.get("seed", seed if tab else 0)  # the run's seed where the table asks for noise
    if isinstance(own_seed, bool) or not isinstance(own_seed, int) or own_seed < 0:
        raise ScenarioError(f"must be a whole number >= 0, got {own_seed!r}", source=s, key="encoder.seed")
    return Encoders(noise_std_rad=per_joint("noise_std", False), resolution_rad=per_joint("resolution", True),
                    velocity=velocity, velocity_cutoff_hz=cutoff, seed=own_seed)


def check_arm(changes: ArmChanges, joint_friction: Friction, limits: Drives, n: int, s: str,
              sensors: Encoders | None = None) -> None:
    """Each per-link or per-joint list holds one value or ``n``."""
    lists = [("plant.mass_scale", changes.mass_scale, "link"), ("plant.com_offset", changes.com_offset_m, "link"),
             ("plant.armature", changes.armature_kg_m2, "joint"),
             ("plant.torque_limit", limits.torque_limit_n_m, "joint"),
             ("plant.torque_rate_limit", limits.torque_rate_limit_n_m_s, "joint"),
             ("plant.velocity_limit", limits.velocity_limit_rad_s, "joint")]
    lists += [(f"plant.friction_{name}", getattr(joint_friction, name), "joint") for name in PARAMETERS]
    if sensors is not None:
        lists += [("encoder.noise_std", sensors.noise_std_rad, "joint"),
                  ("encoder.resolution", sensors.resolution_rad, "joint")]
    for key, values, what in lists:
        if len(values) not in (1, n):
            raise ScenarioError(f"must hold one value or {n} (one per {what} of the arm), got {len(values)}",
                                source=s, key=key)
