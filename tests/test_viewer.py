"""The meshcat viewer: the recorded page in headless Chromium (drawn, moving, offline, small) and the
live viewer's servers (127.0.0.1 only, none left behind).

The browser tests need Debian's Chromium, which the README's test command installs
(``tests/setup_chromium.sh``); the tests never install anything. Without it they skip, saying why, except
under ``CI=true`` (``.ci/run``), where a missing browser fails them. Every Chromium run has a timeout and
resolves no host name (``--host-resolver-rules``), so nothing leaves the machine.
"""

from __future__ import annotations

import contextlib
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
import warnings
from collections.abc import Iterator
from html.parser import HTMLParser
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from signals import default_sigint

from rbfcontrol.app.cli import main
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

if TYPE_CHECKING:  # the viewer imports meshcat: each test imports it where it needs it
    from rbfcontrol.model.robot import Robot
    from rbfcontrol.viewer import LiveViewer
    from rbfcontrol.viewer.server import Client

CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--no-first-run", "--disable-component-update",
                  "--disable-sync", "--host-resolver-rules=MAP * ~NOTFOUND", "--hide-scrollbars", "--mute-audio",
                  "--enable-logging=stderr")
CHROMIUM_TIMEOUT_S = 90.0  # one page load; a WebGL hang fails here instead of blocking the suite
VIRTUAL_TIME_MS = 5000  # [ms] of page time Chromium lets pass before the screenshot or DOM dump
WINDOW = (900, 600)  # [px]
PROCESS_TIMEOUT_S = 30.0  # for `rbfcontrol view` to print its address, or to exit
MAX_PAGE_MB = 20.0
#: The only URL strings of the page: the XHTML namespace name that three.js (inside meshcat's
#: main.min.js) passes to document.createElementNS("http://www.w3.org/1999/xhtml", "canvas" | "img").
#: A namespace name is an identifier, never fetched.
NAMESPACE_URLS = {"http://www.w3.org/1999/xhtml"}
ARM_PIXELS_MIN = 200  # orange joint pixels at WINDOW size (about 1700 when drawn)
MOVED_PIXELS_MIN = 2000  # pixels that change between two instants half a spiral turn apart


# --- fixtures ----------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Result, Path]:
    """The paper's full 10 s run, written as `simulate` writes it (without figures)."""
    from rbfcontrol.app.run import write_outputs

    scenario = Scenario.load("paper")
    assert scenario.duration_s == pytest.approx(10.0)
    result = simulate(scenario)
    out = tmp_path_factory.mktemp("paper")
    write_outputs(result, out, figures=False)
    return result, out


@pytest.fixture(scope="module")
def short_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 1 s run's folder (log.npz, metrics.json), for `rbfcontrol view --once`."""
    from rbfcontrol.app.run import write_outputs

    result = simulate(Scenario.load("paper").with_overrides(duration_s=1.0))
    out = tmp_path_factory.mktemp("short")
    write_outputs(result, out, figures=False, viewer=False)
    return out


def find_chromium() -> str:
    """Chromium's path; skips the test when it is missing, or fails it under ``CI=true``."""
    found = shutil.which("chromium")
    if found is None:
        why = ("Chromium is not installed: the README's test command installs it (bash tests/setup_chromium.sh), "
               "the tests do not")
        if os.environ.get("CI") == "true":
            pytest.fail(f"{why}; CI=true, where the viewer's browser tests must run")
        pytest.skip(why)
    return found


@pytest.fixture(scope="module")
def browser() -> str:
    return find_chromium()


# --- helpers -----------------------------------------------------------------------------------------
def _chromium(browser: str, args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """Run headless Chromium with a fresh profile; fail (not hang) past CHROMIUM_TIMEOUT_S."""
    profile = tmp_path / f"profile-{time.monotonic_ns()}"
    cmd = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
                            text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=CHROMIUM_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"Chromium did not finish in {CHROMIUM_TIMEOUT_S:g} s (WebGL or the page hung): {cmd}")
    finally:
        with contextlib.suppress(ProcessLookupError):  # helpers of the Chromium started here
            os.killpg(proc.pid, signal.SIGKILL)
        shutil.rmtree(profile, ignore_errors=True)
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


def _console(stderr: str) -> str:
    """The page's console messages and Chromium's WebGL complaints, from its log on stderr."""
    lines = [ln for ln in stderr.splitlines() if "CONSOLE" in ln or "WebGL" in ln]
    return "\n".join(lines[-8:]) or "(no console message)"


def _screenshot(browser: str, page: Path, t_s: float, tmp_path: Path) -> tuple[np.ndarray, str]:
    """The page paused at t_s [s] (``?t=``), as an (h, w, 3) array of 0-255 ints, and its console."""
    from PIL import Image

    png = tmp_path / f"shot-{t_s:g}.png"
    proc = _chromium(browser, [f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--virtual-time-budget={VIRTUAL_TIME_MS}",
                               f"--screenshot={png}", f"{page.as_uri()}?t={t_s:g}"], tmp_path)
    if not png.exists():
        pytest.fail(f"Chromium wrote no screenshot (exit {proc.returncode}):\n{_console(proc.stderr)}")
    with Image.open(png) as image:
        return np.asarray(image.convert("RGB")).astype(int), _console(proc.stderr)


def _orange(image: np.ndarray) -> np.ndarray:
    """Mask of the arm's orange joint cylinders (URDF colour 0.95, 0.55, 0.1, shaded)."""
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    return (r > 150) & (r - g > 50) & (g - b > 40)


def _listening(pid: int) -> list[tuple[str, int]]:
    """The (address, port) of every TCP socket that process ``pid`` listens on (from /proc)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[len("socket:["):-1])
    found = []
    for table, family in (("/proc/net/tcp", socket.AF_INET), ("/proc/net/tcp6", socket.AF_INET6)):
        with contextlib.suppress(FileNotFoundError):
            for line in Path(table).read_text().splitlines()[1:]:
                fields = line.split()
                local, state, inode = fields[1], fields[3], fields[9]
                if state == "0A" and inode in inodes:  # 0A: TCP_LISTEN
                    address, port = local.split(":")
                    raw = bytes.fromhex(address)  # 32-bit words in host (little-endian) order
                    raw = b"".join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
                    found.append((socket.inet_ntop(family, raw), int(port, 16)))
    return found


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
                if ppid == pid:
                    out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _servers_of(parent_pid: int) -> list[int]:
    """Processes running this viewer's server for ``parent_pid`` (whoever their parent is now)."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            with contextlib.suppress(OSError):
                argv = (entry / "cmdline").read_bytes().split(b"\0")
                if b"rbfcontrol.viewer" in argv and str(parent_pid).encode() in argv and _alive(int(entry.name)):
                    out.append(int(entry.name))
    return out


def _wait_gone(pids: list[int], timeout_s: float = 5.0) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := [p for p in pids if _alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.05)
    return left


@contextlib.contextmanager
def _view(args: list[str]) -> Iterator[tuple[subprocess.Popen[str], str]]:
    """Start ``rbfcontrol view ARGS``; yield it and the address it prints; kill it if still running."""
    proc = subprocess.Popen([sys.executable, "-m", "rbfcontrol.app.cli", "view", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, preexec_fn=default_sigint)
    try:
        assert proc.stdout is not None
        deadline, seen = time.monotonic() + PROCESS_TIMEOUT_S, ""
        while (match := re.search(r"http://[\d.]+:\d+/rbfcontrol/", seen)) is None:
            ready, _, _ = select.select([proc.stdout], [], [], max(deadline - time.monotonic(), 0.0))
            line = proc.stdout.readline() if ready else ""
            if not line:
                proc.kill()
                pytest.fail(f"`rbfcontrol view` printed no address in {PROCESS_TIMEOUT_S:g} s: "
                            f"{seen!r} {proc.communicate()[1][-500:]!r}")
            seen += line
        yield proc, match.group(0)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


# --- tests -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("ci", "outcome"), [(None, pytest.skip.Exception), ("false", pytest.skip.Exception),
                                             ("true", pytest.fail.Exception)], ids=["no CI", "CI=false", "CI=true"])
def test_a_missing_chromium_skips_the_browser_tests_and_fails_them_under_ci_true(
        ci: str | None, outcome: type[BaseException], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(shutil, "which", lambda name: None)
    if ci is None:
        monkeypatch.delenv("CI", raising=False)
    else:
        monkeypatch.setenv("CI", ci)
    with pytest.raises(outcome, match="Chromium is not installed: the README's test command installs it"):
        find_chromium()


def test_importing_rbfcontrol_does_not_import_meshcat() -> None:
    code = ("import sys, rbfcontrol, rbfcontrol.scenario.simulation, rbfcontrol.app.run, rbfcontrol.app.cli; "
            "assert 'meshcat' not in sys.modules, 'meshcat was imported'")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_force_arrow_scale_is_250_n_per_m_unless_the_peak_would_draw_longer_than_1_m() -> None:
    from rbfcontrol.viewer import FORCE_SCALE_N_PER_M, MAX_ARROW_M, force_scale_n_per_m

    assert FORCE_SCALE_N_PER_M == 250.0
    assert force_scale_n_per_m(127.06) == 250.0  # the paper's peak: a 0.51 m arrow
    assert force_scale_n_per_m(0.0) == 250.0
    for peak_n in (251.0, 999.0, 1000.0, 4321.0, 2.5e5):
        scale = force_scale_n_per_m(peak_n)
        assert peak_n / scale <= MAX_ARROW_M
        assert peak_n / scale > 0.2 * MAX_ARROW_M  # the next round scale, not a needlessly coarse one


def test_recorded_page_is_self_contained_and_under_20_mb_for_the_papers_run(paper_run: tuple[Result, Path]) -> None:
    from rbfcontrol.viewer import FRAME_RATE_HZ

    _, out = paper_run
    page = out / "viewer.html"
    size_mb = page.stat().st_size / 1e6
    print(f"viewer.html of the paper's 10 s run: {size_mb:.2f} MB at {FRAME_RATE_HZ:g} frames/s")
    assert size_mb < MAX_PAGE_MB
    text = page.read_text(encoding="utf-8")
    urls = re.findall(r"https?://[^\s\"'<>)\\]*", text)
    assert set(urls) <= NAMESPACE_URLS, f"URLs other than namespace names: {set(urls) - NAMESPACE_URLS}"

    class Tags(HTMLParser):  # script bodies are data to HTMLParser: only real elements are seen
        def __init__(self) -> None:
            super().__init__()
            self.loading: list[tuple[str, list[tuple[str, str | None]]]] = []
            self.scripts: list[str] = []
            self.in_script = False

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            if any(name in ("src", "href", "srcset", "data", "action", "poster") for name, _ in attrs):
                self.loading.append((tag, attrs))
            if tag == "script":
                self.in_script = True
                self.scripts.append("")

        def handle_endtag(self, tag: str) -> None:
            self.in_script = self.in_script and tag != "script"

        def handle_data(self, data: str) -> None:
            if self.in_script:
                self.scripts[-1] += data

    tags = Tags()
    tags.feed(text)
    assert tags.loading == [], f"elements that load a resource: {tags.loading}"
    ours = tags.scripts[-1]  # meshcat's viewer script first, then the scene and player
    assert "MeshCat.Viewer" in ours
    for call in ("connect(", "fetch(", "XMLHttpRequest", "WebSocket", "import("):
        assert call not in ours, f"the page's own script calls {call}"
    assert "http-equiv" not in text.lower()  # no <meta http-equiv="refresh"> either


def test_recorded_animation_has_a_frame_every_40_ms_of_simulated_time(paper_run: tuple[Result, Path]) -> None:
    import base64
    import json

    import umsgpack

    from rbfcontrol.viewer import FRAME_RATE_HZ

    result, out = paper_run
    text = (out / "viewer.html").read_text(encoding="utf-8")
    found = re.search(r"var commands = (\[.*?\]);", text)
    assert found is not None, "no scene commands in the page"
    commands = json.loads(found.group(1))
    decoded = [umsgpack.unpackb(base64.b64decode(c)) for c in commands]
    (animation,) = [c for c in decoded if c["type"] == "set_animation"]
    duration_s = float(result.log["t"][-1] - result.log["t"][0])
    expected = int(duration_s * FRAME_RATE_HZ) + 1  # 250 for the paper's 10 s at dt = 1 ms
    assert FRAME_RATE_HZ == 25.0
    for track_set in animation["animations"]:
        assert track_set["clip"]["fps"] == pytest.approx(FRAME_RATE_HZ)
        for track in track_set["clip"]["tracks"]:
            assert len(track["keys"]) == expected, (track_set["path"], track["name"])
    paths = {a["path"] for a in animation["animations"]}
    assert {"/meshcat/rbfcontrol/force", "/meshcat/rbfcontrol/force/shaft"} <= paths
    assert sum("/arm/visuals/" in p for p in paths) == 6  # the paper arm's six URDF visuals


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # meshcat's import of pyzmq's ioloop
@pytest.mark.parametrize("arm", ["paper", "ur5-wall"])
def test_the_animation_built_at_once_is_the_frame_by_frame_one_to_the_byte(arm: str) -> None:
    """viewer/animation.py against what Scene.pose writes into each animation frame (meshcat's own
    AnimationFrameVisualizer and quaternion_from_matrix): the same set_animation command, byte for byte."""
    import math

    import meshcat
    import umsgpack
    from meshcat.animation import Animation
    from meshcat.commands import SetAnimation

    from rbfcontrol.viewer.animation import animation
    from rbfcontrol.viewer.page import _RecordingWindow
    from rbfcontrol.viewer.scene import ViewedRun, build_scene, frame_rows

    result = simulate(Scenario.load(arm).with_overrides(duration_s=1.0))
    run = ViewedRun.of(result)
    scene, _ = build_scene(meshcat.Visualizer(window=_RecordingWindow()), run, animate=False, meshes="compact")
    log = run.log
    rows, fps = frame_rows(np.asarray(log["t"], dtype=float))
    by_frame = Animation(default_framerate=fps)
    for frame, k in enumerate(rows):
        with by_frame.at_frame(scene.vis, frame) as target:
            scene.pose(log["q"][k], log["x"][k], log["x_d"][k], log["x_c"][k], log["F_e"][k], target)
    at_once = animation(scene, log, rows, fps)
    assert len(rows) == 25
    if arm == "paper":  # it starts on the wall and leaves it: the arrow is shown, then hidden
        force = np.linalg.norm(log["F_e"][rows], axis=1)
        assert force.max() > 1e-3 and force.min() < 1e-3
    packed = [umsgpack.packb(SetAnimation(a, play=True, repetitions=math.inf).lower()) for a in (by_frame, at_once)]
    assert packed[0] == packed[1]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # meshcat's import of pyzmq's ioloop
@pytest.mark.parametrize("arm", ["paper", "ur5-wall"])
def test_the_pages_commands_are_packed_as_meshcats_server_packs_them(arm: str) -> None:
    """viewer/page.py's msgpack packing against umsgpack's, meshcat's own (its server's and the Visualizer's):
    every command of the recorded page (the scene, meshes as typed arrays, the animation) to the byte."""
    import meshcat
    import umsgpack

    from rbfcontrol.viewer.page import _RecordingWindow, pack
    from rbfcontrol.viewer.scene import ViewedRun, build_scene

    lowered: list[object] = []

    class Both(_RecordingWindow):
        def send(self, command: object) -> None:
            lowered.append(command.lower())  # type: ignore[attr-defined]
            super().send(command)

    window = Both()
    run = ViewedRun.of(simulate(Scenario.load(arm).with_overrides(duration_s=0.5)))
    build_scene(meshcat.Visualizer(window=window), run, animate=True, meshes="compact")
    kinds = {c["type"] for c in lowered}  # type: ignore[index]
    assert {"set_object", "set_transform", "set_property", "set_animation"} <= kinds
    assert any(isinstance(v, umsgpack.Ext) for c in lowered for v in _leaves(c))  # meshes' typed arrays
    assert window.commands == [umsgpack.packb(c) for c in lowered]
    with pytest.raises(TypeError, match="cannot pack"):
        pack({"value": object()})


#: meshcat's servers and what they import: the recorded page needs none of them (viewer/meshcat_parts.py)
SERVER_MODULES = ("tornado", "IPython", "zmq", "PIL")


def test_the_page_is_recorded_without_meshcats_servers_and_meshcat_imported_after_it_is_whole() -> None:
    """In a fresh interpreter: the simulate command's page (write_outputs' import of rbfcontrol.viewer, then
    record) imports none of meshcat's servers, nor meshcat's package; an ``import meshcat`` after it is meshcat's
    whole, its Visualizer there, on the same scene modules (one SetObject class)."""
    code = f"""
import sys, tempfile
from pathlib import Path
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.viewer import record
page = record(simulate(Scenario.load("paper").with_overrides(duration_s=0.2)), Path(tempfile.mkdtemp()) / "v.html")
assert page.stat().st_size > 800_000, page.stat().st_size
servers = sorted(m for m in sys.modules if m.split(".")[0] in {SERVER_MODULES!r})
assert not servers, servers
assert "meshcat" not in sys.modules and "meshcat.geometry" in sys.modules
import meshcat, meshcat.visualizer
assert meshcat.geometry is sys.modules["meshcat.geometry"] and meshcat.commands is sys.modules["meshcat.commands"]
assert meshcat.visualizer.SetObject is meshcat.commands.SetObject
assert meshcat.Visualizer is meshcat.visualizer.Visualizer
assert "tornado" in sys.modules
import rbfcontrol.viewer as viewer
assert viewer.LiveViewer.__module__ == "rbfcontrol.viewer.live" and viewer.BIND_HOST == "127.0.0.1"
"""
    proc = subprocess.run([sys.executable, "-W", "ignore::DeprecationWarning", "-c", code], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # meshcat's import of pyzmq's ioloop
@pytest.mark.parametrize("arm", ["paper", "ur5-wall"])
def test_the_pages_recorder_sends_meshcats_visualizer_commands_to_the_byte(
        arm: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """viewer/meshcat_parts.py's Recorder against meshcat's own Visualizer: the same scene (objects, meshes,
    transforms, properties, the animation) gives the same packed commands, the objects' random ids aside (both
    draw them from one counter here)."""
    import itertools
    import uuid

    import meshcat

    from rbfcontrol.viewer.meshcat_parts import Recorder
    from rbfcontrol.viewer.page import _RecordingWindow
    from rbfcontrol.viewer.scene import ViewedRun, build_scene

    run = ViewedRun.of(simulate(Scenario.load(arm).with_overrides(duration_s=0.5)))
    sent = []
    for make in (Recorder, lambda window: meshcat.Visualizer(window=window)):
        ids = itertools.count()
        monkeypatch.setattr(uuid, "uuid1", lambda *_args, ids=ids, **_kw: uuid.UUID(int=next(ids)))
        window = _RecordingWindow()
        build_scene(make(window), run, animate=True, meshes="compact")
        sent.append(window.commands)
    assert len(sent[0]) > 20
    assert sent[0] == sent[1]


def _leaves(value: object) -> Iterator[object]:
    if isinstance(value, dict):
        for item in value.values():
            yield from _leaves(item)
    elif isinstance(value, list | tuple):
        for item in value:
            yield from _leaves(item)
    else:
        yield value


def test_recorded_page_requests_nothing_over_the_network_in_chromium(
        browser: str, paper_run: tuple[Result, Path], tmp_path: Path) -> None:
    """Chromium's net log of the page holds no request it made (checked to see one that a page makes)."""
    import json

    def page_requests(url: str) -> list[str]:
        log = tmp_path / f"net-{time.monotonic_ns()}.json"
        _chromium(browser, [f"--log-net-log={log}", f"--virtual-time-budget={VIRTUAL_TIME_MS}", "--dump-dom", url],
                  tmp_path)
        net = json.loads(log.read_text())
        start_job = net["constants"]["logEventTypes"]["URL_REQUEST_START_JOB"]
        begins = [e["params"] for e in net["events"] if e["type"] == start_job and "url" in e.get("params", {})]
        return [p["url"] for p in begins if p.get("initiator") != "not an origin"]  # that one: Chromium's own

    control = tmp_path / "control.html"  # .invalid never resolves (and no name does, here)
    control.write_text('<script>fetch("https://viewer-test.invalid/x").catch(() => 0)</script>')
    assert page_requests(control.as_uri()) == ["https://viewer-test.invalid/x"]
    assert page_requests((paper_run[1] / "viewer.html").as_uri() + "?t=1") == []


def test_recorded_page_draws_the_arm_and_it_moves_between_two_instants(
        browser: str, paper_run: tuple[Result, Path], tmp_path: Path) -> None:
    page = paper_run[1] / "viewer.html"
    (first, console), (second, _) = (_screenshot(browser, page, t_s, tmp_path) for t_s in (0.5, 1.5))
    assert first.shape == second.shape == (WINDOW[1], WINDOW[0], 3)
    for image in (first, second):  # 0.5 s and 1.5 s: half a turn of the spiral apart
        assert image.std() > 10.0, f"the screenshot is blank; the page's console:\n{console}"
        assert _orange(image).sum() > ARM_PIXELS_MIN, f"no arm in the screenshot (WebGL drew nothing?):\n{console}"
    moved = np.abs(first - second).max(axis=2) > 40
    assert moved.sum() > MOVED_PIXELS_MIN, "the two instants look the same: the animation did not seek"
    assert (_orange(first) ^ _orange(second)).sum() > ARM_PIXELS_MIN / 2, "the arm's joints did not move"


def test_recorded_page_runs_its_script_and_pauses_at_the_time_in_its_address(
        browser: str, paper_run: tuple[Result, Path], tmp_path: Path) -> None:
    page = paper_run[1] / "viewer.html"
    proc = _chromium(browser, [f"--virtual-time-budget={VIRTUAL_TIME_MS}", "--dump-dom",
                               f"{page.as_uri()}#t=2.25"], tmp_path)
    dom = proc.stdout
    assert 'data-ready="1"' in dom, f"the page's script did not finish:\n{_console(proc.stderr)}"
    assert re.search(r'<span id="rbf-time">2\.25</span>', dom), "not paused at t = 2.25 s"
    assert "(paused)" in dom


def test_view_listens_on_127_0_0_1_only_and_ctrl_c_stops_its_server(paper_run: tuple[Result, Path]) -> None:
    with _view([str(paper_run[1])]) as (proc, url):
        servers = _children(proc.pid)
        assert servers, "no server process"
        sockets = [s for pid in (proc.pid, *servers) for s in _listening(pid)]
        assert len(sockets) >= 2, f"expected the web and ZMQ sockets, found {sockets}"
        assert {address for address, _ in sockets} == {"127.0.0.1"}, sockets
        assert int(url.rsplit(":", 1)[1].split("/")[0]) in {port for _, port in sockets}
        with urllib.request.urlopen(url, timeout=10) as reply:  # loopback: meshcat's viewer page
            assert b"MeshCat" in reply.read()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=PROCESS_TIMEOUT_S) == 0
        assert _wait_gone(servers) == [], "a server process outlived `rbfcontrol view`"
        assert _servers_of(proc.pid) == []


def test_view_once_plays_the_run_then_exits_leaving_no_server(short_run: Path) -> None:
    with _view([str(short_run), "--once"]) as (proc, _url):
        servers = _children(proc.pid)
        assert servers and all(a == "127.0.0.1" for pid in servers for a, _ in _listening(pid))
        assert proc.wait(timeout=PROCESS_TIMEOUT_S) == 0
        assert _wait_gone(servers) == []
        assert _servers_of(proc.pid) == []


def test_view_of_a_folder_without_a_log_is_refused_in_one_line(tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rbfcontrol: error:") and "log.npz" in err and "\n" not in err


def test_view_on_a_port_in_use_is_refused_in_one_line(short_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["view", str(short_run), "--port", str(port), "--once"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rbfcontrol: error:") and str(port) in err and "\n" not in err


#: (t [s], q [rad], x [m], x_d [m], F_e [N]) of three live updates: the arm moving, x_d off x, no force
#: first (the arrow hidden), then a push along +x and one along a tilted direction
LIVE_STATES = [(0.0, np.array([0.0, 0.3, -0.6]), np.array([1.0, 1.0, 0.0]), np.array([1.01, 1.0, 0.0]), np.zeros(3)),
               (0.04, np.array([0.1, 0.35, -0.65]), np.array([1.02, 1.01, 0.01]), np.array([1.03, 1.01, 0.0]),
                np.array([20.0, 0.0, 0.0])),
               (0.08, np.array([0.2, 0.4, -0.7]), np.array([1.04, 1.02, 0.02]), np.array([1.05, 1.03, 0.01]),
                np.array([60.0, 30.0, -10.0]))]
POSE_TOL = 1e-12  # [m], [-]: the poses sent are the numbers given, or Pinocchio's placements, in float64
LINE_TOL_M = 1e-6  # [m] path points are sent as float32
SUBSCRIBER_TIMEOUT_S = 30.0  # a server that forwards nothing fails the test instead of hanging it
_ROOT = "/meshcat/rbfcontrol"


def _record_sent(client: Client) -> list[dict]:
    """Every command ``client`` sends from now on, lowered (the dict meshcat packs onto the wire)."""
    sent: list[dict] = []
    send = client.send

    def record(command: Any) -> None:
        sent.append(command.lower())
        send(command)

    client.send = record  # type: ignore[method-assign]
    return sent


def _matrix(command: dict) -> np.ndarray:
    return np.array(command["matrix"], dtype=float).reshape(4, 4).T  # meshcat sends column-major


def _last(commands: list[dict], kind: str, path: str) -> dict:
    found = [c for c in commands if c["type"] == kind and c["path"] == path]
    assert found, f"no {kind} of {path} was sent"
    return found[-1]


def assert_drew(batches: list[list[dict]], states: list, robot: Robot, scenario: Scenario, scale_n_per_m: float
                ) -> None:
    """What each update sent, in order: the arm's visuals at Pinocchio's placements for its q, the markers at
    x, x_d and x_c(t), the force arrow at x along F_e, |F_e| / scale long, shown only when |F_e| > 0, and
    from the second update on the actual and impedance paths through every x and x_d so far."""
    import pinocchio as pin

    model = robot.model
    visuals = pin.buildGeomFromUrdfString(model, robot.urdf_xml, pin.GeometryType.VISUAL)
    data, geom_data = model.createData(), visuals.createData()
    assert len(batches) == len(states)
    for k, (sent, (t_s, q, x, x_d, f_e)) in enumerate(zip(batches, states, strict=True)):
        pin.forwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, visuals, geom_data)
        for i, geom in enumerate(visuals.geometryObjects):
            np.testing.assert_allclose(_matrix(_last(sent, "set_transform", f"{_ROOT}/arm/visuals/{geom.name}")),
                                       geom_data.oMg[i].homogeneous, atol=POSE_TOL, err_msg=f"update {k}: {geom.name}")
        x_c = scenario.trajectory.evaluate(float(t_s))[0]
        for key, point in (("act", x), ("imp", x_d), ("ref", x_c)):
            np.testing.assert_allclose(_matrix(_last(sent, "set_transform", f"{_ROOT}/{key}_point"))[:3, 3], point,
                                       atol=POSE_TOL, err_msg=f"update {k}: {key} marker")
        magnitude = float(np.linalg.norm(f_e))
        assert _last(sent, "set_property", f"{_ROOT}/force")["value"] is (magnitude > 0.0), f"update {k}: arrow"
        arrow = _matrix(_last(sent, "set_transform", f"{_ROOT}/force"))
        np.testing.assert_allclose(arrow[:3, 3], x, atol=POSE_TOL, err_msg=f"update {k}: arrow origin")
        if magnitude > 0.0:
            np.testing.assert_allclose(arrow[:3, 1], f_e / magnitude, atol=POSE_TOL, err_msg=f"update {k}: direction")
            shaft = _matrix(_last(sent, "set_transform", f"{_ROOT}/force/shaft"))
            assert shaft[1, 1] == pytest.approx(magnitude / scale_n_per_m, rel=POSE_TOL), f"update {k}: length"
        for key, points in (("act", [s[2] for s in states[:k + 1]]), ("imp", [s[3] for s in states[:k + 1]])):
            lines = [c for c in sent if c["type"] == "set_object" and c["path"] == f"{_ROOT}/{key}_path"]
            if k == 0:
                assert lines == [], "a path of one point was drawn"
                continue
            assert len(lines) == 1, f"update {k}: {key} path"
            packed = lines[0]["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
            drawn = np.frombuffer(packed.data, dtype=np.float32).reshape(-1, 3)
            np.testing.assert_allclose(drawn, np.array(points), atol=LINE_TOL_M, err_msg=f"update {k}: {key} path")


class _Subscriber:
    """What a page sees: a websocket to the live server, reading the messages the server sends it."""

    def __init__(self, web_url: str) -> None:
        import asyncio

        import tornado.websocket

        address = web_url.split("/static/")[0].replace("http://", "ws://") + "/"

        async def connect() -> tornado.websocket.WebSocketClientConnection:
            return await tornado.websocket.websocket_connect(address)  # on the loop that runs it

        self.loop = asyncio.new_event_loop()
        self.conn = self.loop.run_until_complete(asyncio.wait_for(connect(), SUBSCRIBER_TIMEOUT_S))

    def read_until(self, path: str) -> list[dict]:
        """The messages received, up to and with the first one for ``path``."""
        import asyncio

        import umsgpack

        received: list[dict] = []

        async def read() -> None:
            while True:
                raw = await self.conn.read_message()
                assert raw is not None, "the server closed the page's connection"
                received.append(umsgpack.unpackb(raw))
                if received[-1].get("path") == path:
                    return

        self.loop.run_until_complete(asyncio.wait_for(read(), SUBSCRIBER_TIMEOUT_S))
        return received

    def close(self) -> None:
        self.conn.close()
        self.loop.close()


def _live_viewer() -> tuple[LiveViewer, Scenario, Robot]:
    from rbfcontrol.viewer import LiveViewer

    scenario = Scenario.load("paper")
    robot = make_robot(scenario)
    return LiveViewer(robot, scenario), scenario, robot


def _update_all(viewer: LiveViewer, sent: list[dict]) -> list[list[dict]]:
    batches = []
    for state in LIVE_STATES:
        sent.clear()
        viewer.update(*state)
        batches.append(list(sent))
    return batches


def test_live_viewer_listens_on_127_0_0_1_draws_updates_and_closes() -> None:
    """The commands the client sends, and what the server forwards to a page that is open."""
    viewer, scenario, robot = _live_viewer()
    pid = viewer.server.pid
    try:
        assert viewer.url.startswith("http://127.0.0.1:")
        assert {address for address, _ in _listening(pid)} == {"127.0.0.1"}
        page = _Subscriber(viewer.server.web_url)
        try:
            viewer.vis["start_of_test"].delete()  # forwarded after the scene the server sends a new page
            page.read_until("/meshcat/start_of_test")
            sent = _record_sent(viewer.client)
            batches = _update_all(viewer, sent)
            assert_drew(batches, LIVE_STATES, robot, scenario, viewer.scene.force_scale)
            viewer.vis["end_of_test"].delete()
            forwarded = page.read_until("/meshcat/end_of_test")
        finally:
            page.close()
        on_the_wire = [c for batch in batches for c in batch if c["type"] == "set_transform"]
        at_the_page = [c for c in forwarded if c["type"] == "set_transform"]
        assert [c["path"] for c in at_the_page] == [c["path"] for c in on_the_wire]
        for sent_command, seen in zip(on_the_wire, at_the_page, strict=True):
            np.testing.assert_array_equal(_matrix(seen), _matrix(sent_command), err_msg=seen["path"])
    finally:
        viewer.close()
    assert _wait_gone([pid]) == []


def test_a_live_viewer_that_draws_nothing_or_the_arm_at_rest_fails_the_drawing_check(
        monkeypatch: pytest.MonkeyPatch) -> None:
    viewer, scenario, robot = _live_viewer()
    try:
        sent = _record_sent(viewer.client)
        scene = viewer.scene
        real_pose = scene.pose
        for wrong in ("draws nothing", "the arm at rest"):
            with monkeypatch.context() as patch:
                if wrong == "draws nothing":
                    patch.setattr(scene, "pose", lambda *args, **kwargs: None)
                    patch.setattr(scene, "line", lambda *args, **kwargs: None)
                else:
                    patch.setattr(scene, "pose", lambda q, *rest, **kw: real_pose(np.zeros_like(q), *rest, **kw))
                batches = _update_all(viewer, sent)
            with pytest.raises(AssertionError):
                assert_drew(batches, LIVE_STATES, robot, scenario, scene.force_scale)
    finally:
        viewer.close()


def _silence(live: LiveViewer, state: tuple) -> tuple[list[warnings.WarningMessage], list[dict]]:
    """The warnings and the commands of three more updates."""
    sent = _record_sent(live.client)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            live.update(*state)
    return list(caught), sent


def test_live_viewer_whose_server_died_warns_once_and_lets_the_run_go_on() -> None:
    from rbfcontrol.viewer import server as viewer_server  # where the client reads its timeout

    live, _, robot = _live_viewer()
    try:
        live.server.proc.kill()
        live.server.proc.wait()
        state = (0.0, np.zeros(robot.n), np.ones(3), np.ones(3), np.zeros(3))
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(viewer_server, "ZMQ_TIMEOUT_MS", 200)
            live.client.close()
            live.client.connect_zmq()  # with the short timeout
            with pytest.warns(RuntimeWarning, match="live viewer stopped") as first:
                live.update(*state)
            assert len(first) == 1
            caught, sent = _silence(live, state)
            assert caught == [] and sent == []  # silent from now on: no warning, nothing sent
            live._failed = False  # a viewer that forgets it stopped tries again, and warns again:
            caught, sent = _silence(live, state)
            assert len(caught) == 1 and sent != []  # what the check above rejects
    finally:
        live.close()


def test_show_returns_a_viewer_of_the_result_on_127_0_0_1(paper_run: tuple[Result, Path]) -> None:
    """A page that opens it gets the run's animation: 250 frames of the paper's 10 s on every track."""
    from rbfcontrol.viewer import FRAME_RATE_HZ, show

    result = paper_run[0]
    with show(result) as viewer:
        pid = viewer.server.pid
        assert viewer.url.startswith("http://127.0.0.1:")
        assert {address for address, _ in _listening(pid)} == {"127.0.0.1"}
        assert viewer.url in viewer._repr_html_()
        page = _Subscriber(viewer.server.web_url)
        try:
            viewer.vis["end_of_test"].delete()
            scene = page.read_until("/meshcat/end_of_test")
        finally:
            page.close()
    assert _wait_gone([pid]) == []
    (animation,) = [m for m in scene if m["type"] == "set_animation"]
    frames = int((result.log["t"][-1] - result.log["t"][0]) * FRAME_RATE_HZ) + 1
    tracks = [t for a in animation["animations"] for t in a["clip"]["tracks"]]
    assert tracks and all(len(t["keys"]) == frames for t in tracks)
    assert sum("/arm/visuals/" in a["path"] for a in animation["animations"]) == 6


def test_replay_once_sends_the_logged_poses_one_frame_every_40_ms_of_the_run(short_run: Path) -> None:
    """``view --once`` (Replay.play_once): one pose per frame, at the logged rows 0, 40, 80, ... ms."""
    from rbfcontrol.viewer import Replay
    from rbfcontrol.viewer.scene import ViewedRun

    run = ViewedRun.load(short_run)
    with Replay(run, animate=False) as viewer:
        sent = _record_sent(viewer.client)
        viewer.play_once(speed=1e6)  # no waiting between frames
    rows = np.arange(0, len(run.log["t"]), 40)  # 25 frames/s at dt = 1 ms
    markers = [_matrix(c)[:3, 3] for c in sent if c["type"] == "set_transform" and c["path"] == f"{_ROOT}/act_point"]
    np.testing.assert_allclose(np.array(markers), run.log["x"][rows], atol=POSE_TOL)
    references = [_matrix(c)[:3, 3] for c in sent if c["type"] == "set_transform" and c["path"] == f"{_ROOT}/ref_point"]
    np.testing.assert_allclose(np.array(references), run.log["x_c"][rows], atol=POSE_TOL)


# --- a real arm's meshes ----------------------------------------------------------------------------
PANDA_LINK_MESHES = 9  # panda_link0..7 and panda_hand: one mesh each (the fingers are boxes in the collision model)


@pytest.fixture(scope="module")
def panda_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Result, Path]:
    """2 s of ``panda-wall`` (example-robot-data's Panda, fingers locked), written with its viewer page."""
    from rbfcontrol.app.run import write_outputs

    result = simulate(Scenario.load("panda-wall").with_overrides(duration_s=2.0), "exact")
    out = tmp_path_factory.mktemp("panda")
    write_outputs(result, out, figures=False)
    return result, out


def _page_commands(page: Path) -> list[dict[str, Any]]:
    import base64
    import json

    import umsgpack

    found = re.search(r"var commands = (\[.*?\]);", page.read_text(encoding="utf-8"))
    assert found is not None, "no scene commands in the page"
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(found.group(1))]


def test_recorded_page_of_a_real_arm_carries_its_meshes_and_stays_small(panda_run: tuple[Result, Path]) -> None:
    page = panda_run[1] / "viewer.html"
    meshes = [c["path"] for c in _page_commands(page) if c["type"] == "set_object"
              and c["object"]["geometries"][0]["type"] == "_meshfile" and "/arm/" in c["path"]]
    assert len(meshes) == PANDA_LINK_MESHES, meshes
    assert {p.rsplit("/", 1)[1] for p in meshes} >= {f"panda_link{i}_0" for i in range(8)}
    assert page.stat().st_size < 3e6  # [B] the collision meshes: about 1.2 MB (the visual ones would be 15 MB)
    assert "http://" not in page.read_text(encoding="utf-8").replace("http://www.w3.org/", "")


def test_recorded_page_of_a_real_arm_draws_its_meshes_moving_in_chromium(
        browser: str, panda_run: tuple[Result, Path], tmp_path: Path) -> None:
    """Two instants half a turn apart: the page draws something (not blank) and the arm's meshes move."""
    page = panda_run[1] / "viewer.html"
    (first, console), (second, _) = (_screenshot(browser, page, t_s, tmp_path) for t_s in (0.5, 1.5))
    for image in (first, second):
        assert image.std() > 10.0, f"the screenshot is blank; the page's console:\n{console}"
    moved = np.abs(first - second).max(axis=2) > 40
    assert moved.sum() > MOVED_PIXELS_MIN, f"the two instants look the same: no arm drawn?\n{console}"
