"""The meshcat viewer of a run: a recorded, self-contained page and a live viewer on 127.0.0.1.

- :mod:`.scene`: what is drawn, shared by both: the arm (its URDF geometry, :mod:`.arm`), the wall,
  the x_c, x_d, x paths [m], the contact force F_e as an arrow of ``FORCE_SCALE_N_PER_M = 250`` N per
  metre (:func:`force_scale_n_per_m` picks a coarser 1-2-5 scale when the peak would be longer than
  ``MAX_ARROW_M`` = 1 m), the camera, and the logged rows subsampled to ``FRAME_RATE_HZ = 25`` frames
  per second of simulated time (one every 40 ms).
- :mod:`.page`: :func:`record` and :func:`recorded_page`, the ``viewer.html`` of every
  ``rbfcontrol simulate``: a self-contained page that loads nothing, plays from ``file://``, and opens
  paused at t = 2.5 s as ``viewer.html?t=2.5``.
- :mod:`.server`: meshcat's server in a child process (``python -m rbfcontrol.viewer serve``), its ZMQ
  and web sockets bound to ``BIND_HOST = 127.0.0.1`` only, and its client, with timeouts.
- :mod:`.live`: :class:`LiveViewer` (``simulate --live``), :class:`Replay`, :func:`show` and
  :func:`view_command` (``rbfcontrol view``).

meshcat is imported by this package only: ``import rbfcontrol`` does not load it. The recorded page takes
meshcat's scene modules alone (:mod:`.meshcat_parts`); the live viewer's names (:data:`LIVE`) are imported when
first asked for, and with them meshcat whole, its servers too (0.3 s).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ..errors import ViewerError
from .page import record, recorded_page
from .scene import FORCE_SCALE_N_PER_M, FRAME_RATE_HZ, MAX_ARROW_M, PATH_STEP_S, force_scale_n_per_m

if TYPE_CHECKING:
    from .live import LiveViewer, Replay, show, view_command
    from .server import BIND_HOST

#: the names of the live viewer and its server, by the module that holds each
LIVE = {"LiveViewer": "live", "Replay": "live", "show": "live", "view_command": "live", "BIND_HOST": "server"}


def __getattr__(name: str) -> Any:
    """A name of :data:`LIVE`, imported from its module when first asked for (PEP 562)."""
    if name not in LIVE:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{LIVE[name]}"), name)
    globals()[name] = value
    return value


__all__ = ["BIND_HOST", "FORCE_SCALE_N_PER_M", "FRAME_RATE_HZ", "MAX_ARROW_M", "PATH_STEP_S", "LiveViewer",
           "Replay", "ViewerError", "force_scale_n_per_m", "record", "recorded_page", "show", "view_command"]
