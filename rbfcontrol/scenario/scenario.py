"""A scenario: one validated run description (a scenario file, ``docs/scenario-file.md``, or a built-in one).

``Scenario.load`` takes a built-in name (:func:`rbfcontrol.scenario.extends.scenario_names`) or a TOML
file; :mod:`.schema` checks every table and key; ``extends`` is resolved first (:mod:`.extends`). The
objects a scenario describes are built by :func:`rbfcontrol.scenario.build.build`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .. import files, units
from .. import validate as v
from ..control.controllers import AdaptationGains, Gains
from ..control.environment import Wall
from ..control.impedance import ImpedanceModel
from ..control.laws import PredictionGains
from ..errors import ScenarioError
from ..sim.actuator import Drives
from ..sim.encoder import Encoders
from ..sim.friction import Friction
from ..sim.mujoco_plant import ENGINES
from ..sim.plant import Payload, SensorFaults
from ..sim.plant_arm import ArmChanges
from ..sim.trajectories import Reference
from . import law_table, plant_table, robot_table, schema, trajectory_table
from .extends import resolve_extends, scenario_path
from .user_controller import check_spec

_SPEED_SAMPLE_S = 0.01  # [s] the reference's speed is checked every 10 ms of the run (rbfcontrol.units)
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")  # a scenario's name is a folder name of the results
_TABLES = ("robot", "trajectory", "environment", "impedance", "controller", "simulation", "sensor", "payload",
           "posture", "plant", "encoder")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the arm, the reference (eq. 24), the wall (eq. 25), the impedance model
    (eq. 16), the controller (eqs. 19-23) and the run settings."""

    name: str
    source: str
    robot: Mapping[str, Any]
    trajectory: Reference
    wall: Wall | None
    impedance: ImpedanceModel
    controller: str
    gains: Gains
    adaptation: AdaptationGains
    rbf: schema.RBFOptions
    duration_s: float
    dt_s: float
    integrator: str = "rk4"
    substeps: int | None = None  # None: as many as the wall's stiffness needs (sim.plant.contact_step)
    start: str = "equilibrium"
    seed: int = 0
    sensor: SensorFaults = field(default_factory=SensorFaults)
    payload: Payload | None = None
    posture: robot_table.PostureOptions = field(default_factory=robot_table.PostureOptions)
    law: str = "tracking"
    prediction: PredictionGains = field(default_factory=PredictionGains)
    plant: ArmChanges = field(default_factory=ArmChanges)  #: the plant's arm: the model with these changes
    friction: Friction = field(default_factory=Friction)  #: the plant's joints' friction
    drives: Drives = field(default_factory=Drives)  #: the plant's torque limits, rate limits, delay, reflex
    encoders: Encoders = field(default_factory=Encoders)  #: the joint sensors
    #: the plant's dynamics: Pinocchio's ABA, or MuJoCo's (:mod:`rbfcontrol.sim.mujoco_plant`)
    plant_engine: str = "pinocchio"
    python_class: str | None = None  #: ``controller.class``, "module:Class" of kind "python" (user_controller.py)
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False)

    @classmethod
    def load(cls, name_or_path: str | Path) -> Scenario:
        """A built-in scenario by name or a scenario file path."""
        path = scenario_path(name_or_path)
        data = resolve_extends(files.read_toml(path, ScenarioError), path, seen=(files.resolved(path),))
        return cls.from_dict(data, name=path.stem, source=str(path), base_dir=path.parent)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str = "custom", source: str = "<scenario>",
                  base_dir: Path | None = None) -> Scenario:
        """Validate the parsed tables of a scenario file. ``extends`` is resolved here when present: a
        built-in name, or a file relative to ``base_dir`` (default: the working folder)."""
        s = source
        if "extends" in data:
            data = resolve_extends(data, base_dir=base_dir, source=source)
        v.check_keys(data, schema.TOP_KEYS, source=s, prefix="", error=ScenarioError,
                     required=("robot", "trajectory", "impedance", "controller", "simulation"))
        if "name" in data:
            name = data["name"]
            if not isinstance(name, str) or not _NAME.match(name):
                raise ScenarioError(f"must be a name of letters, digits, '-', '_' or '.' (not first), got {name!r}",
                                    source=s, key="name")
        tables = {key: schema.table(data, key, s) for key in _TABLES}
        for key, tab in tables.items():  # the trajectory's keys are checked against its kind
            if key != "trajectory":
                v.check_keys(tab, schema.SCHEMA[key], source=s, prefix=f"{key}.", error=ScenarioError)
        robot = robot_table.robot_spec(tables["robot"], s, base_dir)
        trajectory = trajectory_table.trajectory(tables["trajectory"], s)
        wall = schema.environment(tables["environment"], s)
        impedance = schema.impedance(tables["impedance"], s)
        kind, gains, adaptation, rbf = schema.controller(tables["controller"], s, base_dir)
        law, prediction = law_table.law(tables["controller"], s)
        python_class = check_spec(tables["controller"]["class"], s) if "class" in tables["controller"] else None
        if kind == "python" and python_class is None:
            raise ScenarioError("kind = 'python' needs the class: class = \"module:Class\"", source=s,
                                key="controller.class")
        sensor = schema.sensor(tables["sensor"], s)
        payload = schema.payload(tables["payload"], s)
        posture = robot_table.posture(tables["posture"], s)
        plant = plant_table.plant(tables["plant"], s)
        friction = plant_table.friction(tables["plant"], s)
        drives = plant_table.drives(tables["plant"], s)
        plant_engine = v.choice(tables["plant"].get("engine", "pinocchio"), ENGINES, source=s, key="plant.engine",
                                error=ScenarioError)
        run = schema.run_settings(tables["simulation"], s)
        encoders = plant_table.encoder(tables["encoder"], s, run.dt_s, run.seed)
        units.check_tables(data, source=s)  # values in a plausible wrong unit: warnings (rbfcontrol.units)
        with np.errstate(all="ignore"):  # a reference that overflows is the planner's to refuse, not a warning's
            _, velocity, _ = trajectory.evaluate_many(np.arange(0.0, run.duration_s, _SPEED_SAMPLE_S))
            speed = float(np.max(np.linalg.norm(velocity, axis=1), initial=0.0))
        if math.isfinite(speed):
            units.reference_speed(speed, getattr(trajectory, "omega_rad_s", None), source=s)
        return cls(name=name, source=s, robot=robot, trajectory=trajectory, wall=wall, impedance=impedance,
                   controller=kind, gains=gains, adaptation=adaptation, rbf=rbf, duration_s=run.duration_s,
                   dt_s=run.dt_s, integrator=run.integrator, substeps=run.substeps, start=run.start, seed=run.seed,
                   sensor=sensor, payload=payload, posture=posture, law=law, prediction=prediction, plant=plant,
                   friction=friction, drives=drives, encoders=encoders, python_class=python_class,
                   plant_engine=plant_engine, raw=data)

    def with_overrides(self, *, controller: str | None = None, duration_s: float | None = None) -> Scenario:
        """A copy with the command-line overrides applied (validated like the file's values)."""
        out = self
        if controller is not None:
            out = replace(out, controller=v.choice(controller, schema.CONTROLLERS, source="--controller", key="",
                                                   error=ScenarioError))
        if duration_s is not None:
            duration = v.real(duration_s, source="--duration", key="", error=ScenarioError, minimum=0.0,
                              strict_minimum=True)
            if self.dt_s > duration:
                raise ScenarioError(f"must be at least the control period {self.dt_s:g} s", source="--duration")
            schema.check_steps(duration, self.dt_s, "--duration", "")
            out = replace(out, duration_s=duration)
        return out
