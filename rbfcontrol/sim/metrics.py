"""The metrics of a run (``metrics.json``, docs/outputs.md) from its log arrays."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from ..control.environment import Wall

FloatArray = npt.NDArray[np.float64]
LAST_WINDOW_S = 2.0  #: [s] the window of the "last 2 s" metrics


def compute_metrics(log: dict[str, FloatArray], dt_s: float, wall_seconds: float, wall: Wall | None = None
                    ) -> dict[str, Any]:
    """The metrics of ``metrics.json`` (docs/outputs.md) from a log. NaN (nothing learned) becomes None in JSON.

    ``rms_force_error_N`` compares F_e with the ideal impedance force, the force the wall would exert if
    the tip were exactly on the impedance trajectory: ``K_e max(n · x_d - p, 0) n``."""
    steps = len(log["t"])
    flags = np.asarray(log.get("drive_flags", np.zeros(steps)), dtype=np.int64)  # 1: clipped, 2: rate-limited
    imp_err = np.linalg.norm(log["x_d"] - log["x"], axis=1) if steps else np.zeros(0)
    ref_err = np.linalg.norm(log["x_c"] - log["x"], axis=1) if steps else np.zeros(0)
    force = np.linalg.norm(log["F_e"], axis=1) if steps else np.zeros(0)
    last = log["t"] >= (log["t"][-1] - LAST_WINDOW_S) if steps else np.zeros(0, dtype=bool)

    def rms(a: FloatArray) -> float:
        return float(np.sqrt(np.mean(a**2))) if a.size else math.nan

    chatter = float(np.sum(np.linalg.norm(np.diff(log["F_x"], axis=0), axis=1)) / (steps * dt_s)) \
        if steps > 1 else math.nan
    if wall is not None and steps:
        depth = np.maximum(log["x_d"] @ wall.normal_array - wall.position_m, 0.0)
        ideal = wall.stiffness_n_m * depth[:, None] * wall.normal_array
        force_err = rms(np.linalg.norm(log["F_e"] - ideal, axis=1))
    else:
        force_err = math.nan
    metrics = {
        "rms_impedance_error_m": rms(imp_err),
        "rms_force_error_N": force_err,
        "max_impedance_error_m": float(imp_err.max()) if steps else math.nan,
        "rms_reference_error_m": rms(ref_err),
        "rms_impedance_error_last_2s_m": rms(imp_err[last]),
        "peak_force_N": float(force.max()) if steps else math.nan,
        "final_rel_err_Gx": float(log["rel_err_Gx"][-1]) if steps else math.nan,
        # the final value is one instant; the mean over the last 2 s says how well Ĝ_x holds
        "mean_rel_err_Gx_last_2s": float(np.mean(log["rel_err_Gx"][last])) if steps else math.nan,
        "final_err_Dx": float(log["err_Dx"][-1]) if steps else math.nan,
        "final_err_Cx": float(log["err_Cx"][-1]) if steps else math.nan,
        "chattering_N_per_s": chatter,
        # a redundant arm's null space against the posture task's equilibrium (NaN on 3 joints)
        "rms_posture_error_rad": rms(log["posture_error_rad"]) if "posture_error_rad" in log else math.nan,
        # the drives (sim/actuator.py): the share of periods with a joint at its torque limit, or rate-limited
        "saturated_fraction": float(np.mean(flags % 2 == 1)) if steps else math.nan,
        "rate_limited_fraction": float(np.mean(flags // 2 % 2 == 1)) if steps else math.nan,
        "steps": steps,
        "sim_seconds": steps * dt_s,
        "wall_seconds": wall_seconds,
    }
    return {k: (None if isinstance(val, float) and not math.isfinite(val) else val) for k, val in metrics.items()}
