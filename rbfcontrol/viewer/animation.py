"""The recorded page's animation (:func:`animation`): every moving object's tracks over all frames at once.

:meth:`rbfcontrol.viewer.scene.Scene.pose` given an animation frame writes one frame through meshcat's
``AnimationFrameVisualizer``: per object and frame a few Python calls and, in ``set_transform``, an eigenvalue
problem for the rotation's quaternion (``transformations.quaternion_from_matrix``): 0.33 s for the paper's
251 frames. Here the same tracks are built with the same numbers (the same 4×4 matrices, the same symmetric
K of each, solved by one batched ``eigh``, which runs LAPACK's routine on each matrix as the single call does),
in the clips and track order ``pose`` creates, so that the page is the same to the byte
(``tests/test_viewer.py`` compares the two).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from .meshcat_parts import animation as _meshcat_animation

FloatArray = npt.NDArray[np.float64]
Animation, AnimationClip, AnimationTrack = (_meshcat_animation.Animation, _meshcat_animation.AnimationClip,
                                             _meshcat_animation.AnimationTrack)


class Scene(Protocol):
    """What is read of :class:`rbfcontrol.viewer.scene.Scene` (not imported: it imports this module)."""

    vis: Any
    root: Any
    arm: Any
    force_scale: float  # [N/m]
    min_force_n: float
    head_length_m: float

    def force_frame(self, f_e: FloatArray) -> FloatArray: ...


def js_quaternions(matrices: FloatArray) -> FloatArray:
    """three.js quaternions (x, y, z, w) of the rotations of ``matrices`` (N, 4, 4): meshcat's ``js_quaternion``
    of each (``quaternion_from_matrix``, not ``isprecise``: the unit eigenvector of the largest eigenvalue of
    Bar-Itzhack's K, with w ≥ 0)."""
    m = matrices
    k = np.zeros((len(m), 4, 4))  # the lower triangle, as quaternion_from_matrix fills it (eigh reads it)
    k[:, 0, 0] = m[:, 0, 0] - m[:, 1, 1] - m[:, 2, 2]
    k[:, 1, 0], k[:, 1, 1] = m[:, 0, 1] + m[:, 1, 0], m[:, 1, 1] - m[:, 0, 0] - m[:, 2, 2]
    k[:, 2, 0], k[:, 2, 1] = m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    k[:, 2, 2] = m[:, 2, 2] - m[:, 0, 0] - m[:, 1, 1]
    k[:, 3, 0], k[:, 3, 1], k[:, 3, 2] = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    k[:, 3, 3] = m[:, 0, 0] + m[:, 1, 1] + m[:, 2, 2]
    k /= 3.0
    values, vectors = np.linalg.eigh(k)
    q = vectors[np.arange(len(m))[:, None], [3, 0, 1, 2], np.argmax(values, axis=1)[:, None]]  # (w, x, y, z)
    q[q[:, 0] < 0.0] *= -1.0
    return q[:, [1, 2, 3, 0]]


def _translations(points: FloatArray) -> FloatArray:
    out = np.tile(np.eye(4), (len(points), 1, 1))
    out[:, :3, 3] = points
    return out


class _Clips:
    """The animation's clips by meshcat path, in the order they are first written to."""

    def __init__(self, framerate: float, frames: int) -> None:
        self.anim = Animation(default_framerate=framerate)
        self.frames = list(range(frames))

    def track(self, path: Any, name: str, jstype: str, values: list[Any]) -> None:
        clip = self.anim.clips.setdefault(path, AnimationClip(fps=self.anim.default_framerate))
        clip.tracks[name] = AnimationTrack(name, jstype, list(self.frames), values)

    def transforms(self, path: Any, matrices: FloatArray) -> None:
        """``set_transform`` at every frame: the matrices' positions, then their quaternions."""
        self.track(path, "position", "vector3", [list(p) for p in matrices[:, :3, 3]])
        self.track(path, "quaternion", "quaternion", [list(q) for q in js_quaternions(matrices)])


def animation(scene: Scene, log: Mapping[str, FloatArray], rows: npt.NDArray[np.intp], framerate: float) -> Any:
    """The animation (meshcat's ``Animation``) :meth:`Scene.pose` writes frame by frame for the logged ``rows``, at
    ``framerate`` [1/s]."""
    vis, root = scene.vis, scene.root
    clips = _Clips(framerate, len(rows))
    for path, matrices in scene.arm.placements(log["q"][rows]):
        clips.transforms(vis[path].path, matrices)
    for key, name in (("ref", "x_c"), ("imp", "x_d"), ("act", "x")):
        clips.transforms(root[f"{key}_point"].path, _translations(log[name][rows]))
    forces, tips = log["F_e"][rows], log["x"][rows]
    magnitudes = [float(np.linalg.norm(f)) for f in forces]  # [N] as pose takes them, one vector at a time
    lengths = np.array([max(m / scene.force_scale, 1e-6) for m in magnitudes])  # [m]
    arrows = _translations(tips)
    arrows[:, :3, :3] = [scene.force_frame(f) for f in forces]
    force, shaft = root["force"].path, root["force/shaft"].path
    clips.track(force, "visible", "boolean", [m > scene.min_force_n for m in magnitudes])
    clips.track(shaft, "position", "vector3", [[0.0, 0.5 * length, 0.0] for length in lengths.tolist()])
    clips.track(shaft, "scale", "vector3", [[1.0, length, 1.0] for length in lengths.tolist()])
    clips.transforms(force, arrows)
    heads = np.zeros((len(rows), 3))
    heads[:, 1] = lengths + 0.5 * scene.head_length_m
    clips.transforms(root["force/head"].path, _translations(heads))
    return clips.anim
