"""The parametric controller's learned model as a file: ``model.npz`` of a parametric run, and its warm start
(``controller.theta_initial = "file"``, ``controller.theta_file``).

The file holds θ̂ at the end of the run: ``theta`` (bodies, 10), each moving body's inertial parameters in
Pinocchio's ``toDynamicParameters`` order (m [kg], m c [kg m], I_xx, I_xy, I_yy, I_xz, I_yz, I_zz [kg m²] about
the body frame's origin); with friction columns ``friction`` (n, 2), each joint's viscous b [N m s/rad] and Coulomb
f_c [N m] coefficients; and ``meta`` (a JSON string: robot name, joint count, end-effector frame, ``parameters``,
the Coulomb column's v [rad/s], its ``format_version``). ``meta["parameters"]`` is ``"bodies"``, or ``"base"`` for
a controller that adapted the base parameters: those are stored as a full θ with the same dynamics (the base
combinations in their columns, zero elsewhere: :meth:`rbfcontrol.model.regressor.BaseParameters.expand`), which is
no physical arm's θ. D_x, C_x, G_x follow from θ through Pinocchio's regressor on the arm
(:meth:`rbfcontrol.control.parametric.ParameterModel.of`, with the held-out protocol's ``matrices``). The rbf
networks' file is :mod:`.learned_model`'s; each reader refuses the other's file by its ``meta["format"]``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from .. import files
from ..errors import ModelFileError
from ..model.regressor import PER_BODY

if TYPE_CHECKING:
    from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]
FORMAT = "rbfcontrol learned parameters 1"
PARAMETERS = ("bodies", "base")
MAX_FILE_BYTES = 16 * 2**20  # [B] θ of a 100-body arm is 8 kB: a larger file is not one of these


@dataclass
class LearnedParameters:
    """θ̂ of a parametric controller and the arm it was learned on (module docstring)."""

    theta: FloatArray  #: (bodies, 10)
    friction: FloatArray | None  #: (n, 2): b [N m s/rad], f_c [N m] per joint, or None
    robot: str
    n: int
    ee_frame: str
    parameters: str = "bodies"
    friction_velocity_rad_s: float | None = None  #: v of the Coulomb column tanh(q̇ / v)

    def meta(self) -> dict[str, Any]:
        return {"format": FORMAT, "format_version": files.FORMAT_VERSIONS["model.npz"], "robot": self.robot,
                "n_joints": self.n, "ee_frame": self.ee_frame, "parameters": self.parameters,
                "friction_velocity_rad_s": self.friction_velocity_rad_s}

    def save(self, path: str | Path) -> Path:
        """Write the model file; return its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, Any] = {"theta": self.theta, "meta": np.array(json.dumps(self.meta(), sort_keys=True))}
        if self.friction is not None:
            arrays["friction"] = self.friction
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path, *, source: str | None = None) -> LearnedParameters:
        """Read a parametric model file; its arrays are checked against the format (shapes, finite floats)."""
        where = source or str(path)
        arrays = files.read_npz(path, error=ModelFileError, what="model file", max_bytes=MAX_FILE_BYTES, source=where)
        try:
            meta = json.loads(str(arrays.pop("meta")))
        except (KeyError, ValueError, RecursionError) as err:
            raise ModelFileError("has no JSON 'meta' (not a model.npz of rbfcontrol?)", source=where) from err
        if not isinstance(meta, dict):
            raise ModelFileError("its 'meta' is not a JSON object", source=where)
        files.check_format_version(meta, "model.npz", source=where, error=ModelFileError)
        if meta.get("format") != FORMAT:
            hint = " (the rbf networks' model: controller.rbf.weights reads it)" if "c_form" in meta else ""
            raise ModelFileError(f"is not a parametric model: 'meta' names {meta.get('format')!r}, not "
                                 f"{FORMAT!r}{hint}", source=where)
        n, parameters = meta.get("n_joints"), meta.get("parameters", "bodies")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1 or parameters not in PARAMETERS:
            raise ModelFileError(f"'meta' needs n_joints >= 1 and parameters in {PARAMETERS}, got {n!r}, "
                                 f"{parameters!r}", source=where)
        theta, friction = arrays.get("theta"), arrays.get("friction")
        for key, value, width in (("theta", theta, PER_BODY), ("friction", friction, 2)):
            if value is None and key == "friction":
                continue
            if value is None or value.dtype.kind != "f" or value.ndim != 2 or value.shape[1] != width \
                    or not np.all(np.isfinite(value)):
                raise ModelFileError(f"'{key}' must be a (rows, {width}) array of finite floats, got "
                                     f"{None if value is None else (value.dtype.str, value.shape)}", source=where)
        assert theta is not None
        if friction is not None and friction.shape[0] != n:
            raise ModelFileError(f"'friction' has {friction.shape[0]} rows, 'meta' says {n} joints", source=where)
        velocity = meta.get("friction_velocity_rad_s")
        return cls(np.array(theta, dtype=float), None if friction is None else np.array(friction, dtype=float),
                   str(meta.get("robot", "")), n, str(meta.get("ee_frame", "")), str(parameters),
                   float(velocity) if isinstance(velocity, int | float) else None)

    def check_fits(self, robot: Robot, *, source: str) -> None:
        """Refuse θ of another arm: its name, joint count, end-effector frame, or a ``theta`` whose rows are not
        the arm's moving bodies."""
        bodies = robot.model.njoints - 1
        if (self.robot, self.n, self.ee_frame) != (robot.name, robot.n, robot.ee_frame):
            raise ModelFileError(f"is a model of {self.robot!r} ({self.n} joints, frame {self.ee_frame!r}), not of "
                                 f"{robot.name!r} ({robot.n} joints, frame {robot.ee_frame!r})", source=source)
        if self.theta.shape != (bodies, PER_BODY):
            raise ModelFileError(f"'theta' has shape {self.theta.shape}; the arm's {bodies} moving bodies need "
                                 f"({bodies}, {PER_BODY})", source=source)
