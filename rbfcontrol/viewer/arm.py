"""The arm on a meshcat ``Visualizer``: its URDF geometry (primitives and mesh files) drawn once, then placed
at each pose.

A lean stand-in for Pinocchio's ``MeshcatVisualizer`` that draws the same objects at the same meshcat paths
(``<root>/visuals/<geometry object>``) with the same placements (``pin.updateGeometryPlacements``), without
importing ``pinocchio.visualize``, whose package imports every visualizer (viser, and with it trimesh and
networkx: about 0.7 s before the first frame). Primitives: coal's cylinders (turned from three.js's y axis to
z), boxes, spheres and capsules (drawn as cylinders); meshes: STL, OBJ and Collada (DAE) files, scaled by the
geometry's ``meshScale``; colours and opacity from the URDF's materials (``meshColor``).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .meshcat_parts import geometry as mg

if TYPE_CHECKING:
    from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]
#: three.js cylinders run along y, coal's along z: a quarter turn about x
_CYLINDER_TO_Z = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
_MESH_FILES = {".stl": mg.StlMeshGeometry, ".obj": mg.ObjMeshGeometry, ".dae": mg.DaeMeshGeometry}


class _ZCylinder(mg.Cylinder):
    """A cylinder along z (coal's convention) in the geometry itself, as Pinocchio's visualizer draws it, so that
    the node's transform is the geometry object's placement."""

    def intrinsic_transform(self) -> FloatArray:
        return _CYLINDER_TO_Z


def _colour(rgba: FloatArray) -> tuple[int, float]:
    r, g, b = (round(255 * float(np.clip(c, 0.0, 1.0))) for c in rgba[:3])
    return (r << 16) | (g << 8) | b, float(np.clip(rgba[3], 0.0, 1.0))


def _shape(obj: pin.GeometryObject) -> tuple[Any, FloatArray] | None:
    """The meshcat geometry of one geometry object and its intrinsic transform (4×4), or None (not drawable)."""
    path = str(obj.meshPath or "")
    suffix = Path(path).suffix.lower()
    if suffix in _MESH_FILES and Path(path).is_file():
        return _MESH_FILES[suffix].from_file(path), np.diag(np.r_[np.asarray(obj.meshScale, dtype=float), 1.0])
    geom = obj.geometry
    kind = type(geom).__name__
    if kind in ("Cylinder", "Capsule"):
        return _ZCylinder(2.0 * float(geom.halfLength), float(geom.radius)), np.eye(4)
    if kind == "Box":
        return mg.Box((2.0 * np.asarray(geom.halfSide, dtype=float)).tolist()), np.eye(4)
    if kind == "Sphere":
        return mg.Sphere(float(geom.radius)), np.eye(4)
    return None


class ArmGeometry:
    """The arm's geometry (``robot.geometry(kind)``) under the meshcat path ``root``."""

    def __init__(self, vis: Any, root: str, robot: Robot, geometry: pin.GeometryModel) -> None:
        self.robot, self.root = robot, root
        self.model, self.data = robot.model, robot.model.createData()
        self.geometry, self.geometry_data = geometry, pin.GeometryData(geometry)
        self.drawn: list[tuple[int, str, FloatArray]] = []  # (geometry id, meshcat path, intrinsic transform)
        for gid, obj in enumerate(geometry.geometryObjects):
            shape = _shape(obj)
            if shape is None:
                continue
            colour, opacity = _colour(np.asarray(obj.meshColor, dtype=float))
            material = mg.MeshLambertMaterial(color=colour, opacity=opacity, transparent=opacity < 1.0)
            path = f"{root}/visuals/{obj.name}"
            vis[path].set_object(shape[0], material)
            self.drawn.append((gid, path, shape[1]))

    def placements(self, q_rad: FloatArray) -> list[tuple[str, FloatArray]]:
        """The meshcat path and the world transforms (m, 4, 4) of every drawn object at the joint angles ``q_rad``
        (m, n) [rad]: what :meth:`pose` sends at each of them, computed as it does."""
        out = [np.empty((len(q_rad), 4, 4)) for _ in self.drawn]
        for frame, q in enumerate(q_rad):
            pin.forwardKinematics(self.model, self.data, self.robot.config(np.asarray(q, dtype=float)))
            pin.updateGeometryPlacements(self.model, self.data, self.geometry, self.geometry_data)
            placements = self.geometry_data.oMg
            for matrices, (gid, _, intrinsic) in zip(out, self.drawn, strict=True):
                matrices[frame] = placements[gid].homogeneous @ intrinsic
        return [(path, matrices) for matrices, (_, path, _) in zip(out, self.drawn, strict=True)]

    def pose(self, target: Any, q_rad: FloatArray) -> None:
        """Place every drawn object at the joint angles ``q_rad`` [rad], writing through ``target`` (a
        visualizer or an animation frame)."""
        for path, matrices in self.placements(np.asarray(q_rad, dtype=float)[None]):
            target[path].set_transform(matrices[0])
