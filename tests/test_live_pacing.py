"""Live viewing plays at real time (or ``--speed``), the server stays up until Ctrl-C, and the live page
carries the recorded page's caption (issue 15, item 4). The pacing is checked on an injected clock
(:class:`rbfcontrol.viewer.pacing.Pacer`), never on wall time."""

from __future__ import annotations

import re
import select
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from signals import default_sigint

from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.viewer.caption import caption_html
from rbfcontrol.viewer.live_page import CAPTION_PATH, CLOCK_PATH
from rbfcontrol.viewer.pacing import Pacer

TIME_TOL_S = 1e-9  # [s] the fake clock is advanced by exactly what the pacer asks for
PROCESS_TIMEOUT_S = 60.0  # a process that hangs fails the test instead of blocking the suite
OBSERVER_PERIOD_S = 0.04  # the loop's default observer period


class FakeClock:
    """A clock that moves only when slept on (or when a test moves it: a slow computation)."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        assert seconds > 0.0
        self.sleeps.append(seconds)
        self.now += seconds


@pytest.mark.parametrize("speed", [1.0, 2.0, 0.5])
def test_frames_are_shown_at_their_simulated_time_over_the_speed(speed: float) -> None:
    clock = FakeClock()
    pacer = Pacer(speed, clock=clock, sleep=clock.sleep)
    start = clock.now
    for t_s in np.arange(0.0, 2.0, OBSERVER_PERIOD_S):
        pacer.wait(float(t_s))
        assert clock.now - start == pytest.approx(t_s / speed, abs=TIME_TOL_S)


def test_a_stream_that_falls_behind_is_shown_at_once_and_never_faster_than_paced() -> None:
    clock = FakeClock()
    pacer = Pacer(1.0, clock=clock, sleep=clock.sleep)
    pacer.wait(0.0)
    clock.now += 0.5  # the simulation took 0.5 s for the next 40 ms
    assert pacer.wait(0.04) == 0.0 and clock.sleeps == []
    assert pacer.wait(0.6) == pytest.approx(0.1, abs=TIME_TOL_S)  # due 0.6 s after the start


def test_a_speed_that_is_not_a_positive_number_is_refused() -> None:
    for speed in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="speed must be a finite number > 0"):
            Pacer(speed)


def test_a_live_run_is_paced_at_real_time_through_the_simulation_loop() -> None:
    """simulate's observer, the live viewer's update, waits each frame until t / speed on the clock."""
    from rbfcontrol.viewer import LiveViewer

    scenario = Scenario.load("paper").with_overrides(duration_s=0.3)
    clock = FakeClock()
    start = clock.now
    shown: list[tuple[float, float]] = []
    with LiveViewer(make_robot(scenario), scenario, pacer=Pacer(1.5, clock=clock, sleep=clock.sleep)) as viewer:
        def observe(t_s: float, *state: np.ndarray) -> None:
            viewer.update(t_s, *state)
            shown.append((t_s, clock.now - start))

        simulate(scenario, observer=observe)
    assert len(shown) >= 7
    for t_s, at_s in shown:
        assert at_s == pytest.approx(t_s / 1.5, abs=TIME_TOL_S)


def test_the_live_page_carries_the_recorded_pages_caption_and_the_time() -> None:
    from test_viewer import _Subscriber

    from rbfcontrol.viewer import LiveViewer

    scenario = Scenario.load("paper")
    clock = FakeClock()
    with LiveViewer(make_robot(scenario), scenario, pacer=Pacer(1.0, clock=clock, sleep=clock.sleep)) as viewer:
        viewer.update(1.24, np.zeros(3), np.array([1.0, 1.0, 0.0]), np.array([1.0, 1.0, 0.0]), np.zeros(3))
        with urllib.request.urlopen(viewer.url, timeout=10) as reply:  # loopback: our live page
            page = reply.read().decode()
        assert CAPTION_PATH in page and CLOCK_PATH in page and 'id="rbf-caption"' in page
        subscriber = _Subscriber(viewer.server.web_url)  # a page opened now gets the caption and the time
        try:
            received = subscriber.read_until(CLOCK_PATH)
        finally:
            subscriber.close()
    caption = next(m for m in received if m.get("path") == CAPTION_PATH)["value"]
    recorded = caption_html("paper · controller rbf", 10.0, scenario.wall, 250.0, "X")
    legend = recorded.split("<br>")[1]  # the legend line: paths, wall and the arrow's scale
    assert legend.split("(X)")[0] in caption and "t = <span id=\"rbf-time\">" in caption
    assert "quasi-static peak 127.1 N" in caption
    assert next(m for m in received if m.get("path") == CLOCK_PATH)["matrix"][12] == pytest.approx(1.24, rel=1e-6)


def _read_until(proc: subprocess.Popen[str], pattern: str) -> str:
    assert proc.stderr is not None
    deadline, seen = time.monotonic() + PROCESS_TIMEOUT_S, ""
    while re.search(pattern, seen) is None:
        ready, _, _ = select.select([proc.stderr], [], [], max(deadline - time.monotonic(), 0.0))
        line = proc.stderr.readline() if ready else ""
        if not line:
            proc.kill()
            pytest.fail(f"no {pattern!r} in {PROCESS_TIMEOUT_S:g} s: {seen!r}")
        seen += line
    return seen


def test_the_live_viewer_stays_up_after_the_run_until_ctrl_c(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "rbfcontrol.app.cli", "simulate", "--live", "--duration", "0.2",
                             "--speed", "4", "--no-figures", "--no-viewer", "--quiet", "--out", str(tmp_path / "run")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True,
                            preexec_fn=default_sigint)
    try:
        seen = _read_until(proc, r"stays up at (http://127\.0\.0\.1:\d+/rbfcontrol/)")
        url = re.search(r"stays up at (http://127\.0\.0\.1:\d+/rbfcontrol/)", seen).group(1)  # type: ignore[union-attr]
        assert (tmp_path / "run" / "log.npz").is_file()  # the run is over and written
        assert proc.poll() is None
        with urllib.request.urlopen(url, timeout=10) as reply:
            assert b"rbf-caption" in reply.read()
        proc.send_signal(signal.SIGINT)
        status = proc.wait(timeout=PROCESS_TIMEOUT_S)
        assert status == 0, f"exited {status}; stderr: {proc.communicate()[1][-2000:]}"
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


def test_live_once_closes_the_viewer_with_the_run(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "simulate", "--live", "--once", "--speed", "4",
                           "--duration", "0.2", "--no-figures", "--no-viewer", "--quiet",
                           "--out", str(tmp_path / "run")],
                          capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S, stdin=subprocess.DEVNULL,
                          check=False)
    assert proc.returncode == 0, proc.stderr
    assert "stays up" not in proc.stderr and "at 4× real time" in proc.stderr


@pytest.fixture(scope="module")
def browser() -> str:
    """Chromium, or a skip saying why (a failure under CI=true): test_viewer's rule."""
    from test_viewer import find_chromium

    return find_chromium()


#: Chromium dumps the DOM when its virtual time budget is spent, which it spends at once while nothing loads: on a
#: busy machine the websocket's first messages may come after the dump. A page that never shows the caption fails
#: every attempt.
DUMP_ATTEMPTS = 3


def test_the_live_page_shows_the_caption_and_the_time_in_chromium(browser: str, tmp_path: Path) -> None:
    """The page's script takes the caption and the clock out of meshcat's stream and shows them."""
    from test_viewer import VIRTUAL_TIME_MS, _chromium, _console

    from rbfcontrol.viewer import LiveViewer

    scenario = Scenario.load("paper")
    clock = FakeClock()
    with LiveViewer(make_robot(scenario), scenario, pacer=Pacer(1.0, clock=clock, sleep=clock.sleep)) as viewer:
        viewer.update(1.24, np.zeros(3), np.array([1.0, 1.0, 0.0]), np.array([1.0, 1.0, 0.0]), np.zeros(3))
        for _ in range(DUMP_ATTEMPTS):
            proc = _chromium(browser, ["--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",  # the server only
                                       f"--virtual-time-budget={VIRTUAL_TIME_MS}", "--dump-dom", viewer.url], tmp_path)
            if "paper · controller rbf" in proc.stdout:
                break
    dom = proc.stdout
    assert 'data-ready="1"' in dom, f"the live page's script did not finish:\n{_console(proc.stderr)}"
    assert "paper · controller rbf" in dom and "contact force F<sub>e</sub>" in dom, _console(proc.stderr)
    assert re.search(r'<span id="rbf-time">1\.24</span>', dom), f"no time in the caption:\n{_console(proc.stderr)}"


def test_view_once_plays_the_recorded_frames_at_their_time_over_the_speed() -> None:
    from rbfcontrol.viewer import Replay
    from rbfcontrol.viewer.scene import ViewedRun, frame_rows

    result = simulate(Scenario.load("paper").with_overrides(duration_s=0.3), "pd")
    clock = FakeClock()
    start = clock.now
    shown: list[float] = []
    with Replay(ViewedRun.of(result), animate=False) as viewer:
        send = viewer.scene.pose
        viewer.scene.pose = lambda *args, **kw: (shown.append(clock.now - start), send(*args, **kw))  # type: ignore
        viewer.play_once(pacer=Pacer(3.0, clock=clock, sleep=clock.sleep))
    rows, fps = frame_rows(result.log["t"])
    assert len(shown) == len(rows)
    np.testing.assert_allclose(shown, np.arange(len(rows)) / fps / 3.0, atol=TIME_TOL_S)
