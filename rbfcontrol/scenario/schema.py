"""The scenario file's schema: every table and key with its unit (:data:`SCHEMA`, printed by
``rbfcontrol scenarios --keys``), and the parsers that turn each table into validated plain objects.

Unknown keys and bad values are :class:`~rbfcontrol.errors.ScenarioError` naming the key (and the
nearest valid name). ``tomllib`` accepts ``nan`` and ``inf``: they stop here.
"""

from __future__ import annotations

import math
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
from ..errors import ScenarioError, UnknownNameError
from ..model.presets import preset_names
from ..sim.planning import START_MODES
from ..sim.plant import INTEGRATORS, Payload, SensorFaults
from ..sim.trajectories import Spiral

CONTROLLERS = ("rbf", "pd", "exact")
_E = ScenarioError

# key: description with its unit -- the schema, printed by `rbfcontrol scenarios --keys`
SCHEMA: dict[str, dict[str, str]] = {
    "robot": {"preset": "built-in arm name", "dh": "DH table file (relative to the scenario file)",
              "urdf": "URDF file", "ee_frame": "end-effector frame of the URDF (default 'ee')",
              "ik_seed_deg": "[deg] IK seed of the start configuration (default: best-conditioned)",
              "max_condition": "[-] bound on cond(J) (default 1e3)"},
    "trajectory": {"kind": "'spiral' (eq. 24)", "center": "[m]", "radius": "[m]", "omega": "[rad/s]",
                   "z_rate": "[m/s]"},
    "environment": {"kind": "'wall' (eq. 25) or 'none'", "position": "[m] along the normal",
                    "normal": "[-] into the wall", "stiffness": "[N/m] K_e"},
    "impedance": {"mass": "[kg] M_m", "damping": "[N s/m] B_m", "stiffness": "[N/m] K_m"},
    "controller": {"kind": "rbf | pd | exact", "lambda": "[1/s] Λ", "k": "[N s/m] K", "k_s": "[N] robust gain",
                   "boundary_layer": "[m/s] φ of sat(r/φ); 0 = sgn(r)", "gamma": "[kg s²/m²] Γ of D̂_x",
                   "m": "[kg/m²] M of Ĉ_x", "n": "[N/m] N of Ĝ_x", "sigma": "[1/s] σ-modification leakage",
                   "projection": "[-] bound on each network's weight norm; 0 = off",
                   "dead_zone": "[m/s] no adaptation while |r| is below it; 0 = off",
                   "rbf": "table of network options"},
    "controller.rbf": {"centres": "line | grid | path | given", "nodes": "[-] nodes (per input for grid)",
                       "q_box": "[rad] [low, high] of every joint (line, grid)",
                       "dq_box": "[rad/s] [low, high] of every joint rate (line, grid)",
                       "width_rule": "fixed | spacing", "width": "[rad or rad/s] b for 'fixed'",
                       "width_factor": "[-] b = factor × centre spacing for 'spacing'",
                       "centres_q": "[rad] (l, n) given centres on q",
                       "centres_z": "[rad, rad/s] (l, 2n) given centres on z",
                       "initial": "zero | fit: initial weights, or a least-squares fit to Pinocchio's matrices "
                                  "in a tube around the path (rbfcontrol.control.fitting)",
                       "fit_samples": "[-] states sampled for initial = 'fit' (default 2000)"},
    "simulation": {"duration": "[s]", "dt": "[s] control period", "integrator": "rk4 | euler",
                   "substeps": "[-] plant steps per control period, or 'auto' (default: enough for the wall)",
                   "start": "equilibrium | reference", "seed": "[-] random seed (noise)"},
    "sensor": {"noise_std": "[N] standard deviation of white noise on each axis of the measured F_e",
               "dropout": "[s] [start, end] window in which the force sensor fails",
               "dropout_mode": "zero | hold: what the failed sensor reads (0 N, or its last value)"},
    "payload": {"mass": "[kg] point mass added at the tip, unknown to the rbf and pd controllers (exact sees it)",
                "time": "[s] when it is added", "offset": "[m] its position in the ee frame"},
}
TOP_KEYS = ("extends", *(k for k in SCHEMA if k != "controller.rbf"))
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


def robot_spec(tab: Mapping[str, Any], s: str, base_dir: Path | None) -> dict[str, Any]:
    """The ``[robot]`` table, checked: exactly one of preset, dh, urdf; files resolved against
    ``base_dir`` (the scenario file's folder)."""
    robot = dict(tab)
    given = [k for k in ("preset", "dh", "urdf") if k in robot]
    if len(given) != 1:
        raise _E("give exactly one of 'preset', 'dh', 'urdf'", source=s, key="robot")
    for k in ("preset", "dh", "urdf", "ee_frame"):
        if k in robot and not isinstance(robot[k], str):
            raise _E(f"must be a string, got {robot[k]!r}", source=s, key=f"robot.{k}")
    if "ee_frame" in robot and "urdf" not in robot:
        raise _E("goes with 'urdf' only (a preset or DH table ends at frame 'ee')", source=s, key="robot.ee_frame")
    if "preset" in robot and robot["preset"] not in preset_names():
        raise UnknownNameError("preset", robot["preset"], preset_names(), source=f"{s}: robot.preset")
    for k in ("dh", "urdf"):
        if k in robot:
            path = Path(robot[k]) if base_dir is None else files.resolved(base_dir / robot[k])
            if files.kind(path) != "file":
                raise _E(f"file not found: {files.describe(path)}", source=s, key=f"robot.{k}")
            robot[k] = str(path)
    if "ik_seed_deg" in robot:
        robot["ik_seed_deg"] = v.vector(robot["ik_seed_deg"], None, source=s, key="robot.ik_seed_deg", error=_E)
    if "max_condition" in robot:
        robot["max_condition"] = v.real(robot["max_condition"], source=s, key="robot.max_condition", error=_E,
                                        minimum=1.0, strict_minimum=True)
    return robot


def trajectory(tr: Mapping[str, Any], s: str) -> Spiral:
    """The ``[trajectory]`` table: the spiral of eq. (24)."""
    v.choice(tr.get("kind", "spiral"), ("spiral",), source=s, key="trajectory.kind", error=_E)
    return Spiral(
        center_m=tuple(v.vector(tr.get("center", [1.0, 1.0, 0.0]), 3, source=s, key="trajectory.center", error=_E)),
        radius_m=number(tr, "radius", 0.3, s, "trajectory", minimum=0.0),
        omega_rad_s=number(tr, "omega", math.pi, s, "trajectory"),
        z_rate_m_s=number(tr, "z_rate", 0.05, s, "trajectory"),
    )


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
    return Wall(position_m=number(env, "position", 1.0, s, "environment"),
                normal=tuple(direction / np.linalg.norm(direction)),
                stiffness_n_m=number(env, "stiffness", 800.0, s, "environment", minimum=0.0))


def impedance(imp: Mapping[str, Any], s: str) -> ImpedanceModel:
    """The ``[impedance]`` table: M_m, B_m, K_m of eq. (16)."""
    return ImpedanceModel(mass_kg=number(imp, "mass", 1.0, s, "impedance", minimum=0.0, strict=True),
                          damping_n_s_m=number(imp, "damping", 40.0, s, "impedance", minimum=0.0),
                          stiffness_n_m=number(imp, "stiffness", 900.0, s, "impedance", minimum=0.0))


def controller(ctl: Mapping[str, Any], s: str) -> tuple[str, Gains, AdaptationGains, RBFOptions]:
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
                                 dead_zone_m_s=number(ctl, "dead_zone", 0.0, s, "controller", minimum=0.0))
    return kind, gains, adaptation, rbf_options(ctl.get("rbf", {}), s)


def rbf_options(tab: Any, s: str) -> RBFOptions:
    """The ``[controller.rbf]`` table."""
    prefix = "controller.rbf"
    if not isinstance(tab, Mapping):
        raise _E("must be a table", source=s, key=prefix)
    v.check_keys(tab, SCHEMA[prefix], source=s, prefix=f"{prefix}.", error=_E)
    rule = v.choice(tab.get("centres", "line"), ("line", "grid", "path", "given"), source=s,
                    key=f"{prefix}.centres", error=_E)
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
    if rule == "grid" and nodes**6 > MAX_GRID_NODES:  # z = [q; q̇] has 6 inputs on a 3-joint arm
        raise _E(f"a grid of {nodes} per input is {nodes}^6 = {nodes**6:,} nodes on z = [q; q̇]; at most "
                 f"{MAX_GRID_NODES:,} (nodes <= {int(MAX_GRID_NODES ** (1 / 6))})", source=s, key=f"{prefix}.nodes")
    return RBFOptions(
        centres=rule, nodes=nodes, q_box_rad=boxes[0], dq_box_rad_s=boxes[1],
        width_rule=v.choice(tab.get("width_rule", "fixed"), ("fixed", "spacing"), source=s,
                            key=f"{prefix}.width_rule", error=_E),
        width=v.real(tab.get("width", 10.0), source=s, key=f"{prefix}.width", error=_E, minimum=0.0,
                     strict_minimum=True),
        width_factor=v.real(tab.get("width_factor", 1.0), source=s, key=f"{prefix}.width_factor", error=_E,
                            minimum=0.0, strict_minimum=True),
        centres_q=given["centres_q"], centres_z=given["centres_z"],
        initial=v.choice(tab.get("initial", "zero"), ("zero", "fit"), source=s, key=f"{prefix}.initial", error=_E),
        fit_samples=whole(tab.get("fit_samples", 2000), 10, 100_000, s, f"{prefix}.fit_samples"))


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
        integrator=v.choice(sim.get("integrator", "rk4"), INTEGRATORS, source=s, key="simulation.integrator",
                            error=_E),
        substeps=substeps,
        start=v.choice(sim.get("start", "equilibrium"), START_MODES, source=s, key="simulation.start", error=_E),
        seed=seed)


def _is_matrix(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(
        isinstance(row, list) and len(row) == len(value[0]) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in row) for row in value)
