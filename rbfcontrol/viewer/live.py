"""The live viewer on 127.0.0.1: a run shown as it goes (:class:`LiveViewer`, ``simulate --live``) or a
recorded run replayed (:class:`Replay`, :func:`show`, ``rbfcontrol view`` = :func:`view_command`).

Each starts its own meshcat server process (:mod:`rbfcontrol.viewer.server`), listening on 127.0.0.1
only, on a free port or the one asked for, and stops it on ``close()`` (or leaving its ``with`` block).
The replay streams the poses at ``FRAME_RATE_HZ = 25`` frames per second of simulated time (one every
40 ms), the rate of the recorded page; the force arrow is drawn at 250 N per metre, or the next round
scale keeping the peak force within 1 m.
"""

from __future__ import annotations

import html
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Self

import numpy as np
import numpy.typing as npt

from ..errors import InputError, ViewerError
from .scene import PATH_STEP_S, Scene, ViewedRun, build_scene, force_scale_n_per_m, frame_rows, joint_positions
from .server import Client, Server

with warnings.catch_warnings():  # meshcat's server module imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat

if TYPE_CHECKING:
    from ..model.robot import Robot
    from ..scenario.scenario import Scenario
    from ..scenario.simulation import Result

FloatArray = npt.NDArray[np.float64]


class _Live:
    """A meshcat server on 127.0.0.1 and a client drawing into it; ``url`` is the page to open."""

    def __init__(self, port: int = 0) -> None:
        self.server = Server(port)
        try:
            self.client = Client(self.server.zmq_url, self.server.web_url)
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
            from ..control.impedance import quasi_static_force

            self.trajectory = scenario.trajectory
            times = np.arange(0.0, scenario.duration_s + 1e-9, PATH_STEP_S)
            x_c = np.array([self.trajectory.evaluate(float(t))[0] for t in times])
            peak = float(quasi_static_force(x_c, scenario.impedance, scenario.wall).max()) \
                if scenario.wall is not None else 0.0
            self.scene = Scene(self.vis, robot, scenario.wall, {"ref": x_c}, force_scale_n_per_m(peak),
                               joint_positions(robot, np.zeros((1, robot.n))))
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

    def __init__(self, run: ViewedRun, *, port: int = 0, animate: bool = True) -> None:
        super().__init__(port)
        try:
            self.run = run
            self.scene, _ = build_scene(self.vis, run, animate=animate)
        except BaseException:
            self.close()
            raise

    def play_once(self, speed: float = 1.0) -> None:
        """Send the poses at FRAME_RATE_HZ, in step with the simulated time / ``speed``."""
        log = self.run.log
        rows, fps = frame_rows(np.asarray(log["t"]))
        start = time.monotonic()
        for frame, k in enumerate(rows):
            delay = start + frame / (fps * speed) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.scene.pose(log["q"][k], log["x"][k], log["x_d"][k], log["x_c"][k], log["F_e"][k])


def show(result: Result, *, port: int = 0) -> Replay:
    """Open ``result`` in the live viewer (its animation looping); ``.url`` is the page, ``.close()``
    stops the server. In a notebook, the returned object displays as the viewer itself."""
    viewer = Replay(ViewedRun.of(result), port=port)
    print(f"meshcat viewer: {viewer.url}", file=sys.stderr)
    return viewer


def view_command(out_dir: str | Path, *, port: int = 0, once: bool = False) -> int:
    """``rbfcontrol view DIR``: replay a recorded run until Ctrl-C (or once, with ``once``); exit status."""
    if not 0 <= port <= 65535:
        raise InputError(f"port must be in 0..65535, got {port}", key="--port")
    run = ViewedRun.load(out_dir)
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
    """SIGTERM handler of ``view_command``: stop as Ctrl-C does, so the server is stopped too."""
    raise KeyboardInterrupt
