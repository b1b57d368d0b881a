"""``rbfcontrol fit-task SCENARIO --out FILE.toml``: a task that fits the arm (issue 34, item 2).

The scenario's reference keeps its shape (a spiral or a multisine: the same ω, the same phases) and is scaled
about its centre by one factor and moved into the arm's workspace; the wall moves with it, its offset from the
centre scaled by the same factor, so that the share of the run in contact is the source's exactly (the
reference's depth past the wall scales too: at scale 1 it is the source's). A fit is a task whose planned path
keeps ``JOINT_MARGIN_DEG`` inside every joint limit and cond(J) ≤ max_condition / 10
(:mod:`rbfcontrol.sim.start_search`), from a start the fit writes as ``robot.ik_seed_deg``. Centres are tried
first the source's own (a task that fits already is kept as it is), then on a fixed pattern about the arm's
shoulder, sized by its reach; scales from 1 down: the first fit is kept.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .. import files
from ..control.environment import Wall
from ..errors import ScenarioError, UnreachableTrajectoryError
from ..model.robot import Robot
from ..sim.planning import plan, task_path
from ..sim.start_search import CONDITION_SHARE, SCREEN_EVERY, path_shortfall, posture_of, screen, start_candidates
from ..sim.trajectories import MultiSine, Spiral
from .build import make_robot
from .dump import dumps
from .extends import absolute_files, resolve_extends, scenario_path
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]
SCALES = (1.0, 0.8, 0.65, 0.5, 0.4, 0.3, 0.2)  # [-] tried largest first: the source's size if it fits
RADIAL = (0.5, 0.4, 0.6, 0.3)  # [-] the centre's horizontal distance from the shoulder, in reaches
HEIGHT = (0.1, 0.3, -0.1, 0.5)  # [-] the centre's height above the shoulder, in reaches
AZIMUTH_DEG = (0.0, 45.0, -45.0, 90.0, -90.0)  # [deg] the centre's direction about the base's z axis
REACH_SAMPLES = 400  # random configurations that measure the reach
INSIDE_REACH = (0.15, 0.92)  # [-] every path point within these shares of the reach from the shoulder
STARTS_SCREENED = 6  # the best-conditioned starts screened per candidate task
SEED_DECIMALS = 6  # [deg] the written start's rounding
#: tool-frame names, most telling first: the tip frame is the last frame of the chain's last joint with the first
#: of these in its name, else the last frame of that joint


@dataclass(frozen=True)
class Fit:
    """The proposed task: the scenario's tables (``data``) and what was chosen."""

    data: dict[str, Any]
    frame: str
    frame_chosen: bool  # the frame was chosen here (the source named none)
    center_m: FloatArray
    scale: float
    wall_position_m: float | None
    contact_share: float  # [-] of the planned run's samples inside the wall
    depth_m: float  # [m] the reference's largest depth past the wall
    q0_deg: FloatArray
    tried: int  # candidate tasks screened

    def summary(self) -> list[str]:
        lines = [f"ee_frame: {self.frame!r}" + (" (chosen: the tip of the chain of revolute joints from the base)"
                                               if self.frame_chosen else " (the scenario's)"),
                 f"centre: {np.round(self.center_m, 4).tolist()} m, scale {self.scale:g} of the source's size "
                 f"({self.tried} candidate task(s) screened)"]
        if self.wall_position_m is not None:
            lines.append(f"wall position: {self.wall_position_m:.4f} m along its normal; in contact "
                         f"{100 * self.contact_share:.1f} % of the run, reference up to {1000 * self.depth_m:.1f} mm "
                         f"past the wall")
        lines.append(f"start (robot.ik_seed_deg): {np.round(self.q0_deg, 2).tolist()} deg")
        return lines


def _source(name_or_path: str) -> tuple[dict[str, Any], Path]:
    path = scenario_path(name_or_path)
    if not path.is_file():
        raise ScenarioError("no such scenario file", source=str(path))
    return resolve_extends(files.read_toml(path, ScenarioError), path, seen=(files.resolved(path),)), path


def _reach(robot: Robot) -> tuple[FloatArray, float]:
    """The shoulder (the origin of the second joint at the neutral posture) [m] and the reach [m]: the largest
    distance of the tip from it over random configurations within the limits."""
    data = pin.Data(robot.model)
    pin.forwardKinematics(robot.model, data, robot.config(np.zeros(robot.n)))
    shoulder = np.array(data.oMi[min(2, robot.model.njoints - 1)].translation)
    low = np.where(np.isfinite(robot.q_lower_rad), robot.q_lower_rad, -np.pi)
    high = np.where(np.isfinite(robot.q_upper_rad), robot.q_upper_rad, np.pi)
    rng = np.random.default_rng(0)
    tips = np.array([robot.position_unchecked(rng.uniform(low, high)) for _ in range(REACH_SAMPLES)])
    return shoulder, float(np.max(np.linalg.norm(tips - shoulder, axis=1)))


def _moved(scenario: Scenario, center: FloatArray, scale: float) -> tuple[Spiral | MultiSine, Wall | None]:
    """The reference scaled by ``scale`` about its centre and moved to ``center`` [m]; the wall moved with it."""
    ref, wall = scenario.trajectory, scenario.wall
    assert isinstance(ref, Spiral | MultiSine)  # fit_task refuses the others
    old = np.asarray(ref.center_m, dtype=float)
    fields: dict[str, Any] = {"center_m": tuple(float(c) for c in center)}
    if isinstance(ref, Spiral):
        fields |= {"radius_m": scale * ref.radius_m, "z_rate_m_s": scale * ref.z_rate_m_s,
                   "z_amplitude_m": scale * ref.z_amplitude_m}
    else:
        fields["amplitudes_m"] = tuple(tuple(scale * a for a in row) for row in ref.amplitudes_m)
    moved_wall = None
    if wall is not None:
        normal = np.asarray(wall.normal, dtype=float)
        offset = wall.position_m - float(normal @ old)
        moved_wall = dataclasses.replace(wall, position_m=float(normal @ center) + scale * offset)
    return dataclasses.replace(ref, **fields), moved_wall


def _centres(shoulder: FloatArray, reach: float) -> list[FloatArray]:
    return [shoulder + reach * np.array([a * np.cos(np.radians(phi)), a * np.sin(np.radians(phi)), b])
            for a in RADIAL for b in HEIGHT for phi in AZIMUTH_DEG]


def _try(robot: Robot, scenario: Scenario, ref: Any, wall: Any, shoulder: FloatArray, reach: float
         ) -> FloatArray | None:
    """A start [rad] from which the moved task's path keeps the margins, or None."""
    path = task_path(ref, wall, scenario.impedance, scenario.duration_s)
    distance = np.linalg.norm(path.x_m - shoulder, axis=1)
    if distance.min() < INSIDE_REACH[0] * reach or distance.max() > INSIDE_REACH[1] * reach:
        return None
    bound = CONDITION_SHARE * robot.max_condition
    try:
        starts = start_candidates(robot, path.x_m[0])[:STARTS_SCREENED]
    except UnreachableTrajectoryError:
        return None
    rest_given = scenario.posture.rest_rad
    for q0 in starts:
        if not screen(robot, path.times_s[::SCREEN_EVERY], path.x_m[::SCREEN_EVERY], q0,
                      *posture_of(robot, q0, rest_given), stop_bound=bound).ok(bound):
            continue
        try:
            planned = plan(robot, ref, wall, scenario.impedance, scenario.duration_s, start=scenario.start,
                           ik_seed_rad=q0, rest_rad=rest_given)
        except UnreachableTrajectoryError:
            continue
        if path_shortfall(robot, planned.path.times_s, planned.q_path_rad).ok(bound):
            return planned.q0_rad
    return None


def fit_task(name_or_path: str) -> Fit:
    """The task of the scenario ``name_or_path`` fitted to its arm (module docstring).

    Raises:
        ScenarioError: the source has no spiral or multisine, or no candidate task fits.
        UnknownNameError, URDFError: the source's arm (unknown robot, frame or joint).
    """
    data, path = _source(name_or_path)
    robot_table = dict(data.get("robot", {}))
    chosen = "ee_frame" not in robot_table and any(k in robot_table for k in ("example_robot_data", "urdf"))
    robot_table.pop("ik_seed_deg", None)  # the fit chooses the start
    data = copy.deepcopy(data) | {"robot": robot_table}
    absolute_files(data, path.parent)  # the written file may live elsewhere: the source's files by absolute paths
    scenario = Scenario.from_dict(data, name=path.stem, source=str(path), base_dir=path.parent)
    if not isinstance(scenario.trajectory, Spiral | MultiSine):
        raise ScenarioError("fit-task fits a spiral or a multisine reference", source=str(path), key="trajectory.kind")
    robot = make_robot(scenario)
    shoulder, reach = _reach(robot)
    tried = 0
    for scale in SCALES:
        for center in [np.asarray(scenario.trajectory.center_m, dtype=float), *_centres(shoulder, reach)]:
            ref, wall = _moved(scenario, center, scale)
            tried += 1
            q0 = _try(robot, scenario, ref, wall, shoulder, reach)
            if q0 is not None:
                return _fit(data, scenario, robot.ee_frame, chosen, ref, wall, scale, q0, tried)
    raise ScenarioError(f"no task fits {robot.name!r} ({tried} centres and scales down to {SCALES[-1]:g} tried, "
                        f"reach {reach:.3f} m): the path leaves the 5° joint margin, cond(J) ≤ "
                        f"{CONDITION_SHARE * robot.max_condition:g} or the reach everywhere", source=str(path))


def _fit(data: dict[str, Any], scenario: Scenario, frame: str, chosen: bool, ref: Any, wall: Any, scale: float,
         q0: FloatArray, tried: int) -> Fit:
    out = copy.deepcopy(data)
    q0_deg = np.round(np.degrees(np.asarray(q0, dtype=np.float64)), SEED_DECIMALS).astype(np.float64)
    out["robot"]["ik_seed_deg"] = [float(a) for a in q0_deg]
    trajectory = out.setdefault("trajectory", {})
    trajectory["center"] = [round(float(c), 6) for c in ref.center_m]
    if isinstance(ref, Spiral):
        for key, value in (("radius", ref.radius_m), ("z_rate", ref.z_rate_m_s), ("z_amplitude", ref.z_amplitude_m)):
            if key in trajectory or key != "z_amplitude":
                trajectory[key] = float(value)
    else:
        trajectory["amplitudes"] = [list(row) for row in ref.amplitudes_m]
    share = depth = 0.0
    if wall is not None:
        out.setdefault("environment", {})["position"] = round(float(wall.position_m), 6)  # (a wall by default)
        times = np.arange(0.0, scenario.duration_s + 1e-12, 0.01)
        past = np.asarray(wall.normal) @ ref.evaluate_many(times)[0].T - round(float(wall.position_m), 6)
        share, depth = float(np.mean(past > 0.0)), float(max(past.max(), 0.0))
    return Fit(out, frame, chosen, np.asarray(ref.center_m, dtype=float), scale,
               None if wall is None else float(out["environment"]["position"]), share, depth, q0_deg, tried)


def write_fit(fit: Fit, source: str, out: Path) -> None:
    """The fitted scenario as a TOML file, with a header saying where it came from."""
    header = [f"# fitted by `rbfcontrol fit-task {source}`: the source's task, moved and scaled to fit the arm"]
    header += [f"#  {line}" for line in fit.summary()]
    text = "\n".join(header) + "\n\n" + dumps(fit.data)
    try:
        out.write_text(text)
    except OSError as err:
        raise ScenarioError(f"cannot write ({err.strerror})", source=str(out)) from err
