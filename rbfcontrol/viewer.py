"""The meshcat viewer of a run: a recorded, self-contained page and a live viewer on 127.0.0.1.

What is drawn (meshcat paths under ``/meshcat/rbfcontrol``):

- the arm, from the visuals of its URDF (``pin.buildGeomFromUrdfString``) loaded by Pinocchio's
  ``MeshcatVisualizer``;
- the wall (eq. 25) as a translucent slab 1 cm thick, its face on the wall surface, sized to the paths;
- the reference x_c (grey), impedance x_d (blue) and actual x (red) paths as lines, in the colours of
  the figures, with a marker at each one's current point;
- the contact force F_e as a purple arrow from the tip along F_e, drawn at
  ``FORCE_SCALE_N_PER_M = 250`` N per metre of arrow (the paper's 127 N peak is 0.51 m long); a run
  whose peak force would draw an arrow longer than ``MAX_ARROW_M`` (1 m) gets the next round scale
  (1, 2, 5 × 10^k N/m) that fits. The page's caption states the scale used.

Recorded page (:func:`record`, ``viewer.html`` of every ``rbfcontrol simulate``): the run as a meshcat
animation at ``FRAME_RATE_HZ = 25`` frames per second of simulated time, i.e. one frame every 40 ms
(the live viewer's update period too): fluent to the eye and about 1 kB a frame, so the paper's 10 s
run is a page of about 1.3 MB, two thirds of it meshcat's viewer script (0.85 MB). The page is built
without any server: the scene commands are packed as meshcat's server packs them and replayed,
synchronously, by an inline script after meshcat's own viewer script, inlined too. The page loads
nothing else (the only ``http://`` strings in it are the XHTML namespace name that three.js passes
to ``document.createElementNS``, which loads nothing). It plays from ``file://``, looping; drag to
orbit, and the "Open Controls" panel has play, pause and a time scrubber. ``viewer.html?t=2.5`` (or
``#t=2.5``) opens it paused at t = 2.5 s, for links and screenshots, e.g.::

    chromium --headless --no-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \\
        --host-resolver-rules="MAP * ~NOTFOUND" --window-size=1200,800 \\
        --virtual-time-budget=5000 --screenshot=viewer.png \\
        "file://$PWD/results/paper/viewer.html?t=2.0"

Live viewer (:class:`LiveViewer` for ``simulate --live``, :func:`show` and ``rbfcontrol view`` to
replay a run): meshcat's own server (``meshcat-server``, its ``ZMQWebSocketBridge``) would serve its
web page on all interfaces (``0.0.0.0:7000``). Here it is started by this module instead
(``python -m rbfcontrol.viewer serve``), with its ZMQ socket and its web server both bound to
``BIND_HOST = 127.0.0.1`` only, on free ports (or the web port asked for). It is stopped by
``close()``, at interpreter exit, and by itself within half a second when the process that started it
dies. ZMQ requests time out after ``ZMQ_TIMEOUT_MS`` instead of hanging on a dead server.

meshcat is imported by this module only: ``import rbfcontrol`` does not load it.
"""

from __future__ import annotations

import argparse
import atexit
import base64
import contextlib
import html
import json
import math
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Self

import numpy as np
import numpy.typing as npt

from .errors import InputError, RbfControlError

with warnings.catch_warnings():  # meshcat's server module imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat
    import meshcat.geometry as mg
    import umsgpack
    import zmq
    from meshcat.animation import Animation
    from meshcat.visualizer import ViewerWindow

__all__ = ["BIND_HOST", "FORCE_SCALE_N_PER_M", "FRAME_RATE_HZ", "LiveViewer", "Replay", "ViewerError",
           "force_scale_n_per_m", "record", "recorded_page", "show", "view_command"]

if TYPE_CHECKING:
    from .impedance import Wall
    from .robot import Robot
    from .scenario import Scenario
    from .simulation import Result

FloatArray = npt.NDArray[np.float64]

FRAME_RATE_HZ = 25.0  #: [1/s] frames of the recorded animation per second of simulated time
PATH_STEP_S = 0.01  #: [s] one point of the path lines per 10 ms of simulated time
FORCE_SCALE_N_PER_M = 250.0  #: [N/m] force per metre of arrow
MAX_ARROW_M = 1.0  #: [m] longest arrow at the default scale before a coarser scale is chosen
BIND_HOST = "127.0.0.1"  #: the only address the live viewer's servers listen on
SERVER_START_TIMEOUT_S = 30.0  #: [s] for the server process to report its addresses
ZMQ_TIMEOUT_MS = 10_000  #: [ms] for one request to the server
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
_CAMERA_FOV_DEG = 75.0  # meshcat's default camera


class ViewerError(RbfControlError):
    """The viewer's server could not be started or stopped answering."""


# --- what is drawn -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Run:
    """One run as the viewer draws it: arrays of ``log.npz`` (t, x_c, x_d, x, F_e, q) and its arm."""

    robot: Robot
    wall: Wall | None
    log: Mapping[str, FloatArray]
    title: str

    @classmethod
    def of(cls, result: Result) -> _Run:
        return cls(result.robot, result.scenario.wall, result.log,
                   f"{result.scenario.name} · controller {result.controller}")

    @classmethod
    def load(cls, out_dir: str | Path) -> _Run:
        """From a results folder (``log.npz``); the arm and the wall from the run's scenario file."""
        from .outputs import read_log
        from .scenario import Scenario

        log, meta = read_log(out_dir)
        missing = [k for k in ("t", "x_c", "x_d", "x", "F_e", "q") if k not in log]
        if missing or not len(log.get("t", ())):
            raise InputError(f"log.npz has no {', '.join(missing) or 'rows'} to show", source=str(out_dir))
        scenario = None
        for name in (meta.get("scenario_source"), meta.get("scenario")):
            if name:
                with contextlib.suppress(RbfControlError, OSError):
                    scenario = Scenario.load(name)
                    break
        if scenario is None:
            raise InputError(f"cannot find the run's scenario {meta.get('scenario_source')!r} to rebuild its arm",
                             source=str(out_dir))
        return cls(scenario.make_robot(), scenario.wall, log,
                   f"{meta.get('scenario', scenario.name)} · controller {meta.get('controller', '?')}")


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


class _Scene:
    """The scene of one run on a meshcat ``Visualizer``: static objects at construction, then poses.

    ``pose`` sends the moving parts at one instant; given an ``AnimationFrameVisualizer`` as ``target``
    it writes them into an animation frame instead.
    """

    def __init__(self, vis: meshcat.Visualizer, robot: Robot, wall: Wall | None, paths: Mapping[str, FloatArray],
                 force_scale: float, seen: FloatArray) -> None:
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        self.vis, self.force_scale = vis, force_scale
        self.root = vis[ROOT]
        self.fallback_axis = wall.normal_array if wall is not None else np.array([1.0, 0.0, 0.0])
        visual_model = pin.buildGeomFromUrdfString(robot.model, robot.urdf_xml, pin.GeometryType.VISUAL)
        self.arm = MeshcatVisualizer(robot.model, None, visual_model)
        self.arm.initViewer(viewer=vis)
        self.arm.loadViewerModel(rootNodeName=f"{ROOT}/arm")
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
        radius = max(0.5 * float(np.linalg.norm(high - low)), 0.5)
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
        if len(points) > 1:
            self.root[f"{key}_path"].set_object(mg.Line(mg.PointsGeometry(np.asarray(points, np.float32).T),
                                                        mg.LineBasicMaterial(color=_COLOURS[key])))

    def pose(self, q: FloatArray, x: FloatArray, x_d: FloatArray, x_c: FloatArray, f_e: FloatArray,
             target: Any = None) -> None:
        """Place the arm at q [rad], the markers at x, x_d, x_c [m] and the arrow of F_e [N]."""
        vis = self.vis if target is None else target
        root = vis[ROOT]
        self.arm.viewer = vis  # MeshcatVisualizer.display writes through .viewer
        try:
            self.arm.display(np.asarray(q, dtype=float))
        finally:
            self.arm.viewer = self.vis
        for key, p in (("ref", x_c), ("imp", x_d), ("act", x)):
            root[f"{key}_point"].set_transform(_translation(p))
        magnitude = float(np.linalg.norm(f_e))
        length = max(magnitude / self.force_scale, 1e-6)
        pose = _translation(x)
        pose[:3, :3] = _arrow_frame(np.asarray(f_e, dtype=float), self.fallback_axis)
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


def _frames(t_s: FloatArray) -> tuple[npt.NDArray[np.intp], float]:
    """Indices of the logged rows shown as frames, and the frame rate [1/s] they give."""
    dt = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 1.0 / FRAME_RATE_HZ
    step = max(1, round(1.0 / (FRAME_RATE_HZ * dt)))
    return np.arange(0, len(t_s), step), 1.0 / (step * dt)


def _joint_positions(robot: Robot, q_rad: FloatArray) -> FloatArray:
    """World positions [m] of the base, every joint and the tip over the configurations ``q_rad`` (m, n)."""
    import pinocchio as pin

    model, data, out = robot.model, robot.model.createData(), [np.zeros((1, 3))]
    for q in q_rad:
        pin.forwardKinematics(model, data, q)
        out.append(np.array([m.translation for m in data.oMi[1:]]))
        out.append(pin.updateFramePlacement(model, data, robot.ee_id).translation[None, :].copy())
    return np.vstack(out)


def _build(vis: meshcat.Visualizer, run: _Run, *, animate: bool) -> tuple[_Scene, float]:
    """Draw ``run`` on ``vis`` (static parts, first pose, and the animation if ``animate``).

    Returns the scene and the arrow scale [N/m]."""
    log = run.log
    t = np.asarray(log["t"], dtype=float)
    step = max(1, round(PATH_STEP_S / (float(t[1] - t[0]) if len(t) > 1 else PATH_STEP_S)))
    paths = {"ref": log["x_c"][::step], "imp": log["x_d"][::step], "act": log["x"][::step]}
    scale = force_scale_n_per_m(float(np.linalg.norm(log["F_e"], axis=1).max()))
    rows, fps = _frames(t)
    arrow_tips = log["x"][rows] + log["F_e"][rows] / scale
    scene = _Scene(vis, run.robot, run.wall, paths, scale,
                   np.vstack((_joint_positions(run.robot, log["q"][rows]), arrow_tips)))
    scene.pose(log["q"][0], log["x"][0], log["x_d"][0], log["x_c"][0], log["F_e"][0])
    if animate:
        anim = Animation(default_framerate=fps)
        for frame, k in enumerate(rows):
            with anim.at_frame(vis, frame) as target:
                scene.pose(log["q"][k], log["x"][k], log["x_d"][k], log["x_c"][k], log["F_e"][k], target)
        vis.set_animation(anim, play=True, repetitions=math.inf)
    return scene, scale


# --- the recorded page -------------------------------------------------------------------------------
class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow``: keeps the packed commands instead of sending them."""

    web_url = ""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        self.commands.append(umsgpack.packb(command.lower()))


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>rbfcontrol · @TITLE@</title>
<style>
body { margin: 0; font: 13px/1.45 system-ui, sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#rbf-caption { position: absolute; left: 10px; bottom: 10px; padding: 6px 10px; border-radius: 4px;
  background: rgba(255, 255, 255, 0.85); color: #222; pointer-events: none; }
#rbf-caption b { font-weight: 600; }
.sw { display: inline-block; width: 18px; height: 4px; margin: 0 4px 3px 10px; vertical-align: middle; }
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="rbf-caption"><b>@TITLE@</b> &nbsp; t = <span id="rbf-time">0.00</span> s of @DURATION@ s
<span id="rbf-paused"></span><br>
<span class="sw" style="background:#7f7f7f"></span>reference x<sub>c</sub>
<span class="sw" style="background:#1f77b4"></span>impedance x<sub>d</sub>
<span class="sw" style="background:#d62728"></span>actual x
@WALL@<span class="sw" style="background:#9467bd"></span>contact force F<sub>e</sub>:
1 m of arrow = @SCALE@ N (peak @PEAK@ N)<br>
drag to orbit, scroll to zoom; Open Controls &rarr; Animations: play, pause, time;
?t=2.5 in the address opens the page paused at 2.5 s</div>
<script>
@MESHCAT@
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {
  var commands = @COMMANDS@;
  for (var i = 0; i < commands.length; i++) {
    var raw = atob(commands[i]), bytes = new Uint8Array(raw.length);
    for (var j = 0; j < raw.length; j++) bytes[j] = raw.charCodeAt(j);
    viewer.handle_command_bytearray(bytes);
  }
  var query = new URLSearchParams(location.search), hash = new URLSearchParams(location.hash.slice(1));
  var seek = parseFloat(query.has("t") ? query.get("t") : hash.get("t"));
  if (isFinite(seek)) {
    viewer.animator.pause();
    viewer.animator.seek(seek);
    document.getElementById("rbf-paused").textContent = "(paused)";
  }
  var clock = document.getElementById("rbf-time");
  (function tick() {
    var actions = viewer.animator.actions;
    if (actions.length) clock.textContent = actions[0].time.toFixed(2);
    requestAnimationFrame(tick);
  })();
  document.body.dataset.ready = "1";
})();
</script>
</body>
</html>
"""


def recorded_page(result: Result) -> str:
    """The recorded page of ``result`` as HTML text (module docstring)."""
    return _page(_Run.of(result))


def _page(run: _Run) -> str:
    if not len(run.log["t"]):
        raise InputError("the run has no logged step to show")
    window = _RecordingWindow()
    vis = meshcat.Visualizer(window=window)
    _, scale = _build(vis, run, animate=True)
    script = (Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js").read_text(encoding="utf-8")
    if "</script" in script.lower():  # would end the inline script early
        raise ViewerError("meshcat's main.min.js contains '</script': cannot inline it")
    commands = json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands])
    wall = run.wall
    wall_text = "" if wall is None else (
        f'<span class="sw" style="background:#6baed6"></span>wall n&middot;x = {wall.position_m:g} m '
        f"(K<sub>e</sub> = {wall.stiffness_n_m:g} N/m)")
    peak = float(np.linalg.norm(run.log["F_e"], axis=1).max())
    fields = {"@TITLE@": html.escape(run.title), "@DURATION@": f"{float(run.log['t'][-1]):.2f}",
              "@WALL@": wall_text, "@SCALE@": f"{scale:g}", "@PEAK@": f"{peak:.1f}", "@COMMANDS@": commands}
    page = _PAGE
    for key, value in fields.items():
        page = page.replace(key, value)
    return page.replace("@MESHCAT@", script)  # last: the script is not searched for placeholders


def record(result: Result, path: str | Path) -> Path:
    """Write the recorded page of ``result`` to ``path`` (``viewer.html``); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(recorded_page(result), encoding="utf-8")
    return path


# --- the live viewer ---------------------------------------------------------------------------------
class _Server:
    """meshcat's ZMQ/websocket bridge in a child process, listening on ``BIND_HOST`` only."""

    def __init__(self, port: int = 0) -> None:
        self._log = tempfile.TemporaryFile()
        cmd = [sys.executable, "-m", "rbfcontrol.viewer", "serve", "--port", str(port), "--parent", str(os.getpid())]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log)
        atexit.register(self.stop)
        try:
            lines = _read_lines(self.proc, 2, SERVER_START_TIMEOUT_S)
            values = dict(line.split("=", 1) for line in lines if "=" in line)
            self.zmq_url, self.web_url = values["zmq_url"], values["web_url"]
        except (ViewerError, KeyError) as err:
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace").strip().splitlines()[-1:]
            self.stop()
            raise ViewerError(f"the meshcat server did not start ({'; '.join(tail) or err})") from err

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        """Stop the server process (SIGTERM, then SIGKILL after 3 s) and reap it."""
        atexit.unregister(self.stop)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._log.close()


def _read_lines(proc: subprocess.Popen[bytes], count: int, timeout_s: float) -> list[str]:
    """The first ``count`` lines of ``proc``'s standard output, waiting at most ``timeout_s`` [s]."""
    if proc.stdout is None:
        raise ViewerError("no standard output to read")
    fd, buf = proc.stdout.fileno(), b""
    deadline = time.monotonic() + timeout_s
    while buf.count(b"\n") < count:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise ViewerError(f"no answer in {timeout_s:g} s")
        ready, _, _ = select.select([fd], [], [], remaining)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                raise ViewerError(f"it exited with status {proc.wait()}")
            buf += chunk
    return buf.decode().splitlines()[:count]


class _Client(ViewerWindow):
    """meshcat's viewer window talking to our server, with timeouts instead of blocking forever."""

    def __init__(self, zmq_url: str, web_url: str) -> None:  # not super(): it would start its own server
        self.server_proc, self.zmq_url, self.web_url = None, zmq_url, web_url
        self.connect_zmq()

    def connect_zmq(self) -> None:
        self.zmq_socket = self.context.socket(zmq.REQ)
        for option, value in ((zmq.RCVTIMEO, ZMQ_TIMEOUT_MS), (zmq.SNDTIMEO, ZMQ_TIMEOUT_MS), (zmq.LINGER, 0)):
            self.zmq_socket.setsockopt(option, value)
        self.zmq_socket.connect(self.zmq_url)

    def send(self, command: Any) -> None:
        try:
            super().send(command)
        except zmq.ZMQError as err:
            raise ViewerError(f"the meshcat server at {self.zmq_url} does not answer ({err})") from err

    def close(self) -> None:
        self.zmq_socket.close(linger=0)


class _Live:
    """A meshcat server on 127.0.0.1 and a client drawing into it; ``url`` is the page to open."""

    def __init__(self, port: int = 0) -> None:
        self.server = _Server(port)
        try:
            self.client = _Client(self.server.zmq_url, self.server.web_url)
            self.vis = meshcat.Visualizer(window=self.client)
        except BaseException:
            self.server.stop()
            raise

    @property
    def url(self) -> str:
        return str(self.server.web_url)

    def close(self) -> None:
        """Stop the server process; the viewer pages lose their connection."""
        self.client.close()
        self.server.stop()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _repr_html_(self) -> str:  # a notebook shows the live viewer in the cell
        return f'<iframe src="{html.escape(self.url)}" style="width: 100%; height: 500px; border: none"></iframe>'


class LiveViewer(_Live):
    """A run shown as it goes (``simulate --live``): ``update`` is the simulator's observer.

    Args:
        robot: the arm.
        scenario: its wall and reference, drawn at once (the reference over the whole run).
        port: web server port on 127.0.0.1; 0 for a free one.
    """

    def __init__(self, robot: Robot, scenario: Scenario, *, port: int = 0) -> None:
        super().__init__(port)
        try:
            from .impedance import quasi_static_force

            self.trajectory = scenario.trajectory
            times = np.arange(0.0, scenario.duration_s + 1e-9, PATH_STEP_S)
            x_c = np.array([self.trajectory.evaluate(float(t))[0] for t in times])
            peak = float(quasi_static_force(x_c, scenario.impedance, scenario.wall).max()) \
                if scenario.wall is not None else 0.0
            import pinocchio as pin

            self.scene = _Scene(self.vis, robot, scenario.wall, {"ref": x_c}, force_scale_n_per_m(peak),
                                _joint_positions(robot, pin.neutral(robot.model)[None, :]))
        except BaseException:
            self.close()
            raise
        self._x: list[FloatArray] = []
        self._x_d: list[FloatArray] = []
        self._failed = False

    def update(self, t_s: float, q: FloatArray, x: FloatArray, x_d: FloatArray, f_e: FloatArray) -> None:
        """Show the state at t_s [s]: q [rad], x, x_d [m], F_e [N]. A lost server stops the display with
        one warning, never the run."""
        if self._failed:
            return
        try:
            self._x.append(np.array(x, dtype=float))
            self._x_d.append(np.array(x_d, dtype=float))
            self.scene.pose(q, x, x_d, self.trajectory.evaluate(float(t_s))[0], f_e)
            self.scene.line("act", np.array(self._x))
            self.scene.line("imp", np.array(self._x_d))
        except ViewerError as err:
            self._failed = True
            warnings.warn(f"live viewer stopped: {err}", RuntimeWarning, stacklevel=2)


class Replay(_Live):
    """A recorded run in the live viewer: the scene, and the animation looping (:func:`show`), or
    nothing moving until :meth:`play_once` streams the poses."""

    def __init__(self, run: _Run, *, port: int = 0, animate: bool = True) -> None:
        super().__init__(port)
        try:
            self.run = run
            self.scene, _ = _build(self.vis, run, animate=animate)
        except BaseException:
            self.close()
            raise

    def play_once(self, speed: float = 1.0) -> None:
        """Send the poses at FRAME_RATE_HZ, in step with the simulated time / ``speed``."""
        log = self.run.log
        rows, fps = _frames(np.asarray(log["t"]))
        start = time.monotonic()
        for frame, k in enumerate(rows):
            delay = start + frame / (fps * speed) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.scene.pose(log["q"][k], log["x"][k], log["x_d"][k], log["x_c"][k], log["F_e"][k])


def show(result: Result, *, port: int = 0) -> Replay:
    """Open ``result`` in the live viewer (its animation looping); ``.url`` is the page, ``.close()``
    stops the server. In a notebook, the returned object displays as the viewer itself."""
    viewer = Replay(_Run.of(result), port=port)
    print(f"meshcat viewer: {viewer.url}", file=sys.stderr)
    return viewer


def view_command(out_dir: str | Path, *, port: int = 0, once: bool = False) -> int:
    """``rbfcontrol view DIR``: replay a recorded run until Ctrl-C (or once, with ``once``); exit status."""
    if not 0 <= port <= 65535:
        raise InputError(f"port must be in 0..65535, got {port}", key="--port")
    run = _Run.load(out_dir)
    previous = signal.signal(signal.SIGTERM, _terminate)  # SIGTERM also stops the server
    try:
        with Replay(run, port=port, animate=not once) as viewer:
            print(f"meshcat viewer of {out_dir} ({run.title}): {viewer.url}", flush=True)
            if once:
                viewer.play_once()
                return 0
            print("listening on 127.0.0.1 only; Ctrl-C stops it", flush=True)
            try:
                while viewer.server.alive():
                    time.sleep(0.2)
            except KeyboardInterrupt:
                print("stopped", flush=True)
                return 0
            raise ViewerError("the meshcat server exited unexpectedly")
    finally:
        signal.signal(signal.SIGTERM, previous)


def _terminate(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


# --- the server process (python -m rbfcontrol.viewer serve) ------------------------------------------
def _serve(argv: Sequence[str]) -> int:
    """Run meshcat's bridge with both sockets on BIND_HOST; print its URLs; exit with the parent."""
    parser = argparse.ArgumentParser(prog="python -m rbfcontrol.viewer serve")
    parser.add_argument("--port", type=int, default=0, help="web server port (0: a free one)")
    parser.add_argument("--parent", type=int, default=0, help="stop when this process is gone")
    args = parser.parse_args(argv)

    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge
    from zmq.eventloop.zmqstream import ZMQStream

    class LoopbackBridge(ZMQWebSocketBridge):
        def __init__(self, port: int) -> None:  # the parent's __init__ listens on all interfaces
            self.host, self.tree = BIND_HOST, SceneTree()
            self.websocket_pool: set[Any] = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket = self.context.socket(zmq.REP)
            zmq_port = self.zmq_socket.bind_to_random_port(f"tcp://{BIND_HOST}")
            self.zmq_url = f"tcp://{BIND_HOST}:{zmq_port}"
            self.zmq_stream = ZMQStream(self.zmq_socket)
            self.zmq_stream.on_recv(self.handle_zmq)
            sockets = tornado.netutil.bind_sockets(port, address=BIND_HOST)
            tornado.httpserver.HTTPServer(self.app).add_sockets(sockets)
            self.fileserver_port = sockets[0].getsockname()[1]
            self.web_url = f"http://{BIND_HOST}:{self.fileserver_port}/static/"

    try:
        bridge = LoopbackBridge(args.port)
    except OSError as err:
        print(f"cannot listen on {BIND_HOST}:{args.port}: {err.strerror}", file=sys.stderr)
        return 1
    print(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}", flush=True)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # nobody reads our standard output any more
    if args.parent:
        def watch() -> None:
            if os.getppid() != args.parent:
                bridge.ioloop.stop()

        tornado.ioloop.PeriodicCallback(watch, 500).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


def _main(argv: Sequence[str]) -> int:
    if argv[:1] == ["serve"]:
        return _serve(argv[1:])
    print("usage: python -m rbfcontrol.viewer serve [--port N] [--parent PID]", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
