"""The paper's RBF period in one compiled call where nothing else is asked of it (:mod:`.period_kernels`).

:class:`rbfcontrol.sim.loop.ClosedLoop` takes this path where :func:`rbfcontrol.sim.engine.declaration.period_gap`, the
engine's declaration, finds nothing the period lacks: the controller
:class:`~rbfcontrol.control.controllers.RBFAdaptiveController` with eq. (23) alone (no prediction law, no
σ-modification, dead zone or projection), without a payload, a posture task, a sensor model or a controller that
needs the true matrices in the loop: the paper's scenario and the sweeps over its gains. Any of those takes
the general path, one Python call per step. Both run the same kernels in the same order and give the same log
to rounding (J q̇ and Jᵀ F_x are BLAS products on the general path, plain sums here: 4.4e-16 m in x over the
paper's 10 s; ``tests/test_fused.py`` checks every logged array, and that each excluded option takes the
general path).

With the compiled plant (:mod:`.native_plant`) and no observer, :meth:`FusedPeriod.periods` runs whole
stretches of periods, the plant's steps included, in one compiled call (:func:`stretch_end` says where a stretch
ends); otherwise :meth:`FusedPeriod.control` runs one period's control half and the loop steps the plant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ...control import step_layout as pk
from ...control.controllers import Controller, RBFAdaptiveController
from ...control.environment import Wall
from ...control.torque import TaskSpaceTorque
from ...model.operational import check_jacobian
from ...model.robot import Robot
from ..guards import MAX_ERROR_M, MAX_JOINT_RATE_RAD_S, MAX_WEIGHT_NORM, Diverged, guard
from ..plant import ForceSensor, Payload
from .native_plant import NativeStep

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
class LoopParts(Protocol):
    """What the fused period reads of its :class:`rbfcontrol.sim.loop.ClosedLoop` (when it is built)."""

    robot: Robot
    ctrl: Controller
    wall: Wall | None
    sensor: ForceSensor
    payload: Payload | None
    true_in_loop: bool
    log_true: bool

    @property
    def config(self) -> Callable[[FloatArray], FloatArray] | None: ...  # angles -> Pinocchio's configuration

    dt: float  # [s]
    steps: int
    torque: TaskSpaceTorque  # the impedance model's coefficients, discretization and state at t = 0
    ref_x: FloatArray  # (steps + 1, 3) x_c [m], ẋ_c [m/s], ẍ_c [m/s²]
    ref_v: FloatArray
    ref_a: FloatArray


def stretch_end(k: int, steps: int, progress_every: int, snapshot_every: int) -> int:
    """The end of the stretch of periods from ``k`` that :meth:`FusedPeriod.periods` runs in one call: before the
    next period after which the loop reports progress (k ≡ 0 mod ``progress_every``) is done, before the next
    weight snapshot (at k ≡ 0 mod ``snapshot_every``, 0: none), at the end."""
    end = min(steps, k + 1 + (-k) % progress_every)
    return min(end, k + snapshot_every - k % snapshot_every) if snapshot_every else end


class FusedPeriod:
    """The buffers of one loop's fused period, and the period itself (:meth:`control`)."""

    def __init__(self, loop: LoopParts) -> None:
        ctrl = loop.ctrl
        assert isinstance(ctrl, RBFAdaptiveController)
        from ...control.torque_step import step_advance  # the kernels load with the first loop, not the package
        from .period_kernels import rbf_period, rbf_periods

        self._period, self._advance, self._periods = rbf_period, step_advance, rbf_periods
        net, wall, ts = ctrl.networks, loop.wall, loop.torque
        # the controller's compiled step's buffer, its state and scalars already in it: the wall and the guards added
        layout = ts.layout
        assert layout is not None, "the fused period runs the controller's compiled step (TaskSpaceTorque.compiled)"
        buf, n = layout.buf, loop.robot.n
        self.ix, self.buf, self._view = layout.ix, buf, layout.view
        limits = {pk.P_WALL_K: wall.stiffness_n_m if wall is not None else 0.0,
                  pk.P_WALL_POS: wall.position_m if wall is not None else 0.0, pk.P_MAX_WEIGHT: MAX_WEIGHT_NORM,
                  pk.P_MAX_RATE_SQ: MAX_JOINT_RATE_RAD_S**2, pk.P_MAX_ERROR_SQ: MAX_ERROR_M**2}
        for index, value in limits.items():
            buf[index] = value
        if wall is not None:
            self._view("normal")[:] = wall.normal_array
        #: the state at t_k after control(k), as ClosedLoop keeps it (the observer's x, x_d, F_e)
        self.x, self.x_d, self.f_e = self._view("x"), self._view("x_d"), self._view("f_true")
        self.tau = self._view("tau")
        self.rows = np.full((loop.steps, layout.row_width), np.nan)
        self.mats = np.full((loop.steps, 21), np.nan)
        self.rates, self.ref = ts.rates, ts.ref
        learned = ctrl.learned_matrices()
        assert learned is not None
        self.net, self.ctrl, self.learned = net, ctrl, learned
        self.c_form, self.log_true = 0 if net.c_form == "z" else 1, int(loop.log_true)
        self.model, self.data, self.fid, self.config = loop.robot.model, loop.robot.data, loop.robot.ee_id, loop.config
        self.tip = loop.robot.data.oMf[self.fid].translation  # a view, which computeFrameJacobian updates
        self.robot = loop.robot
        self.jac_f, self.tip_c = np.zeros((6, n), order="F"), np.zeros(3)  # the compiled plant's J and x

    def periods(self, k0: int, k1: int, q: FloatArray, dq: FloatArray, plant: NativeStep, h: float,
                substeps: int) -> int:
        """Periods k0 .. k1 − 1 whole in one compiled call, the compiled plant's steps included (``q``, ``dq``
        updated in place): returns k1, or the period where one stopped, nothing of it advanced (the caller runs
        it again through :meth:`control`, which says why). Raises RuntimeError if the compiled plant failed."""
        plant.kinematics(q, self.jac_f, self.tip_c)
        self.buf[pk.P_MAX_COND] = self.robot.max_condition  # at each stretch (the general path: each period)
        net, (d_hat, c_hat, g_hat) = self.net, self.learned
        layer_q, layer_c = net.d.layer, net.c.layer
        step_fn, kinematics_fn, handle = plant.addresses
        k = self._periods(k0, k1, step_fn, kinematics_fn, handle, h, substeps, plant.integrator, self.buf, self.ix, q,
                          dq, self.jac_f, self.tip_c, self.ref, layer_q.centres, layer_q.neg_half_inv_b2,
                          layer_c.centres, layer_c.neg_half_inv_b2, net.flat, self.rates, d_hat, c_hat, g_hat,
                          self.rows, self.mats, self.c_form, self.log_true)
        if self.buf[pk.P_STATUS] == pk.PLANT_FAILED:
            raise RuntimeError(f"the compiled plant failed at t = {k * self.buf[pk.P_DT]:.3f} s (a C++ exception)")
        return int(k)

    def control(self, k: int, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Period ``k`` at (q [rad], q̇ [rad/s]) up to the plant: returns τ [N m] (a view, overwritten by the next
        period). Raises SingularityError or Diverged as :meth:`ClosedLoop.control` does."""
        jac = pin.computeFrameJacobian(self.model, self.data, q if self.config is None else self.config(q), self.fid,
                                       _LWA)
        net, (d_hat, c_hat, g_hat) = self.net, self.learned
        layer_q, layer_c = net.d.layer, net.c.layer
        self.buf[pk.P_MAX_COND] = self.robot.max_condition  # read at each period, as the general path does
        args = (self.buf, self.ix, q, dq, jac, self.tip, self.ref, layer_q.centres, layer_q.neg_half_inv_b2,
                layer_c.centres, layer_c.neg_half_inv_b2, net.flat, self.rates, d_hat, c_hat, g_hat, self.rows,
                self.mats, self.c_form, self.log_true)
        status = self._period(k, 0, *args)
        if status == pk.SINGULAR_BOUND:  # the cheap bound failed: the SVD decides, as check_jacobian does
            check_jacobian(jac[:3], self.robot.max_condition)
            status = self._period(k, 1, *args)
        if status == pk.WEIGHTS_RAN_AWAY:
            wnorm = self.buf[pk.P_WEIGHT_NORM]
            raise Diverged(f"the adaptive weights' norm reached {wnorm:.3g} (bound {MAX_WEIGHT_NORM:g})")
        if status == pk.STATE_RAN_AWAY:  # guard names the quantity; where it finds none, the period goes on
            guard(q, dq, self.x, self.x_d, self._view("f_x"))
            self._advance(self.buf, self.ix, net.flat, self.rates)
        return self.tau

    def log(self, done: int) -> dict[str, FloatArray]:
        """The logged rows of the first ``done`` periods, by name (as ClosedLoop's log)."""
        out = {}
        for slot, name in enumerate(pk.ROW_COLUMNS, start=pk.C_X_D):
            start, stop = int(self.ix[slot]), int(self.ix[slot + 1])
            block = self.rows[:done, start:stop]
            out[name] = block[:, 0].copy() if name == "weight_norm" else np.ascontiguousarray(block)
        return out

    def learned_log(self, done: int) -> dict[str, FloatArray]:
        """The learned D̂_x, Ĉ_x (done, 3, 3) and Ĝ_x (done, 3) of the first ``done`` periods."""
        mats = self.mats[:done]
        return {"Dx_hat": mats[:, :9].reshape(done, 3, 3), "Cx_hat": mats[:, 9:18].reshape(done, 3, 3),
                "Gx_hat": np.ascontiguousarray(mats[:, 18:])}
