"""The true D_x, C_x, G_x of the learned-vs-true log, computed after the run at every logged state
(:func:`true_after_run`): the loop computes them itself only where its control law needs them
(:class:`rbfcontrol.sim.loop.ClosedLoop`).
"""

from __future__ import annotations

from collections.abc import Callable, Collection
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..errors import SingularityError
from ..model.operational import check_conditioning
from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
BLOCK_STATES = 65536  # states whose matrices are computed together (bounds the scratch, ~20 MB on 3 joints)
#: the learned and true matrices the log holds per step: their shapes after the step's axis
MATRIX_SHAPES = {"Dx": (3, 3), "Cx": (3, 3), "Dx_hat": (3, 3), "Cx_hat": (3, 3), "Gx": (3,), "Gx_hat": (3,)}


def nan_matrices(steps: int, *, skip: Collection[str] = ()) -> dict[str, FloatArray]:
    """NaN arrays (steps, ...) of each matrix the log holds per step (:data:`MATRIX_SHAPES`) not in ``skip``."""
    return {key: np.full((steps, *shape), np.nan) for key, shape in MATRIX_SHAPES.items() if key not in skip}


def learned_errors(mats: dict[str, FloatArray]) -> dict[str, FloatArray]:
    """Per step, ``err_*`` = ‖learned − true‖_F and ``rel_err_*`` = that / ‖true‖_F of D_x, C_x, G_x (NaN where
    nothing is learned), from the learned (``Dx_hat`` ...) and true (``Dx`` ...) matrices of each step."""
    out = {}
    for name in ("Dx", "Cx", "Gx"):
        axes = (1, 2) if name != "Gx" else (1,)
        out[f"err_{name}"] = np.sqrt(np.sum((mats[f"{name}_hat"] - mats[name]) ** 2, axis=axes))
        out[f"rel_err_{name}"] = out[f"err_{name}"] / np.maximum(np.sqrt(np.sum(mats[name] ** 2, axis=axes)), 1e-12)
    return out


def true_after_run(robot: Robot, config: Callable[[FloatArray], FloatArray] | None, q_log: FloatArray,
                   dq_log: FloatArray, mats: dict[str, FloatArray], *, inertia_before_payload: Any = None,
                   payload_step: int = -1) -> None:
    """Pinocchio's D_x, C_x, G_x at every logged state into ``mats["Dx"]``, ``["Cx"]``, ``["Gx"]`` (left NaN
    where J is too ill-conditioned for them). ``config`` maps joint angles to Pinocchio's configuration (None:
    the same); ``inertia_before_payload``: the carrying body's inertia before a payload attached at
    ``payload_step``, if one was (the plant as it was at each step).

    On a serial chain of revolute joints whose model the run did not change, in blocks of states
    (:class:`rbfcontrol.model.true_matrices.TrueMatrices`: the same matrices to round-off, 2-3× faster); otherwise
    state by state, the calls the loop would have made."""
    if inertia_before_payload is None and config is None:
        from ..model.chain import Chain  # compiled kernels: loaded by the run that uses them

        chain = Chain.of(robot.model, robot.ee_id)
        if chain is not None:
            _in_blocks(robot, chain, q_log, dq_log, mats)
            return
    model, data, fid = robot.model, robot.data, robot.ee_id
    joint = model.frames[fid].parentJoint
    before, after = inertia_before_payload, model.inertias[joint].copy()
    for k, (q, dq) in enumerate(zip(q_log, dq_log, strict=True)):
        if before is not None and k in (0, payload_step):  # the plant as it was at step k
            model.inertias[joint] = before if k < payload_step else after
        jac = pin.computeFrameJacobian(model, data, q if config is None else config(q), fid, _LWA)[:3]
        try:
            ops = robot.operational_space_unchecked(q, dq, jac)
        except SingularityError:
            continue
        mats["Dx"][k], mats["Cx"][k], mats["Gx"][k] = ops.lam, ops.mu, ops.p
    model.inertias[joint] = after


def _in_blocks(robot: Robot, chain: Any, q_log: FloatArray, dq_log: FloatArray, mats: dict[str, FloatArray]) -> None:
    """:func:`true_after_run` by :class:`TrueMatrices`, BLOCK_STATES states at a time, with the loop's singularity
    rule: a state is kept when the kernel's bound proves cond(J) within ``robot.max_condition``, or else the
    SVD does."""
    from ..model.true_matrices import TrueMatrices

    truth = TrueMatrices(robot, chain)
    for start in range(0, len(q_log), BLOCK_STATES):
        part = slice(start, start + BLOCK_STATES)
        lam, mu, p, bound = truth.workspace(q_log[part], dq_log[part])
        keep = bound <= robot.max_condition
        for k in np.flatnonzero(~keep & np.isfinite(bound)):  # the bound does not prove it: ask the SVD
            _, jac, _ = chain.kinematics(q_log[start + k:start + k + 1])
            try:
                check_conditioning(jac[0], float(bound[k]), robot.max_condition)
            except SingularityError:
                continue
            keep[k] = True
        for name, values in (("Dx", lam), ("Cx", mu), ("Gx", p)):
            mats[name][part][keep] = values[keep]
