"""The recorded page of a run (``viewer.html`` of every ``rbfcontrol simulate``): :func:`record`,
:func:`recorded_page`.

The run is a meshcat animation at ``FRAME_RATE_HZ = 25`` frames per second of simulated time, i.e. one
frame every 40 ms (the live viewer's update period too): fluent to the eye and about 1 kB a frame, so
the paper's 10 s run is a page of about 1.3 MB, two thirds of it meshcat's viewer script (0.85 MB). The
force arrow is drawn at 250 N per metre (or the next round scale that keeps the peak within 1 m); the
page's caption states the scale used. The page is built without any server: the scene commands are
packed as meshcat's server packs them and replayed, synchronously, by an inline script after meshcat's
own viewer script, inlined too. The page loads nothing else (the only ``http://`` strings in it are the
XHTML namespace name that three.js passes to ``document.createElementNS``, which loads nothing). It
plays from ``file://``, looping; drag to orbit, and the "Open Controls" panel has play, pause and a time
scrubber. ``viewer.html?t=2.5`` (or ``#t=2.5``) opens it paused at t = 2.5 s, for links and
screenshots, e.g.::

    chromium --headless --no-sandbox --use-angle=swiftshader --enable-unsafe-swiftshader \\
        --host-resolver-rules="MAP * ~NOTFOUND" --window-size=1200,800 \\
        --virtual-time-budget=5000 --screenshot=viewer.png \\
        "file://$PWD/results/paper/viewer.html?t=2.0"
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgpack
import numpy as np
import umsgpack

from ..errors import InputError, ViewerError
from .caption import CAPTION_CSS, caption_html
from .meshcat_parts import VIEWER_SCRIPT, Recorder
from .scene import ViewedRun, build_scene

if TYPE_CHECKING:
    from ..scenario.simulation import Result


class _RecordingWindow:
    """Stands in for meshcat's ``ViewerWindow`` (of its ``Visualizer`` or a :class:`Recorder`): keeps the packed
    commands instead of sending them."""

    web_url = ""

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        self.commands.append(pack(command.lower()))


def pack(data: Any) -> bytes:
    """``data`` (a command's ``lower()``) packed as meshcat's server packs it (``umsgpack.packb``: the same bytes,
    ``tests/test_viewer.py``), by msgpack's compiled packer: the paper's page in 0.01 s instead of 0.13 s."""
    return msgpack.packb(data, default=_ext_type, use_bin_type=True)


def _ext_type(value: Any) -> msgpack.ExtType:
    if isinstance(value, umsgpack.Ext):  # meshcat's typed arrays (its pack_numpy_array)
        return msgpack.ExtType(value.type, value.data)
    raise TypeError(f"cannot pack {type(value).__name__} as meshcat would")


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>rbfcontrol · @TITLE@</title>
<style>
@CSS@
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="rbf-caption">@CAPTION@</div>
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
    return _page(ViewedRun.of(result))


def _page(run: ViewedRun) -> str:
    """The page of ``run``: its scene commands and meshcat's script inlined into ``_PAGE``."""
    if not len(run.log["t"]):
        raise InputError("the run has no logged step to show")
    window = _RecordingWindow()
    _, scale = build_scene(Recorder(window), run, animate=True, meshes="compact")
    script = VIEWER_SCRIPT.read_text(encoding="utf-8")
    if "</script" in script.lower():  # would end the inline script early
        raise ViewerError("meshcat's main.min.js contains '</script': cannot inline it")
    commands = json.dumps([base64.b64encode(c).decode("ascii") for c in window.commands])
    peak = float(np.linalg.norm(run.log["F_e"], axis=1).max())
    caption = caption_html(run.title, float(run.log["t"][-1]), run.wall, scale, f"peak {peak:.1f} N")
    fields = {"@TITLE@": html.escape(run.title), "@CSS@": CAPTION_CSS, "@CAPTION@": caption, "@COMMANDS@": commands}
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
