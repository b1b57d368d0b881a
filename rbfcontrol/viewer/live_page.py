"""The live viewer's page (``simulate --live``, ``rbfcontrol view``): meshcat's viewer connected to the
server's websocket, with the caption of the recorded page (:mod:`.caption`).

The server (:mod:`.server`) serves it at ``/rbfcontrol/``. The parent process sends the caption as a
``set_property`` of :data:`CAPTION_PATH` (property ``html``) and the simulated time as the x of a
``set_transform`` of :data:`CLOCK_PATH` (and, for a looping recorded run, the animation's speed as its
``speed`` property), through meshcat's own channel: the server keeps both for a page
opened later, and the page shows them instead of passing them to meshcat.
"""

from __future__ import annotations

from .caption import CAPTION_CSS

CAPTION_PATH = "/meshcat/rbfcontrol_caption"  #: meshcat path whose "html" property is the caption
CLOCK_PATH = "/meshcat/rbfcontrol_clock"  #: meshcat path whose transform's x is the simulated time [s]
PAGE_ROUTE = "/rbfcontrol/"  #: where the server serves the page

LIVE_PAGE = """<!DOCTYPE html>
<html lang="en">
<head><meta charset="utf-8"><title>rbfcontrol · live</title>
<style>
@CSS@
</style></head>
<body>
<div id="meshcat-pane"></div>
<div id="rbf-caption">waiting for rbfcontrol&hellip;</div>
<script src="/static/main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {
  var caption = document.getElementById("rbf-caption"), handle = viewer.handle_command.bind(viewer);
  var speed = 1, streamed = false;
  function show(t) { var clock = document.getElementById("rbf-time"); if (clock) clock.textContent = t.toFixed(2); }
  viewer.handle_command = function (cmd) {
    if (cmd.path === "@CAPTION_PATH@" && cmd.type === "set_property") { caption.innerHTML = cmd.value; return; }
    if (cmd.path === "@CLOCK_PATH@" && cmd.type === "set_property") { speed = cmd.value; return; }
    if (cmd.path === "@CLOCK_PATH@" && cmd.type === "set_transform") { streamed = true; show(cmd.matrix[12]); return; }
    handle(cmd);
  };
  (function tick() {  // a looping recorded run (rbfcontrol view): the animation's time, in simulated seconds
    var actions = viewer.animator.actions;
    if (!streamed && actions.length) show(actions[0].time * speed);
    requestAnimationFrame(tick);
  })();
  viewer.connect();
  document.body.dataset.ready = "1";
})();
</script>
</body>
</html>
"""


def live_page() -> str:
    """The live page's HTML."""
    return (LIVE_PAGE.replace("@CSS@", CAPTION_CSS).replace("@CAPTION_PATH@", CAPTION_PATH)
            .replace("@CLOCK_PATH@", CLOCK_PATH))
