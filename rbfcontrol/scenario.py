"""Scenario files (TOML, DESIGN.md): schema, validation, built-in scenarios.

Built-ins live in ``rbfcontrol/scenarios/*.toml``; ``Scenario.load`` takes their name or a path. Every
key is documented with its unit below; unknown keys and bad values are :class:`ScenarioError` naming
the key (and the nearest valid name).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from . import validate as v
from .controllers import AdaptationGains, Gains
from .dh import DHTable
from .errors import ScenarioError, UnknownNameError
from .impedance import ImpedanceModel, Wall
from .plant import INTEGRATORS, Payload, SensorFaults
from .presets import preset_names
from .robot import MAX_CONDITION, Robot
from .trajectories import Spiral

_SCENARIO_DIR = Path(__file__).with_name("scenarios")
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
                                  "in a tube around the path (rbfcontrol.fitting)",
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


@dataclass(frozen=True)
class RBFOptions:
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
class Scenario:
    """A validated scenario: the arm, the reference (eq. 24), the wall (eq. 25), the impedance model
    (eq. 16), the controller (eqs. 19-23) and the run settings."""

    name: str
    source: str
    robot: Mapping[str, Any]
    trajectory: Spiral
    wall: Wall | None
    impedance: ImpedanceModel
    controller: str
    gains: Gains
    adaptation: AdaptationGains
    rbf: RBFOptions
    duration_s: float
    dt_s: float
    integrator: str = "rk4"
    substeps: int | None = None  # None: as many as the wall's stiffness needs (plant.contact_step)
    start: str = "equilibrium"
    seed: int = 0
    sensor: SensorFaults = field(default_factory=SensorFaults)
    payload: Payload | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    # loading
    @classmethod
    def load(cls, name_or_path: str | Path) -> Scenario:
        """A built-in scenario by name (see :func:`scenario_names`) or a scenario file path."""
        text = str(name_or_path)
        if text in scenario_names():
            path = _SCENARIO_DIR / f"{text}.toml"
        elif text.endswith(".toml") or Path(text).exists():
            path = Path(text)
        else:
            raise UnknownNameError("scenario", text, scenario_names())
        data = _resolve_extends(v.load_toml(path, ScenarioError), path, seen=(path.resolve(),))
        return cls.from_dict(data, name=path.stem, source=str(path), base_dir=path.parent)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str = "custom", source: str = "<scenario>",
                  base_dir: Path | None = None) -> Scenario:
        s = source
        v.check_keys(data, TOP_KEYS, source=s, prefix="", error=_E,
                     required=("robot", "trajectory", "impedance", "controller", "simulation"))
        tables = {key: _table(data, key, s) for key in ("robot", "trajectory", "environment", "impedance",
                                                         "controller", "simulation", "sensor", "payload")}
        for key, table in tables.items():
            v.check_keys(table, SCHEMA[key], source=s, prefix=f"{key}.", error=_E)
        robot = dict(tables["robot"])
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
                path = Path(robot[k]) if base_dir is None else (base_dir / robot[k]).resolve()
                if not path.is_file():
                    raise _E(f"file not found: {path}", source=s, key=f"robot.{k}")
                robot[k] = str(path)
        if "ik_seed_deg" in robot:
            robot["ik_seed_deg"] = v.vector(robot["ik_seed_deg"], None, source=s, key="robot.ik_seed_deg",
                                            error=_E)
        if "max_condition" in robot:
            robot["max_condition"] = v.real(robot["max_condition"], source=s, key="robot.max_condition",
                                            error=_E, minimum=1.0, strict_minimum=True)

        tr = tables["trajectory"]
        v.choice(tr.get("kind", "spiral"), ("spiral",), source=s, key="trajectory.kind", error=_E)
        trajectory = Spiral(
            center_m=tuple(v.vector(tr.get("center", [1.0, 1.0, 0.0]), 3, source=s, key="trajectory.center",
                                    error=_E)),
            radius_m=_num(tr, "radius", 0.3, s, "trajectory", minimum=0.0),
            omega_rad_s=_num(tr, "omega", math.pi, s, "trajectory"),
            z_rate_m_s=_num(tr, "z_rate", 0.05, s, "trajectory"),
        )

        env = tables["environment"]
        kind = v.choice(env.get("kind", "wall"), ("wall", "none"), source=s, key="environment.kind", error=_E)
        wall = None
        if kind == "wall":
            normal = v.vector(env.get("normal", [1.0, 0.0, 0.0]), 3, source=s, key="environment.normal", error=_E)
            norm = float(np.linalg.norm(normal))
            if norm < 1e-9:
                raise _E("must be a non-zero vector", source=s, key="environment.normal")
            wall = Wall(position_m=_num(env, "position", 1.0, s, "environment"),
                        normal=tuple(normal / norm),
                        stiffness_n_m=_num(env, "stiffness", 800.0, s, "environment", minimum=0.0))

        imp = tables["impedance"]
        impedance = ImpedanceModel(mass_kg=_num(imp, "mass", 1.0, s, "impedance", minimum=0.0, strict=True),
                                   damping_n_s_m=_num(imp, "damping", 40.0, s, "impedance", minimum=0.0),
                                   stiffness_n_m=_num(imp, "stiffness", 900.0, s, "impedance", minimum=0.0))

        ctl = tables["controller"]
        controller = v.choice(ctl.get("kind", "rbf"), CONTROLLERS, source=s, key="controller.kind", error=_E)
        gains = Gains(lambda_1_s=_num(ctl, "lambda", 10.0, s, "controller", minimum=0.0, strict=True),
                      k_n_s_m=_num(ctl, "k", 200.0, s, "controller", minimum=0.0, strict=True),
                      k_s_n=_num(ctl, "k_s", 1.0, s, "controller", minimum=0.0),
                      boundary_layer_m_s=_num(ctl, "boundary_layer", 0.0, s, "controller", minimum=0.0))
        adaptation = AdaptationGains(gamma=_num(ctl, "gamma", 0.4, s, "controller", minimum=0.0),
                                     m=_num(ctl, "m", 0.8, s, "controller", minimum=0.0),
                                     n=_num(ctl, "n", 0.6, s, "controller", minimum=0.0),
                                     sigma_1_s=_num(ctl, "sigma", 0.0, s, "controller", minimum=0.0),
                                     projection=_num(ctl, "projection", 0.0, s, "controller", minimum=0.0),
                                     dead_zone_m_s=_num(ctl, "dead_zone", 0.0, s, "controller", minimum=0.0))
        rbf = _rbf_options(ctl.get("rbf", {}), s)
        sensor = _sensor(tables["sensor"], s)
        payload = _payload(tables["payload"], s)

        sim = tables["simulation"]
        duration = _num(sim, "duration", 10.0, s, "simulation", minimum=0.0, strict=True)
        dt = _num(sim, "dt", 0.001, s, "simulation", minimum=0.0, strict=True)
        if dt > duration:
            raise _E(f"must not exceed simulation.duration ({duration:g} s), got {dt:g} s", source=s,
                     key="simulation.dt")
        _check_steps(duration, dt, s, "simulation.duration")
        substeps = sim.get("substeps", "auto")
        if substeps == "auto":
            substeps = None
        elif isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise _E(f"must be a whole number >= 1 or 'auto', got {substeps!r}", source=s,
                     key="simulation.substeps")
        seed = sim.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise _E(f"must be a whole number >= 0, got {seed!r}", source=s, key="simulation.seed")
        return cls(
            name=name, source=s, robot=robot, trajectory=trajectory, wall=wall, impedance=impedance,
            controller=controller, gains=gains, adaptation=adaptation, rbf=rbf, duration_s=duration, dt_s=dt,
            integrator=v.choice(sim.get("integrator", "rk4"), INTEGRATORS, source=s,
                                key="simulation.integrator", error=_E),
            substeps=substeps,
            start=v.choice(sim.get("start", "equilibrium"), ("equilibrium", "reference"), source=s,
                           key="simulation.start", error=_E),
            seed=seed, sensor=sensor, payload=payload, raw=data)

    def with_overrides(self, *, controller: str | None = None, duration_s: float | None = None) -> Scenario:
        """A copy with the command-line overrides applied (validated like the file's values)."""
        out = self
        if controller is not None:
            out = replace(out, controller=v.choice(controller, CONTROLLERS, source="--controller", key="",
                                                   error=_E))
        if duration_s is not None:
            duration = v.real(duration_s, source="--duration", key="", error=_E, minimum=0.0, strict_minimum=True)
            if self.dt_s > duration:
                raise _E(f"must be at least the control period {self.dt_s:g} s", source="--duration")
            _check_steps(duration, self.dt_s, "--duration", "")
            out = replace(out, duration_s=duration)
        return out

    # the objects it describes
    def make_robot(self) -> Robot:
        """The true plant."""
        spec = self.robot
        kwargs = {"max_condition": float(spec.get("max_condition", MAX_CONDITION))}
        if "preset" in spec:
            return Robot.from_dh(DHTable.from_preset(str(spec["preset"])), **kwargs)
        if "dh" in spec:
            return Robot.from_dh(DHTable.from_toml(str(spec["dh"])), **kwargs)
        return Robot.from_urdf(str(spec["urdf"]), ee_frame=str(spec.get("ee_frame", "ee")), **kwargs)


#: At most this many control periods in one run: the log holds ~600 B a step (3 GB at the bound).
MAX_STEPS = 5_000_000


def _check_steps(duration_s: float, dt_s: float, source: str, key: str) -> None:
    steps = duration_s / dt_s
    if steps > MAX_STEPS:
        raise _E(f"{duration_s:g} s at dt = {dt_s:g} s is {steps:.3g} control periods; at most {MAX_STEPS:,} "
                 f"(e.g. {MAX_STEPS * 0.001:g} s at 1 kHz)", source=source, key=key or None)


def _resolve_extends(data: dict[str, Any], path: Path, *, seen: tuple[Path, ...]) -> dict[str, Any]:
    """``extends = "NAME"`` (a built-in) or ``"file.toml"`` (relative to this file): the base's tables,
    updated key by key with this file's."""
    base_name = data.pop("extends", None)
    if base_name is None:
        return data
    if not isinstance(base_name, str):
        raise _E(f"must be a scenario name or file, got {base_name!r}", source=str(path), key="extends")
    if base_name in scenario_names():
        base_path = _SCENARIO_DIR / f"{base_name}.toml"
    elif base_name.endswith(".toml"):
        base_path = path.parent / base_name
    else:
        raise UnknownNameError("scenario", base_name, scenario_names(), source=f"{path}: extends")
    if base_path.resolve() in seen:
        raise _E(f"extends itself through {base_name!r}", source=str(path), key="extends")
    base = _resolve_extends(v.load_toml(base_path, ScenarioError), base_path, seen=(*seen, base_path.resolve()))
    robot = base.get("robot")
    if isinstance(robot, dict):  # the base's files are relative to the base's folder, not to this file's
        for key in ("dh", "urdf"):
            if isinstance(robot.get(key), str):
                robot[key] = str((base_path.parent / robot[key]).resolve())
    return _merge(base, data)


def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, Mapping) and isinstance(out.get(key), dict) \
            else value
    return out


def _sensor(table: Mapping[str, Any], source: str) -> SensorFaults:
    dropout = None
    if "dropout" in table:
        window = v.vector(table["dropout"], 2, source=source, key="sensor.dropout", error=_E, minimum=0.0)
        if not window[0] < window[1]:
            raise _E(f"start must be before end, got {window.tolist()} s", source=source, key="sensor.dropout")
        dropout = (float(window[0]), float(window[1]))
    return SensorFaults(noise_std_n=_num(table, "noise_std", 0.0, source, "sensor", minimum=0.0), dropout_s=dropout,
                        dropout_mode=v.choice(table.get("dropout_mode", "zero"), ("zero", "hold"), source=source,
                                              key="sensor.dropout_mode", error=_E))


def _payload(table: Mapping[str, Any], source: str) -> Payload | None:
    if not table:
        return None
    offset = v.vector(table.get("offset", [0.0, 0.0, 0.0]), 3, source=source, key="payload.offset", error=_E)
    return Payload(mass_kg=_num(table, "mass", 0.0, source, "payload", minimum=0.0),
                   time_s=_num(table, "time", 0.0, source, "payload", minimum=0.0),
                   offset_m=(float(offset[0]), float(offset[1]), float(offset[2])))


def scenario_names() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in _SCENARIO_DIR.glob("*.toml"))


def scenario_summary(name: str) -> str:
    """The first line of a built-in scenario's header comment."""
    for line in (_SCENARIO_DIR / f"{name}.toml").read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""


def _table(data: Mapping[str, Any], key: str, source: str) -> Mapping[str, Any]:
    table = data.get(key, {})
    if not isinstance(table, Mapping):
        raise _E("must be a table", source=source, key=key)
    return table


def _num(table: Mapping[str, Any], key: str, default: float, source: str, section: str, *,
         minimum: float | None = None, strict: bool = False) -> float:
    unit = SCHEMA.get(section, {}).get(key, "").split("]")[0].lstrip("[") if "[" in SCHEMA.get(section, {}).get(
        key, "") else ""
    return v.real(table.get(key, default), source=source, key=f"{section}.{key}", error=_E, minimum=minimum,
                  strict_minimum=strict, unit=unit)


def _rbf_options(table: Any, source: str) -> RBFOptions:
    s, prefix = source, "controller.rbf"
    if not isinstance(table, Mapping):
        raise _E("must be a table", source=s, key=prefix)
    v.check_keys(table, SCHEMA[prefix], source=s, prefix=f"{prefix}.", error=_E)
    rule = v.choice(table.get("centres", "line"), ("line", "grid", "path", "given"), source=s,
                    key=f"{prefix}.centres", error=_E)
    nodes = _whole(table.get("nodes", 7), 1, 2000, s, f"{prefix}.nodes")
    boxes = []
    for key, default in (("q_box", (-1.5, 1.5)), ("dq_box", (-1.5, 1.5))):
        box = v.vector(table.get(key, default), 2, source=s, key=f"{prefix}.{key}", error=_E)
        if not box[0] < box[1]:
            raise _E(f"low must be below high, got {box.tolist()}", source=s, key=f"{prefix}.{key}")
        boxes.append((float(box[0]), float(box[1])))
    given: dict[str, np.ndarray | None] = {"centres_q": None, "centres_z": None}
    for key in given:
        if key in table:
            arr = np.asarray(table[key], dtype=float) if _is_matrix(table[key]) else None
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
        width_rule=v.choice(table.get("width_rule", "fixed"), ("fixed", "spacing"), source=s,
                            key=f"{prefix}.width_rule", error=_E),
        width=v.real(table.get("width", 10.0), source=s, key=f"{prefix}.width", error=_E, minimum=0.0,
                     strict_minimum=True),
        width_factor=v.real(table.get("width_factor", 1.0), source=s, key=f"{prefix}.width_factor", error=_E,
                            minimum=0.0, strict_minimum=True),
        centres_q=given["centres_q"], centres_z=given["centres_z"],
        initial=v.choice(table.get("initial", "zero"), ("zero", "fit"), source=s, key=f"{prefix}.initial",
                         error=_E),
        fit_samples=_whole(table.get("fit_samples", 2000), 10, 100_000, s, f"{prefix}.fit_samples"))


def _whole(value: Any, low: int, high: int, source: str, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _E(f"must be a whole number from {low} to {high}, got {value!r}", source=source, key=key)
    return value


def _is_matrix(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(
        isinstance(row, list) and len(row) == len(value[0]) and all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in row) for row in value)
