"""The learned model as an object and a file (``model.npz`` of every rbf run): D̂_x, Ĉ_x, Ĝ_x evaluable at any
state, saved at the end of a run and loaded as a warm start (``controller.rbf.initial = "file"``).

The file holds the GL form of eqs. (10)-(15): ``centres_q`` (l_q, n) [rad], ``widths_q`` (l_q,) [rad],
``centres_z`` (l_z, 2n) [rad, rad/s], ``widths_z`` (l_z,), ``W_D`` (3, 3, l_q) [kg], ``W_C`` (3, 3, l_z) [kg/s],
``W_G`` (3, l_q) [N], and ``meta`` (a JSON string: robot name, number of joints, end-effector frame, the
form of Ĉ_x, its ``format_version``). With ξ_l(u) = exp(-‖u - c_l‖² / (2 b_l²)):
``D̂_x[k, j] = Σ_l W_D[k, j, l] ξ_l(q)``, ``Ĉ_x[k, j] = Σ_l W_C[k, j, l] ξ_l([q; q̇])``,
``Ĝ_x[k] = Σ_l W_G[k, l] ξ_l(q)``. The form of Ĉ_x linear in q̇ (``meta["c_form"] = "linear_dq"``) adds
``centres_c`` (l_c, n) [rad], ``widths_c`` (l_c,) [rad] and ``W_Cq`` (3, 3, n, l_c) [kg/rad]:
``Ĉ_x[k, j] = Σ_i q̇_i Σ_l W_Cq[k, j, i, l] ξ_l(q)``; its z arrays are then empty (l_z = 0).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import files
from ..errors import InputError, ModelFileError
from .networks import C_FORMS, RBFNetworks
from .parameter_file import FORMAT as PARAMETERS_FORMAT
from .rbf import GaussianLayer

FloatArray = npt.NDArray[np.float64]
FORMAT = "rbfcontrol learned model 1"
MAX_FILE_BYTES = 256 * 2**20  # [B] a model file larger than this is refused


@dataclass
class LearnedModel:
    """The networks of an rbf controller and the arm they were learned on (``robot``, ``n``, ``ee_frame``)."""

    networks: RBFNetworks
    robot: str
    n: int
    ee_frame: str

    def matrices(self, q_rad: npt.ArrayLike, dq_rad_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(D̂_x [kg], Ĉ_x [kg/s], Ĝ_x [N]) at the joint state (q [rad], q̇ [rad/s]); stacked for (N, n) states."""
        return self.networks.matrices(q_rad, dq_rad_s)

    def meta(self) -> dict[str, Any]:
        return {"format": FORMAT, "format_version": files.FORMAT_VERSIONS["model.npz"], "robot": self.robot,
                "n_joints": self.n, "ee_frame": self.ee_frame,
                "c_form": self.networks.c_form}

    def arrays(self) -> dict[str, Any]:
        """The file's arrays (module docstring)."""
        net, n = self.networks, self.n
        wd, wc, wg = net.split(net.flat)
        out: dict[str, Any] = {"centres_q": net.d.layer.centres, "widths_q": net.d.layer.widths, "W_D": wd, "W_G": wg,
                               "meta": np.array(json.dumps(self.meta(), sort_keys=True))}
        if net.c_form == "z":
            out.update(centres_z=net.c.layer.centres, widths_z=net.c.layer.widths, W_C=wc)
        else:
            lc = net.c.layer.size
            out.update(centres_z=np.zeros((0, 2 * n)), widths_z=np.zeros(0), W_C=np.zeros((3, 3, 0)),
                       centres_c=net.c.layer.centres, widths_c=net.c.layer.widths, W_Cq=wc.reshape(3, 3, n, lc))
        return out

    def save(self, path: str | Path) -> Path:
        """Write the model file (``model.npz``); return its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **self.arrays())
        return path

    @classmethod
    def load(cls, path: str | Path, *, source: str | None = None) -> LearnedModel:
        """Read a model file; every array is checked against the format (shapes, finite numbers)."""
        path = Path(path)
        where = source or str(path)
        arrays = _read(path, where)
        try:
            meta = json.loads(str(arrays.pop("meta")))
        except (KeyError, ValueError, RecursionError) as err:  # RecursionError: JSON nested too deeply
            raise ModelFileError("has no JSON 'meta' (not a model.npz of rbfcontrol?)", source=where) from err
        if isinstance(meta, dict):
            files.check_format_version(meta, "model.npz", source=where, error=ModelFileError)
        if isinstance(meta, dict) and meta.get("format") == PARAMETERS_FORMAT:
            raise ModelFileError("is a parametric controller's model (theta), not networks: controller.theta_file "
                                 "reads it", source=where)
        if not isinstance(meta, dict) or meta.get("format") != FORMAT or meta.get("c_form") not in C_FORMS:
            raise ModelFileError(f"'meta' does not name the format {FORMAT!r} and a Ĉ_x form", source=where)
        n = meta.get("n_joints")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ModelFileError(f"'meta' names no joint count, got {n!r}", source=where)
        c_form = str(meta["c_form"])
        need = ["centres_q", "widths_q", "W_D", "W_G"] + (["centres_z", "widths_z", "W_C"] if c_form == "z"
                                                         else ["centres_c", "widths_c", "W_Cq"])
        missing = [k for k in need if k not in arrays]
        if missing:
            raise ModelFileError(f"lacks {', '.join(missing)}", source=where)
        for key in need:
            if arrays[key].dtype.kind != "f" or not np.all(np.isfinite(arrays[key])):
                raise ModelFileError(f"'{key}' must hold finite floats", source=where)
        try:
            layer_q = GaussianLayer(arrays["centres_q"], arrays["widths_q"])
            if c_form == "z":
                layer_c, wc = GaussianLayer(arrays["centres_z"], arrays["widths_z"]), arrays["W_C"]
            else:
                layer_c = GaussianLayer(arrays["centres_c"], arrays["widths_c"])
                wc = arrays["W_Cq"].reshape(3, 3, -1)
            networks = RBFNetworks(layer_q, layer_c, c_form=c_form)
            for view, value in zip(networks.split(networks.flat), (arrays["W_D"], wc, arrays["W_G"]), strict=True):
                if value.shape != view.shape:
                    raise ModelFileError(f"weights of shape {value.shape} do not fit layers that want {view.shape}",
                                         source=where)
                view[...] = value
        except (InputError, ValueError) as err:
            if isinstance(err, ModelFileError):
                raise
            raise ModelFileError(f"its layers or weights are inconsistent ({err})", source=where) from err
        if layer_q.dim != n:
            raise ModelFileError(f"'centres_q' has {layer_q.dim} columns, 'meta' says {n} joints", source=where)
        return cls(networks, str(meta.get("robot", "")), n, str(meta.get("ee_frame", "")))

    def check_fits(self, robot: str, n: int, ee_frame: str, *, source: str) -> None:
        """Refuse a model of another arm (name, joint count, end-effector frame)."""
        if (self.robot, self.n, self.ee_frame) != (robot, n, ee_frame):
            raise ModelFileError(f"is a model of {self.robot!r} ({self.n} joints, frame {self.ee_frame!r}), not of "
                                 f"{robot!r} ({n} joints, frame {ee_frame!r})", source=source)


def _read(path: Path, where: str) -> dict[str, np.ndarray]:
    """The arrays of a model file, through the package's one way in for files (no pickles, bounded size)."""
    return files.read_npz(path, error=ModelFileError, what="model file", max_bytes=MAX_FILE_BYTES, source=where)
