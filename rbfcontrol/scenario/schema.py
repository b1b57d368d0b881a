"""The scenario file's schema: every table and key with its unit (:data:`SCHEMA`, printed by
``rbfcontrol scenarios --keys``), and the parsers that turn each table into validated plain objects.

Unknown keys and bad values are :class:`~rbfcontrol.errors.ScenarioError` naming the key (and the
nearest valid name). ``tomllib`` accepts ``nan`` and ``inf``: they stop here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import files
from .. import validate as v
from ..control.controllers import AdaptationGains, Gains
from ..control.environment import Wall
from ..control.impedance import ImpedanceModel
from ..control.networks import C_FORMS
from ..control.parametric import INITIAL as THETA_INITIAL
from ..errors import ScenarioError
from ..sim.planning import START_MODES
from ..sim.plant import INTEGRATORS, Payload, SensorFaults
from .keys import SCHEMA, TOP_LEVEL

CONTROLLERS = ("rbf", "pd", "exact", "nominal", "parametric", "python")
_E = ScenarioError

TOP_KEYS = (*TOP_LEVEL, *(k for k in SCHEMA if k != "controller.rbf"))
#: Bound on the nodes of a grid layer (l = nodes^inputs): memory and the 1 kHz budget.
MAX_GRID_NODES = 5000
#: At most this many control periods in one run: the log holds ~600 B a step (3 GB at the bound).
MAX_STEPS = 5_000_000


@dataclass(frozen=True)
class RBFOptions:
    """The ``[controller.rbf]`` table: centre rule and node count, boxes [rad], [rad/s], width rule,
    given centres, and the initial weights (``rbfcontrol.control.rbf`` explains the rules)."""

    centres: str = "line"
    nodes: int = 7
    q_box_rad: tuple[float, float] = (-1.5, 1.5)
    dq_box_rad_s: tuple[float, float] = (-1.5, 1.5)
    width_rule: str = "fixed"
    width: float = 10.0
    width_factor: float = 1.0
    centres_q: np.ndarray | None = None
    centres_z: np.ndarray | None = None
    initial: str = "zero"
    fit_samples: int = 2000
    c_form: str = "z"
    c_nodes: int = 2
    box_margin: float = 0.1
    weights: str | None = None


@dataclass(frozen=True)
class RunSettings:
    """The ``[simulation]`` table: duration [s], control period [s], integrator, plant steps per period
    (None: as many as the wall's stiffness needs), start mode and random seed."""

    duration_s: float
    dt_s: float
    integrator: str
    substeps: int | None
    start: str
    seed: int


def table(data: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    """The table ``key`` of ``data`` ({} when absent), refused when it is not a table."""
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise _E("must be a table", source=source, key=key)
    return value


def number(tab: Mapping[str, Any], key: str, default: float, source: str, section: str, *,
           minimum: float | None = None, strict: bool = False) -> float:
    """A finite number ``section.key`` (default if absent), its unit from :data:`SCHEMA` in the message."""
    text = SCHEMA.get(section, {}).get(key, "")
    unit = text.split("]")[0].lstrip("[") if text.startswith("[") else ""
    return v.real(tab.get(key, default), source=source, key=f"{section}.{key}", error=_E, minimum=minimum,
                  strict_minimum=strict, unit=unit)


def whole(value: Any, low: int, high: int, source: str, key: str) -> int:
    """A whole number from ``low`` to ``high``."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _E(f"must be a whole number from {low} to {high}, got {value!r}", source=source, key=key)
    return value


def check_steps(duration_s: float, dt_s: float, source: str, key: str) -> None:
    """Refuse a run of more than :data:`MAX_STEPS` control periods."""
    steps = duration_s / dt_s
    if steps > MAX_STEPS:
        raise _E(f"{duration_s:g} s at dt = {dt_s:g} s is {steps:.3g} control periods; at most {MAX_STEPS:,} "
                 f"(e.g. {MAX_STEPS * 0.001:g} s at 1 kHz)", source=source, key=key or None)




CONTACTS = ("spring", "mujoco")  #: the wall's contact: eq. (25) at the tip, or MuJoCo's soft contact


def environment(env: Mapping[str, Any], s: str) -> Wall | None:
    """The ``[environment]`` table: the wall of eq. (25), or None."""
    kind = v.choice(env.get("kind", "wall"), ("wall", "none"), source=s, key="environment.kind", error=_E)
    if kind == "none":
        return None
    normal = v.vector(env.get("normal", [1.0, 0.0, 0.0]), 3, source=s, key="environment.normal", error=_E)
    peak = float(np.max(np.abs(normal)))  # scaled first: the norm of [1e300, 0, 0] would overflow
    if peak < 1e-9:
        raise _E("must be a non-zero vector", source=s, key="environment.normal")
    direction = normal / peak
    contact = v.choice(env.get("contact", "spring"), CONTACTS, source=s, key="environment.contact", error=_E)
    friction = number(env, "friction", 0.0, s, "environment", minimum=0.0)
    if friction > 0.0 and contact != "mujoco":
        raise _E(f"the spring wall (eq. 25) is frictionless: contact = 'mujoco' for a wall with μ = {friction:g}",
                 source=s, key="environment.friction")
    return Wall(position_m=number(env, "position", 1.0, s, "environment"),
                normal=tuple(direction / np.linalg.norm(direction)),
                stiffness_n_m=number(env, "stiffness", 800.0, s, "environment", minimum=0.0),
                damping_n_s_m=number(env, "damping", 0.0, s, "environment", minimum=0.0), contact=contact,
                friction=friction)


def impedance(imp: Mapping[str, Any], s: str) -> ImpedanceModel:
    """The ``[impedance]`` table: M_m, B_m, K_m of eq. (16)."""
    return ImpedanceModel(mass_kg=number(imp, "mass", 1.0, s, "impedance", minimum=0.0, strict=True),
                          damping_n_s_m=number(imp, "damping", 40.0, s, "impedance", minimum=0.0),
                          stiffness_n_m=number(imp, "stiffness", 900.0, s, "impedance", minimum=0.0))


def controller(ctl: Mapping[str, Any], s: str, base_dir: Path | None = None
               ) -> tuple[str, Gains, AdaptationGains, RBFOptions]:
    """The ``[controller]`` table: its kind, the gains of eqs. (19)-(21), those of the adaptive law (23)
    and the networks' options."""
    kind = v.choice(ctl.get("kind", "rbf"), CONTROLLERS, source=s, key="controller.kind", error=_E)
    gains = Gains(lambda_1_s=number(ctl, "lambda", 10.0, s, "controller", minimum=0.0, strict=True),
                  k_n_s_m=number(ctl, "k", 200.0, s, "controller", minimum=0.0, strict=True),
                  k_s_n=number(ctl, "k_s", 1.0, s, "controller", minimum=0.0),
                  boundary_layer_m_s=number(ctl, "boundary_layer", 0.0, s, "controller", minimum=0.0))
    adaptation = AdaptationGains(gamma=number(ctl, "gamma", 0.4, s, "controller", minimum=0.0),
                                 m=number(ctl, "m", 0.8, s, "controller", minimum=0.0),
                                 n=number(ctl, "n", 0.6, s, "controller", minimum=0.0),
                                 sigma_1_s=number(ctl, "sigma", 0.0, s, "controller", minimum=0.0),
                                 projection=number(ctl, "projection", 0.0, s, "controller", minimum=0.0),
                                 dead_zone_m_s=number(ctl, "dead_zone", 0.0, s, "controller", minimum=0.0),
                                 gamma_theta=number(ctl, "gamma_theta", 10.0, s, "controller", minimum=0.0),
                                 theta_initial=v.choice(ctl.get("theta_initial", "model"), THETA_INITIAL, source=s,
                                                        key="controller.theta_initial", error=_E),
                                 theta_friction=v.boolean(ctl.get("theta_friction", False), source=s,
                                                          key="controller.theta_friction", error=_E),
                                 theta_friction_velocity_rad_s=number(ctl, "theta_friction_velocity", 0.01, s,
                                                                      "controller", minimum=0.0, strict=True),
                                 theta_projection=v.boolean(ctl.get("theta_projection", False), source=s,
                                                            key="controller.theta_projection", error=_E),
                                 theta_base=v.boolean(ctl.get("theta_base", False), source=s,
                                                      key="controller.theta_base", error=_E),
                                 theta_file=file_name(ctl.get("theta_file"), base_dir, s, "controller.theta_file"))
    if (adaptation.theta_initial == "file") != (adaptation.theta_file is not None):
        raise _E("theta_initial = 'file' and theta_file = 'FILE' go together", source=s,
                 key="controller.theta_file" if adaptation.theta_initial == "file" else "controller.theta_initial")
    return kind, gains, adaptation, rbf_options(ctl.get("rbf", {}), s, base_dir)


def file_name(value: Any, base_dir: Path | None, s: str, key: str) -> str | None:
    """The path of a file a key names (None for None), relative to the scenario's folder: refused unless a file."""
    if value is None:
        return None
    if not isinstance(value, str) or not value:
        raise _E(f"must be a file name, got {value!r}", source=s, key=key)
    path = Path(value) if base_dir is None else files.resolved(base_dir / value)
    if files.kind(path) != "file":
        raise _E(f"file not found: {files.describe(path)}", source=s, key=key)
    return str(path)


CENTRE_RULES = ("line", "grid", "path", "path_grid", "kmeans", "given")


def rbf_options(tab: Any, s: str, base_dir: Path | None = None) -> RBFOptions:
    """The ``[controller.rbf]`` table."""
    prefix = "controller.rbf"
    if not isinstance(tab, Mapping):
        raise _E("must be a table", source=s, key=prefix)
    v.check_keys(tab, SCHEMA[prefix], source=s, prefix=f"{prefix}.", error=_E)
    rule = v.choice(tab.get("centres", "line"), CENTRE_RULES, source=s, key=f"{prefix}.centres", error=_E)
    nodes = whole(tab.get("nodes", 7), 1, 2000, s, f"{prefix}.nodes")
    boxes = []
    for key, default in (("q_box", (-1.5, 1.5)), ("dq_box", (-1.5, 1.5))):
        box = v.vector(tab.get(key, default), 2, source=s, key=f"{prefix}.{key}", error=_E)
        if not box[0] < box[1]:
            raise _E(f"low must be below high, got {box.tolist()}", source=s, key=f"{prefix}.{key}")
        boxes.append((float(box[0]), float(box[1])))
    given: dict[str, np.ndarray | None] = {"centres_q": None, "centres_z": None}
    for key in given:
        if key in tab:
            arr = np.asarray(tab[key], dtype=float) if _is_matrix(tab[key]) else None
            if arr is None or arr.ndim != 2 or not np.all(np.isfinite(arr)):
                raise _E("must be a list of equal-length lists of finite numbers", source=s, key=f"{prefix}.{key}")
            given[key] = arr
    if rule == "given" and (given["centres_q"] is None or given["centres_z"] is None):
        raise _E("centres = 'given' needs both centres_q and centres_z", source=s, key=f"{prefix}.centres")
    if rule != "given" and (given["centres_q"] is not None or given["centres_z"] is not None):
        raise _E(f"given centres go with centres = 'given', not {rule!r}", source=s, key=f"{prefix}.centres")
    if rule == "grid" and nodes**6 > MAX_GRID_NODES:  # z = [q; q̇] has 6 inputs on 3 joints (more on more)
        raise _E(f"a grid of {nodes} per input is {nodes}^6 = {nodes**6:,} nodes on z = [q; q̇]; at most "
                 f"{MAX_GRID_NODES:,} (nodes <= {int(MAX_GRID_NODES ** (1 / 6))})", source=s, key=f"{prefix}.nodes")
    initial = v.choice(tab.get("initial", "zero"), ("zero", "fit", "file"), source=s, key=f"{prefix}.initial", error=_E)
    weights = tab.get("weights")
    if (initial == "file") != (weights is not None):
        raise _E("initial = 'file' and weights = 'FILE' go together", source=s,
                 key=f"{prefix}.{'weights' if initial == 'file' else 'initial'}")
    weights = file_name(weights, base_dir, s, f"{prefix}.weights")
    return RBFOptions(
        centres=rule, nodes=nodes, q_box_rad=boxes[0], dq_box_rad_s=boxes[1],
        width_rule=v.choice(tab.get("width_rule", "fixed"), ("fixed", "spacing"), source=s,
                            key=f"{prefix}.width_rule", error=_E),
        width=v.real(tab.get("width", 10.0), source=s, key=f"{prefix}.width", error=_E, minimum=0.0,
                     strict_minimum=True),
        width_factor=v.real(tab.get("width_factor", 1.0), source=s, key=f"{prefix}.width_factor", error=_E,
                            minimum=0.0, strict_minimum=True),
        centres_q=given["centres_q"], centres_z=given["centres_z"],
        initial=initial, fit_samples=whole(tab.get("fit_samples", 2000), 10, 100_000, s, f"{prefix}.fit_samples"),
        c_form=v.choice(tab.get("c_form", "z"), C_FORMS, source=s, key=f"{prefix}.c_form", error=_E),
        c_nodes=whole(tab.get("c_nodes", 2), 1, 2000, s, f"{prefix}.c_nodes"),
        box_margin=v.real(tab.get("box_margin", 0.1), source=s, key=f"{prefix}.box_margin", error=_E, minimum=0.0),
        weights=weights)


def sensor(tab: Mapping[str, Any], s: str) -> SensorFaults:
    """The ``[sensor]`` table: noise and dropout of the measured F_e."""
    dropout = None
    if "dropout" in tab:
        window = v.vector(tab["dropout"], 2, source=s, key="sensor.dropout", error=_E, minimum=0.0)
        if not window[0] < window[1]:
            raise _E(f"start must be before end, got {window.tolist()} s", source=s, key="sensor.dropout")
        dropout = (float(window[0]), float(window[1]))
    return SensorFaults(noise_std_n=number(tab, "noise_std", 0.0, s, "sensor", minimum=0.0), dropout_s=dropout,
                        dropout_mode=v.choice(tab.get("dropout_mode", "zero"), ("zero", "hold"), source=s,
                                              key="sensor.dropout_mode", error=_E))


def payload(tab: Mapping[str, Any], s: str) -> Payload | None:
    """The ``[payload]`` table, or None when it is absent or empty."""
    if not tab:
        return None
    offset = v.vector(tab.get("offset", [0.0, 0.0, 0.0]), 3, source=s, key="payload.offset", error=_E)
    return Payload(mass_kg=number(tab, "mass", 0.0, s, "payload", minimum=0.0),
                   time_s=number(tab, "time", 0.0, s, "payload", minimum=0.0),
                   offset_m=(float(offset[0]), float(offset[1]), float(offset[2])))


def run_settings(sim: Mapping[str, Any], s: str) -> RunSettings:
    """The ``[simulation]`` table."""
    duration = number(sim, "duration", 10.0, s, "simulation", minimum=0.0, strict=True)
    dt = number(sim, "dt", 0.001, s, "simulation", minimum=0.0, strict=True)
    if dt > duration:
        raise _E(f"must not exceed simulation.duration ({duration:g} s), got {dt:g} s", source=s,
                 key="simulation.dt")
    check_steps(duration, dt, s, "simulation.duration")
    substeps = sim.get("substeps", "auto")
    if substeps == "auto":
        substeps = None
    elif isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise _E(f"must be a whole number >= 1 or 'auto', got {substeps!r}", source=s, key="simulation.substeps")
    seed = sim.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _E(f"must be a whole number >= 0, got {seed!r}", source=s, key="simulation.seed")
    return RunSettings(
        duration_s=duration, dt_s=dt,
        integrator=v.choice(sim.get("integrator", "rk4"), (*INTEGRATORS, "implicitfast"), source=s,
                            key="simulation.integrator", error=_E),
        substeps=substeps,
        start=v.choice(sim.get("start", "equilibrium"), START_MODES, source=s, key="simulation.start", error=_E),
        seed=seed)


def _is_matrix(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(
        isinstance(row, list) and len(row) == len(value[0]) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in row) for row in value)
