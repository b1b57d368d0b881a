"""The scene of one run on a meshcat ``Visualizer``, shared by the recorded page and the live viewer.

What is drawn (meshcat paths under ``/meshcat/rbfcontrol``):

- the arm, from the geometry of its URDF (``Robot.geometry``), drawn by :mod:`.arm`;
- the wall (eq. 25) as a translucent slab 1 cm thick, its face on the wall surface, sized to the paths;
- the reference x_c (grey), impedance x_d (blue) and actual x (red) paths as lines [m], one point per
  ``PATH_STEP_S`` = 10 ms of simulated time, in the colours of the figures, with a marker at each one's
  current point;
- the contact force F_e as a purple arrow from the tip along F_e, drawn at
  ``FORCE_SCALE_N_PER_M = 250`` N per metre of arrow (the paper's 127 N peak is 0.51 m long); a run
  whose peak force would draw an arrow longer than ``MAX_ARROW_M`` (1 m) gets the next round scale
  (1, 2, 5 × 10^k N/m) that fits (:func:`force_scale_n_per_m`).

The camera looks at the whole scene (paths, arm and arrow tips) from the front right, above; a floor grid
at z = 0 replaces meshcat's. The animation shows the logged rows subsampled to ``FRAME_RATE_HZ = 25``
frames per second of simulated time, i.e. one frame every 40 ms (:func:`frame_rows`).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError, RbfControlError
from .meshcat_parts import geometry as mg

if TYPE_CHECKING:
    from ..control.environment import Wall
    from ..model.robot import Robot
    from ..scenario.simulation import Result

FloatArray = npt.NDArray[np.float64]

FRAME_RATE_HZ = 25.0  #: [1/s] frames of the recorded animation per second of simulated time
PATH_STEP_S = 0.01  #: [s] one point of the path lines per 10 ms of simulated time
FORCE_SCALE_N_PER_M = 250.0  #: [N/m] force per metre of arrow
MAX_ARROW_M = 1.0  #: [m] longest arrow at the default scale before a coarser scale is chosen
ROOT = "rbfcontrol"
_COLOURS = {"ref": 0x7F7F7F, "imp": 0x1F77B4, "act": 0xD62728, "force": 0x9467BD, "wall": 0x6BAED6,
            "floor": 0x9A9EA6}
_ARROW_RADIUS_M, _HEAD_LENGTH_M, _HEAD_RADIUS_M = 0.012, 0.07, 0.03
_MIN_FORCE_N = 1e-3  # [N] below it the arrow is hidden
_WALL_THICKNESS_M, _WALL_MARGIN_M, _WALL_OPACITY = 0.01, 0.15, 0.3
_GRID_STEP_M = 0.25  # [m] spacing of the floor grid
_CAMERA_DIRECTION = np.array([1.0, -1.0, 0.7])  # from the scene centre, world axes: front right, above
_CAMERA_BACKOFF = 0.8  # [-] distance / (radius / sin(fov/2)): the scene's bounding sphere fills the view
_CAMERA_DROP = 0.2  # [-] of the scene's radius: aim below its centre, clear of the page's caption
_CAMERA_MARGIN_M = 0.25  # [m] added to the radius of the joints' and paths' bounding sphere: the links' bodies
_CAMERA_FOV_DEG = 75.0  # meshcat's default camera
#: What a log must hold to be drawn (a run's log always does): times [s] rising by at least MIN_LOG_STEP_S,
#: positions [m] within MAX_SCENE_M of the origin, forces [N] below MAX_FORCE_N, all finite.
MIN_LOG_STEP_S, MAX_SCENE_M, MAX_FORCE_N = 1e-9, 1e3, 1e9


@dataclass(frozen=True)
class ViewedRun:
    """One run as the viewer draws it: arrays of ``log.npz`` (t, x_c, x_d, x, F_e, q) and its arm."""

    robot: Robot
    wall: Wall | None
    log: Mapping[str, FloatArray]
    title: str

    @classmethod
    def of(cls, result: Result) -> ViewedRun:
        return cls(result.robot, result.scenario.wall, result.log,
                   f"{result.scenario.name} · controller {result.controller}")

    @classmethod
    def load(cls, out_dir: str | Path) -> ViewedRun:
        """From a results folder (``log.npz``); the arm and the wall from the run's ``scenario.toml`` (what it
        ran, resolved: it works from any working folder), or, for a folder written before those existed,
        from the scenario the log's meta names."""
        from ..files import read_run_log
        from ..scenario.build import make_robot
        from ..scenario.scenario import Scenario

        log, meta = read_run_log(out_dir)
        missing = [k for k in ("t", "x_c", "x_d", "x", "F_e", "q") if k not in log]
        if missing or not log["t"].size:
            raise InputError(f"log.npz has no {', '.join(missing) or 'rows'} to show", source=str(out_dir))
        resolved = Path(out_dir) / "scenario.toml"
        scenario = Scenario.load(resolved) if resolved.is_file() else None
        for name in () if scenario is not None else (meta.get("scenario_source"), meta.get("scenario")):
            if name and isinstance(name, str):
                with contextlib.suppress(RbfControlError, OSError):
                    scenario = Scenario.load(name)
                    break
        if scenario is None:
            raise InputError(f"cannot find the run's scenario {meta.get('scenario_source')!r} to rebuild its arm",
                             source=str(out_dir))
        robot = make_robot(scenario)
        log = drawable(log, robot.model.nq, str(out_dir))
        return cls(robot, scenario.wall, log,
                   f"{meta.get('scenario', scenario.name)} · controller {meta.get('controller', '?')}")


def drawable(log: Mapping[str, np.ndarray], nq: int, source: str) -> dict[str, FloatArray]:
    """The log with its drawn arrays as float64, or refused if they are not what a run writes: ``t`` (N,)
    rising, ``x_c``, ``x_d``, ``x``, ``F_e`` (N, 3) and ``q`` (N, nq), real, finite, within the bounds above."""
    rows = log["t"].shape[0] if log["t"].ndim == 1 else -1
    out = dict(log)
    for key, columns, bound in (("t", None, None), ("x_c", 3, MAX_SCENE_M), ("x_d", 3, MAX_SCENE_M),
                                ("x", 3, MAX_SCENE_M), ("F_e", 3, MAX_FORCE_N), ("q", nq, None)):
        arr = log[key]
        shape = (rows,) if columns is None else (rows, columns)
        if arr.shape != shape or arr.dtype.kind not in "iuf":
            want = "(N,)" if columns is None else f"(N, {columns})"
            raise InputError(f"log.npz: {key} must be real numbers of shape {want} with N rows as in t, got "
                             f"{arr.dtype} {arr.shape}", source=source)
        out[key] = arr = arr.astype(np.float64)  # before the bounds: 1e9 does not fit in a float16
        if not np.all(np.isfinite(arr)) or (bound is not None and np.any(np.abs(arr) > bound)):
            limit = f" of at most {bound:g} in size" if bound is not None else ""
            raise InputError(f"log.npz: {key} must hold finite numbers{limit}", source=source)
    if rows > 1 and not np.all(np.diff(out["t"]) >= MIN_LOG_STEP_S):
        raise InputError(f"log.npz: t must rise by at least {MIN_LOG_STEP_S:g} s a row", source=source)
    return out


def force_scale_n_per_m(peak_force_n: float) -> float:
    """The arrow scale [N/m]: ``FORCE_SCALE_N_PER_M``, or the smallest 1-2-5 scale drawing the peak
    force [N] at most ``MAX_ARROW_M`` long."""
    if not math.isfinite(peak_force_n) or peak_force_n <= FORCE_SCALE_N_PER_M * MAX_ARROW_M:
        return FORCE_SCALE_N_PER_M
    need = peak_force_n / MAX_ARROW_M
    decade = 10.0 ** math.floor(math.log10(need))
    return next(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade >= need)


def _translation(p: npt.ArrayLike) -> FloatArray:
    out = np.eye(4)
    out[:3, 3] = p
    return out


def _arrow_frame(f_e: FloatArray, fallback_axis: FloatArray) -> FloatArray:
    """Rotation (3×3) taking the arrow's axis (local +y, three.js cylinders) to the direction of F_e."""
    norm = float(np.linalg.norm(f_e))
    axis = f_e / norm if norm > _MIN_FORCE_N else fallback_axis
    helper = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x_axis = np.cross(axis, helper)
    x_axis /= np.linalg.norm(x_axis)
    return np.column_stack((x_axis, axis, np.cross(x_axis, axis)))


class Scene:
    """The scene of one run on a meshcat ``Visualizer`` (or the page's :class:`.meshcat_parts.Recorder`): static
    objects at construction, then poses.

    ``pose`` sends the moving parts at one instant; given an ``AnimationFrameVisualizer`` as ``target``
    it writes them into an animation frame instead (:mod:`.animation` writes all frames at once).
    """

    min_force_n, head_length_m = _MIN_FORCE_N, _HEAD_LENGTH_M  # [N] the arrow's threshold, [m] its head

    def force_frame(self, f_e: FloatArray) -> FloatArray:
        """The arrow's rotation (3×3) for the force ``f_e`` [N], as :meth:`pose` turns it."""
        return _arrow_frame(np.asarray(f_e, dtype=float), self.fallback_axis)

    def __init__(self, vis: Any, robot: Robot, wall: Wall | None, paths: Mapping[str, FloatArray],
                 force_scale: float, seen: FloatArray, meshes: str = "visual") -> None:
        from .arm import ArmGeometry

        self.vis, self.force_scale, self.robot = vis, force_scale, robot
        self.root = vis[ROOT]
        self.fallback_axis = wall.normal_array if wall is not None else np.array([1.0, 0.0, 0.0])
        self.arm = ArmGeometry(vis, f"{ROOT}/arm", robot, _geometry(robot, meshes))
        points = np.vstack([p for p in paths.values() if len(p)] or [np.zeros((1, 3))])
        if wall is not None:
            self._wall(wall, points)
        for key, pts in paths.items():
            self.line(key, pts)
        for key in ("ref", "imp", "act"):
            self.root[f"{key}_point"].set_object(mg.Sphere(0.02), mg.MeshLambertMaterial(color=_COLOURS[key]))
        material = mg.MeshLambertMaterial(color=_COLOURS["force"])
        self.root["force/shaft"].set_object(mg.Cylinder(1.0, _ARROW_RADIUS_M), material)
        self.root["force/head"].set_object(mg.Cylinder(_HEAD_LENGTH_M, radiusTop=0.0, radiusBottom=_HEAD_RADIUS_M),
                                           material)
        self.root["force"].set_property("visible", False)
        vis["/Background"].set_property("top_color", [0.97, 0.97, 0.98])
        vis["/Background"].set_property("bottom_color", [0.72, 0.75, 0.80])
        self._camera(np.vstack((points, seen)))

    def _wall(self, wall: Wall, points: FloatArray) -> None:
        n = wall.normal_array
        rot = _arrow_frame(n, n)[:, [1, 2, 0]]  # a rotation with columns n, u, v (u = +z if n is level)
        local = (points - wall.position_m * n) @ rot  # coordinates along (n, u, v)
        low, high = local[:, 1:].min(axis=0) - _WALL_MARGIN_M, local[:, 1:].max(axis=0) + _WALL_MARGIN_M
        if abs(n[2]) < 1e-9 and points[:, 2].min() >= 0.0:  # an upright wall stands on the floor
            low[0] = max(low[0], 0.0)
        centre = rot @ np.r_[0.5 * _WALL_THICKNESS_M, 0.5 * (low + high)] + wall.position_m * n
        pose = _translation(centre)
        pose[:3, :3] = rot
        self.root["wall"].set_object(mg.Box([_WALL_THICKNESS_M, *(high - low)]),
                                     mg.MeshLambertMaterial(color=_COLOURS["wall"], opacity=_WALL_OPACITY))
        self.root["wall"].set_transform(pose)

    def _camera(self, points: FloatArray) -> None:
        """Aim meshcat's camera at the centre of ``points`` [m] and back off to see them all.

        meshcat 0.3's orbit controls turn about the world origin, so the scene (and meshcat's axes
        with it) is shifted to put its centre there."""
        low, high = points.min(axis=0), points.max(axis=0)
        radius = max(0.5 * float(np.linalg.norm(high - low)), 0.5) + _CAMERA_MARGIN_M
        centre = 0.5 * (low + high) - np.array([0.0, 0.0, _CAMERA_DROP * radius])
        for node in (ROOT, "/Axes"):
            self.vis[node].set_transform(_translation(-centre))
        self._floor(low, high)
        distance = _CAMERA_BACKOFF * radius / math.sin(math.radians(0.5 * _CAMERA_FOV_DEG))
        d = distance * _CAMERA_DIRECTION / np.linalg.norm(_CAMERA_DIRECTION)
        self.vis["/Cameras/default/rotated/<object>"].set_property("position", [d[0], d[2], -d[1]])  # y-up

    def _floor(self, low: FloatArray, high: FloatArray) -> None:
        """A grid at z = 0 under the scene, in place of meshcat's 20 m one (whose lines reach behind the
        camera, which software WebGL then drops)."""
        lo = np.floor(low[:2] / _GRID_STEP_M) * _GRID_STEP_M - _GRID_STEP_M
        hi = np.ceil(high[:2] / _GRID_STEP_M) * _GRID_STEP_M + _GRID_STEP_M
        xs = np.arange(lo[0], hi[0] + 1e-9, _GRID_STEP_M)
        ys = np.arange(lo[1], hi[1] + 1e-9, _GRID_STEP_M)
        segments = [((x, lo[1], 0.0), (x, hi[1], 0.0)) for x in xs] + [((lo[0], y, 0.0), (hi[0], y, 0.0)) for y in ys]
        points = np.asarray(segments, dtype=np.float32).reshape(-1, 3).T
        self.vis["/Grid"].set_property("visible", False)
        self.root["floor"].set_object(mg.LineSegments(mg.PointsGeometry(points),
                                                      mg.LineBasicMaterial(color=_COLOURS["floor"])))

    def line(self, key: str, points: FloatArray) -> None:
        """Draw (or redraw) the path ``key`` ("ref", "imp", "act") through ``points`` (m, 3) [m]."""
        if len(points) > 1:
            self.root[f"{key}_path"].set_object(mg.Line(mg.PointsGeometry(np.asarray(points, np.float32).T),
                                                        mg.LineBasicMaterial(color=_COLOURS[key])))

    def pose(self, q: FloatArray, x: FloatArray, x_d: FloatArray, x_c: FloatArray, f_e: FloatArray,
             target: Any = None) -> None:
        """Place the arm at q [rad], the markers at x, x_d, x_c [m] and the arrow of F_e [N]."""
        vis = self.vis if target is None else target
        root = vis[ROOT]
        self.arm.pose(vis, q)
        for key, p in (("ref", x_c), ("imp", x_d), ("act", x)):
            root[f"{key}_point"].set_transform(_translation(p))
        magnitude = float(np.linalg.norm(f_e))
        length = max(magnitude / self.force_scale, 1e-6)
        pose = _translation(x)
        pose[:3, :3] = self.force_frame(f_e)
        shaft = _translation([0.0, 0.5 * length, 0.0])
        shaft[1, 1] = length
        if target is None:
            root["force"].set_property("visible", magnitude > _MIN_FORCE_N)
            root["force/shaft"].set_transform(shaft)
        else:  # an animation frame: no scale in set_transform, so the scale is a track of its own
            root["force"].set_property("visible", "boolean", magnitude > _MIN_FORCE_N)
            root["force/shaft"].set_property("position", "vector3", [0.0, 0.5 * length, 0.0])
            root["force/shaft"].set_property("scale", "vector3", [1.0, length, 1.0])
        root["force"].set_transform(pose)
        root["force/head"].set_transform(_translation([0.0, length + 0.5 * _HEAD_LENGTH_M, 0.0]))


def _geometry(robot: Robot, meshes: str) -> Any:
    """The arm's geometry to draw: ``visual``, or ``compact``: the URDF's collision meshes where its visuals
    are mesh files (a real arm's visual meshes weigh megabytes in a self-contained page; its collision
    meshes a few hundred kB) and it has collision geometry, else the visuals."""
    visual = robot.geometry("visual")
    if meshes != "compact" or not any(g.meshPath for g in visual.geometryObjects):
        return visual
    collision = robot.geometry("collision")
    return collision if len(collision.geometryObjects) else visual


def frame_rows(t_s: FloatArray) -> tuple[npt.NDArray[np.intp], float]:
    """Indices of the logged rows (times ``t_s`` [s]) shown as frames, and the frame rate [1/s] they give:
    every ``step``-th row, ``step`` the whole number of log steps nearest to 1 / ``FRAME_RATE_HZ``."""
    dt = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 1.0 / FRAME_RATE_HZ
    step = max(1, round(1.0 / (FRAME_RATE_HZ * dt)))
    return np.arange(0, len(t_s), step), 1.0 / (step * dt)


def joint_positions(robot: Robot, q_rad: FloatArray) -> FloatArray:
    """World positions [m] of the base, every joint and the tip over the configurations ``q_rad`` (m, n)."""
    import pinocchio as pin

    model, data, out = robot.model, robot.model.createData(), [np.zeros((1, 3))]
    for q in q_rad:
        pin.forwardKinematics(model, data, robot.config(np.asarray(q, dtype=float)))
        out.append(np.array([m.translation for m in data.oMi[1:]]))
        out.append(pin.updateFramePlacement(model, data, robot.ee_id).translation[None, :].copy())
    return np.vstack(out)


def build_scene(vis: Any, run: ViewedRun, *, animate: bool, meshes: str = "visual",
                speed: float = 1.0) -> tuple[Scene, float]:
    """Draw ``run`` on ``vis`` (static parts, first pose, and the animation if ``animate``, playing at
    ``speed`` × real time).

    Returns the scene and the arrow scale [N/m]."""
    log = run.log
    t = np.asarray(log["t"], dtype=float)
    step = max(1, round(PATH_STEP_S / (float(t[1] - t[0]) if len(t) > 1 else PATH_STEP_S)))
    paths = {"ref": log["x_c"][::step], "imp": log["x_d"][::step], "act": log["x"][::step]}
    scale = force_scale_n_per_m(float(np.linalg.norm(log["F_e"], axis=1).max()))
    rows, fps = frame_rows(t)
    arrow_tips = log["x"][rows] + log["F_e"][rows] / scale
    scene = Scene(vis, run.robot, run.wall, paths, scale,
                  np.vstack((joint_positions(run.robot, log["q"][rows]), arrow_tips)), meshes)
    scene.pose(log["q"][0], log["x"][0], log["x_d"][0], log["x_c"][0], log["F_e"][0])
    if animate:  # every frame's pose at once (what scene.pose writes into each frame: viewer/animation.py)
        from .animation import animation

        vis.set_animation(animation(scene, log, rows, fps * speed), play=True, repetitions=math.inf)
    return scene, scale
