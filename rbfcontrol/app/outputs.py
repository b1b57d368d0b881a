"""Writing a run to disk: ``log.npz`` and ``metrics.json`` (``docs/outputs.md`` lists every file and array).

``log.npz`` holds one row per control step: ``t`` (N,), ``x_c``, ``x_d``, ``x``, ``F_e``, ``F_x`` (N, 3),
``q``, ``dq``, ``tau`` (N, n), ``err_Dx``, ``err_Cx``, ``err_Gx`` (N,) (Frobenius norm of learned minus
true, NaN where the controller learns none) and ``meta`` (a JSON string). Beyond the contract it also
holds ``rel_err_Gx``, ``weight_norm`` (N,) and the true and learned matrices ``Dx``, ``Cx``, ``Gx``,
``Dx_hat``, ``Cx_hat``, ``Gx_hat`` so that what the networks learn can be studied after the run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..files import FORMAT_VERSIONS
from ..scenario.simulation import Result


def write_log(result: Result, out_dir: Path) -> Path:
    """Write ``out_dir/log.npz``; return its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "log.npz"
    meta = dict(result.meta, stopped=result.stopped, format_version=FORMAT_VERSIONS["log.npz"])
    arrays: dict[str, Any] = {**result.log, **result.matrices, "meta": np.array(json.dumps(meta, sort_keys=True))}
    np.savez(path, **arrays)  # uncompressed: 25× faster to write than compressed, for 25 % more bytes
    return path


def write_metrics(result: Result, out_dir: Path) -> Path:
    """Write ``out_dir/metrics.json`` (NaN as null); return its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "metrics.json"
    payload = dict(result.metrics, controller=result.controller, scenario=result.scenario.name,
                   stopped=result.stopped, seed=result.meta.get("seed"), versions=result.meta.get("versions"))
    path.write_text(json.dumps(_clean(payload), indent=2, sort_keys=True) + "\n")
    return path


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    return value
