"""meshcat's scene modules without its servers: :data:`geometry`, :data:`commands`, :data:`animation`,
:data:`path`, and :class:`Recorder`, meshcat's ``Visualizer`` for a page that no server shows.

meshcat's package ``__init__`` imports its ``visualizer`` module, and with it its ZMQ and web servers (pyzmq,
tornado), IPython's display and Pillow: 0.26-0.44 s of CPU (``import rbfcontrol.viewer`` after NumPy and
Pinocchio, 2-core machine), 5-8 % of the full ``simulate`` command's 5.3-6.0 s, for nothing the page uses. Its
scene modules import NumPy, umsgpack and each other only. They are imported here under their own names
(``meshcat.geometry``, ...) while the package's module stands in ``sys.modules`` made from its spec but not run;
it is taken out again at once. A later ``import meshcat`` (the live viewer, ``rbfcontrol view``) runs meshcat's
``__init__`` as always, which takes these modules from ``sys.modules`` (``from . import geometry``): one
``SetObject`` class, one ``Box``, whichever came first (``tests/test_viewer.py``). Where meshcat is imported
whole already, its own modules are taken. (Another thread importing meshcat while this module imports would
find the stand-in; nothing in this package imports from two threads.)
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path as FilePath
from types import ModuleType
from typing import Any

import numpy as np

PACKAGE = "meshcat"
#: the modules imported, in this order (``commands`` imports ``geometry`` and ``path``)
MODULES = ("transformations", "geometry", "path", "commands", "animation")


def _scene_modules() -> dict[str, ModuleType]:
    """``MODULES`` by name, imported without the package's ``__init__`` unless it has run already."""
    if PACKAGE not in sys.modules:
        spec = importlib.util.find_spec(PACKAGE)
        if spec is None:
            raise ImportError(f"No module named {PACKAGE!r}", name=PACKAGE)
        sys.modules[PACKAGE] = importlib.util.module_from_spec(spec)  # the package, its __init__ not run
        try:
            return {name: importlib.import_module(f"{PACKAGE}.{name}") for name in MODULES}
        finally:
            del sys.modules[PACKAGE]
    return {name: importlib.import_module(f"{PACKAGE}.{name}") for name in MODULES}


_modules = _scene_modules()
geometry: Any = _modules["geometry"]
commands: Any = _modules["commands"]
animation: Any = _modules["animation"]
path: Any = _modules["path"]
#: meshcat's viewer script (three.js and its scene code), which the recorded page inlines
VIEWER_SCRIPT = FilePath(geometry.__file__).parent / "viewer" / "dist" / "main.min.js"


class Recorder:
    """What the scene calls of meshcat's ``Visualizer`` (``vis[path]``, ``set_object``, ``set_transform``,
    ``set_property``, ``set_animation``, ``delete``): the same commands at the same paths, given to
    ``window.send`` as meshcat's own gives them to its server's window. A copy of those few lines of meshcat's
    ``visualizer`` module, which imports the servers."""

    __slots__ = ("path", "window")

    def __init__(self, window: Any, at: Any = None) -> None:
        self.window = window
        self.path = path.Path((PACKAGE,)) if at is None else at

    def __getitem__(self, name: str) -> Recorder:
        return Recorder(self.window, self.path.append(name))

    def set_object(self, shape: Any, material: Any = None) -> None:
        self.window.send(commands.SetObject(shape, material, self.path))

    def set_transform(self, matrix: np.ndarray | None = None) -> None:
        self.window.send(commands.SetTransform(np.eye(4) if matrix is None else matrix, self.path))

    def set_property(self, key: str, value: Any) -> None:
        self.window.send(commands.SetProperty(key, value, self.path))

    def set_animation(self, clips: Any, play: bool = True, repetitions: float = 1) -> None:
        self.window.send(commands.SetAnimation(clips, play=play, repetitions=repetitions))

    def delete(self) -> None:
        self.window.send(commands.Delete(self.path))
