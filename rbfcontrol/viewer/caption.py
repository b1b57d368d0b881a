"""The caption of a viewer page, the same on the recorded page and the live one: the run's title, the
time, the legend of the paths and the wall, and the force arrow's scale.

:func:`caption_html` is the caption's content; the recorded page (:mod:`.page`) inlines it, the live
viewer (:mod:`.live`) sends it to its page (:mod:`.live_page`), which shows it in the same place and
style (:data:`CAPTION_CSS`). The time is the element ``#rbf-time``.
"""

from __future__ import annotations

import html
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..control.environment import Wall

CAPTION_CSS = """body { margin: 0; font: 13px/1.45 system-ui, sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#rbf-caption { position: absolute; left: 10px; bottom: 10px; padding: 6px 10px; border-radius: 4px;
  background: rgba(255, 255, 255, 0.85); color: #222; pointer-events: none; }
#rbf-caption b { font-weight: 600; }
.sw { display: inline-block; width: 18px; height: 4px; margin: 0 4px 3px 10px; vertical-align: middle; }"""

#: The last line of the recorded page's caption (how to use it); the live page has its own.
RECORDED_HINT = ("drag to orbit, scroll to zoom; Open Controls &rarr; Animations: play, pause, time;\n"
                 "?t=2.5 in the address opens the page paused at 2.5 s")
LIVE_HINT = "drag to orbit, scroll to zoom; live from rbfcontrol, on 127.0.0.1"


def caption_html(title: str, duration_s: float, wall: Wall | None, scale_n_per_m: float, peak_text: str,
                 hint: str = RECORDED_HINT) -> str:
    """The caption's HTML: ``title``, ``t = <time> s of <duration_s> s``, the legend, the wall, the arrow's
    scale [N/m] and ``peak_text`` (e.g. ``peak 127.1 N``)."""
    wall_text = "" if wall is None else (
        f'<span class="sw" style="background:#6baed6"></span>wall n&middot;x = {wall.position_m:g} m '
        f"(K<sub>e</sub> = {wall.stiffness_n_m:g} N/m)")
    return (f'<b>{html.escape(title)}</b> &nbsp; t = <span id="rbf-time">0.00</span> s of {duration_s:.2f} s\n'
            '<span id="rbf-paused"></span><br>\n'
            '<span class="sw" style="background:#7f7f7f"></span>reference x<sub>c</sub>\n'
            '<span class="sw" style="background:#1f77b4"></span>impedance x<sub>d</sub>\n'
            '<span class="sw" style="background:#d62728"></span>actual x\n'
            f'{wall_text}<span class="sw" style="background:#9467bd"></span>contact force F<sub>e</sub>:\n'
            f"1 m of arrow = {scale_n_per_m:g} N ({html.escape(peak_text)})<br>\n{hint}")
