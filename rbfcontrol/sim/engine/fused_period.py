"""A period of the closed loop in one compiled call where the engine's declaration covers it (:mod:`.period_kernels`).

:class:`rbfcontrol.sim.loop.ClosedLoop` takes this path where :func:`rbfcontrol.sim.engine.declaration.period_gap`
finds nothing the period lacks: the controllers pd, exact, nominal and rbf (with any of its adaptive laws and any of
σ-modification, the dead zone and projection) and parametric (its laws, friction columns and base parameters:
:mod:`.parametric_period`), the force sensor's noise and dropout, a payload and a redundant
arm's posture task. The controller's part is the controller's own compiled step
(:mod:`rbfcontrol.control.torque_step`), on its buffer; exact and parametric read D, C, G and J̇ (parametric also
Y_SL: rbf_plant_regressor), the posture task D and G, from a C++ copy of the controller's arm (``plant_step.cpp``:
rbf_plant_dynamics), rebuilt when a payload changes it. The general path, one Python call per step, runs the same
kernels in the same order and gives the same log to rounding (J q̇ and Jᵀ F_x are BLAS products on the general
path, plain sums here: 4.4e-16 m in x over the paper's 10 s; ``tests/test_fused.py`` and ``tests/test_engine.py``
check every logged array).

With the compiled plant (:mod:`.native_plant`) and no observer, :meth:`FusedPeriod.periods` runs whole
stretches of periods, the plant's steps included, in one compiled call (:func:`stretch_end` says where a stretch
ends: before a progress call, a weight snapshot or the payload's period); otherwise :meth:`FusedPeriod.control`
runs one period's control half and the loop steps the plant.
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
from ...control.parametric import ParametricController
from ...control.torque import TaskSpaceTorque
from ...model.robot import Robot
from ..actuator import Actuator, Drives, velocity_reflex
from ..encoder import JointSensors
from ..guards import MAX_ERROR_M, MAX_JOINT_RATE_RAD_S, MAX_WEIGHT_NORM, Diverged, guard
from ..plant import ForceSensor, Payload
from .native_plant import NativeStep, model_gap

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class LoopParts(Protocol):
    """What the fused period reads of its :class:`rbfcontrol.sim.loop.ClosedLoop` (when it is built)."""

    robot: Robot
    truth: Robot  # the plant's arm
    plant: object  # its plant (a MuJoCo plant's C++ step may measure F_e: compiled_step.contact_addresses)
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
    drives: Drives  # between τ_cmd and the plant
    actuator: Actuator | None  # their state on the general path (None: they pass the command as it is)
    velocity_max: FloatArray  # [rad/s] the reflex's limit per joint
    sensors: JointSensors | None  # what the controller reads of q, q̇ (None: the plant's state)
    torque: TaskSpaceTorque  # the controller's compiled step: its buffer, with the state at t = 0
    ref_x: FloatArray  # (steps + 1, 3) x_c [m], ẋ_c [m/s], ẍ_c [m/s²]
    ref_v: FloatArray
    ref_a: FloatArray


def stretch_end(k: int, steps: int, progress_every: int, snapshot_every: int, stop_at: int = -1) -> int:
    """The end of the stretch of periods from ``k`` that :meth:`FusedPeriod.periods` runs in one call: before the
    next period after which the loop reports progress (k ≡ 0 mod ``progress_every``) is done, before the next
    weight snapshot (at k ≡ 0 mod ``snapshot_every``, 0: none), before period ``stop_at`` (a payload's, which the
    loop runs alone; -1: none), at the end."""
    end = min(steps, k + 1 + (-k) % progress_every)
    if snapshot_every:
        end = min(end, k + snapshot_every - k % snapshot_every)
    return min(end, stop_at) if k < stop_at else end


def sensor_samples(sensor: ForceSensor, steps: int, dt_s: float) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """The force sensor's noise of every period it reads, (steps, 3) [N], drawn now from its generator in the order
    :meth:`ForceSensor.read` would draw it (none in a dropout), and 1 where period k is inside the dropout."""
    faults = sensor.faults
    t = np.arange(steps, dtype=float) * dt_s  # t_k as the loop computes it, k * dt
    window = faults.dropout_s
    dropped = ((window[0] <= t) & (t < window[1])).astype(np.int64) if window is not None else np.zeros(steps, np.int64)
    noise = np.zeros((steps, 3))
    if faults.noise_std_n > 0:  # one block of draws is the same stream as one draw of 3 a period
        noise[dropped == 0] = sensor.rng.normal(0.0, faults.noise_std_n, (int(np.count_nonzero(dropped == 0)), 3))
    return noise, dropped


class FusedPeriod:
    """The buffers of one loop's fused period, and the period itself (:meth:`control`)."""

    def __init__(self, loop: LoopParts) -> None:
        from ...control.torque_step import step_advance  # the kernels load with the first loop, not the package
        from .period_kernels import task_period, task_periods

        self._period, self._advance, self._periods = task_period, step_advance, task_periods
        wall, ts, sensor = loop.wall, loop.torque, loop.sensor
        # the controller's compiled step's buffer, its state and scalars already in it: the wall, the sensor and the
        # guards added
        layout = ts.layout
        assert layout is not None, "the fused period runs the controller's compiled step (TaskSpaceTorque.compiled)"
        buf, n = layout.buf, loop.robot.n
        self.ix, self.buf, self._view, self.layout = layout.ix, buf, layout.view, layout
        extra = {pk.P_WALL_K: wall.stiffness_n_m if wall is not None else 0.0,
                 pk.P_WALL_POS: wall.position_m if wall is not None else 0.0, pk.P_MAX_WEIGHT: MAX_WEIGHT_NORM,
                 pk.P_MAX_RATE_SQ: MAX_JOINT_RATE_RAD_S**2, pk.P_MAX_ERROR_SQ: MAX_ERROR_M**2,
                 pk.P_NOISE: sensor.faults.noise_std_n, pk.P_DROP_HOLD: float(sensor.faults.dropout_mode == "hold")}
        for index, value in extra.items():
            buf[index] = value
        if wall is not None:
            self._view("normal")[:] = wall.normal_array
        self._view("last")[:] = sensor.last
        self.noise, self.dropped = sensor_samples(sensor, loop.steps, loop.dt)
        drives = loop.drives  # the drives' limits, last applied τ, reflex and the delay's ring (sim/actuator.py)
        drive = loop.actuator or Actuator(drives, n, loop.dt)
        self.velocity_max = loop.velocity_max
        self.drive = np.vstack((drive.tau_max, drive.rate_dt, drive.last, self.velocity_max, drive.ring))
        buf[pk.P_DRIVES], buf[pk.P_REFLEX] = float(not drives.none), float(drives.reflex)
        sensors = loop.sensors  # the joint sensors' state and each period's noise (sim/encoder.py), or None
        self.encoder = sensors is not None
        self.enc = np.zeros((5, n))
        if sensors is not None:
            self.enc = np.vstack((sensors.resolution, sensors.prev_q, sensors.filtered, np.zeros((2, n)),
                                  sensors.noise))
            buf[pk.P_ALPHA], buf[pk.P_DIFFERENCE] = sensors.alpha, float(sensors.difference)
        self.jac_m, self.tip_m = np.zeros((6, n), order="F"), np.zeros(3)  # the controller's J and x at the reading
        buf[pk.P_ENCODER], buf[pk.P_ENCODER_K] = float(self.encoder), -1.0
        #: the state at t_k after control(k), as ClosedLoop keeps it (the observer's x, x_d, F_e)
        self.x, self.x_d, self.f_e = self._view("x"), self._view("x_d"), self._view("f_e")
        self.tau = self._view("tau")
        self.rows = np.full((loop.steps, layout.row_width), np.nan)
        self.mats = np.full((loop.steps, 42), np.nan)
        self.ts, self.robot, self.log_true = ts, loop.robot, int(loop.log_true)
        self.parametric = isinstance(ts.law, ParametricController)
        #: exact, parametric or the posture task: D, G (and for exact and parametric C, J̇) from the C++ model
        self.model_based = ts.needs_model or self.parametric
        self.truth = loop.truth  # the plant's arm
        #: exact (the oracle, on the plant's arm): its period's D_x, C_x, G_x are the log's true matrices
        self.truth_in_period = ts.law.needs_true_matrices and ts.robot is loop.truth
        #: the learned-vs-true log's true matrices after the run from a C++ copy of the plant's arm, in one compiled
        #: call that releases the GIL (3 µs a state on the paper's arm, where RNEA in blocks costs 6 µs and holds it),
        #: where it can be built and no payload changed the arm mid-run (sim/true_log.py then takes it as it was)
        self.logs_model = self.truth_in_period or bool(loop.log_true and loop.payload is None
                                                       and model_gap(loop.truth, True, False) is None)
        self._copies: dict[int, tuple[NativeStep, int]] = {}  # id(arm): its C++ copy and the arm's revision then
        self.model, self.data, self.fid, self.config = loop.robot.model, loop.robot.data, loop.robot.ee_id, loop.config
        self.tip = loop.robot.data.oMf[self.fid].translation  # a view, which computeFrameJacobian updates
        self.jac_f, self.tip_c = np.zeros((6, n), order="F"), np.zeros(3)  # the compiled plant's J and x
        #: where the plant's own contact measures F_e (MuJoCo's: rbf_mujoco_contact and its plant), else (0, 0)
        self.contact: tuple[int, int] = getattr(getattr(loop.plant, "compiled_step", None), "contact_addresses", (0, 0))

    def _dynamics(self) -> tuple[int, int, int, int]:
        """What a period passes for the model: :meth:`_model_addresses` of the controller's arm, or (0, 0) where the
        law needs no model, then parametric's regressor functions (or 0, 0)."""
        if not self.model_based:
            return 0, 0, 0, 0
        regressor = self._copy(self.ts.robot).regressor_addresses if self.parametric else (0, 0)
        return (*self._model_addresses(self.ts.robot), *regressor)

    def _copy(self, arm: Robot) -> NativeStep:
        """The C++ copy of ``arm`` as it is now (rebuilt after a payload)."""
        held = self._copies.get(id(arm))
        if held is None or held[1] != arm.model_revision:
            step = NativeStep.of(arm, None)
            if step is None:
                raise RuntimeError(f"the C++ model of {arm.name!r} cannot be built (the declaration's gap)")
            held = self._copies[id(arm)] = (step, arm.model_revision)
        return held[0]

    def _model_addresses(self, arm: Robot) -> tuple[int, int]:
        """The address of rbf_plant_dynamics and the C++ copy of ``arm``."""
        step = self._copy(arm)
        return step.dynamics_address, step.addresses[2]

    def _rest(self) -> tuple[object, ...]:
        """The arguments of a period after q, q̇, J and the tip."""
        ts = self.ts
        kinematics = (self._copy(ts.robot).addresses[1:]) if self.encoder or self.parametric else (0, 0)
        return (*ts.net_args[:-1], self.rows, self.mats, ts.net_args[-1], self.log_true, self.noise, self.dropped,
                self.drive, self.enc, self.jac_m, self.tip_m, *kinematics, *self._dynamics(), *self.contact)

    def periods(self, k0: int, k1: int, q: FloatArray, dq: FloatArray, plant: NativeStep, h: float,
                substeps: int) -> int:
        """Periods k0 .. k1 − 1 whole in one compiled call, the compiled plant's steps included (``q``, ``dq``
        updated in place): returns k1, or the period where one stopped, nothing of it advanced (the caller runs
        it again through :meth:`control`, which says why). Raises RuntimeError if the compiled plant failed."""
        plant.kinematics(q, self.jac_f, self.tip_c)
        self.buf[pk.P_MAX_COND] = self.robot.max_condition  # at each stretch (the general path: each period)
        step_fn, kinematics_fn, handle = plant.addresses
        k = self._periods(k0, k1, step_fn, kinematics_fn, handle, h, substeps, plant.integrator, self.buf, self.ix, q,
                          dq, self.jac_f, self.tip_c, *self._rest())
        if self.buf[pk.P_STATUS] == pk.PLANT_FAILED:
            raise RuntimeError(f"the compiled plant failed at t = {k * self.buf[pk.P_DT]:.3f} s (a C++ exception)")
        return int(k)

    def control(self, k: int, q: FloatArray, dq: FloatArray) -> FloatArray:
        """Period ``k`` at (q [rad], q̇ [rad/s]) up to the plant: returns τ [N m] (a view, overwritten by the next
        period). Raises SingularityError or Diverged as :meth:`ClosedLoop.control` does."""
        jac = pin.computeFrameJacobian(self.model, self.data, q if self.config is None else self.config(q), self.fid,
                                       _LWA)
        self.buf[pk.P_MAX_COND] = self.robot.max_condition  # read at each period, as the general path does
        args = (self.buf, self.ix, q, dq, jac, self.tip, *self._rest())
        status = self._period(k, 0, *args)
        if status == pk.SINGULAR_BOUND:  # the cheap bound failed: the SVD decides, as the reference does
            self.ts.check_singularity(self.jac_m if self.encoder else jac)  # the J the controller used
            status = self._period(k, 1, *args)
        if status == pk.PLANT_FAILED:
            raise RuntimeError(f"the C++ model's dynamics failed at t = {k * self.buf[pk.P_DT]:.3f} s")
        if status == pk.VELOCITY_LIMIT:
            raise Diverged(velocity_reflex(dq, self.velocity_max, self.robot.joint_names) or "the reflex stopped it")
        if status == pk.WEIGHTS_RAN_AWAY:
            wnorm = self.buf[pk.P_WEIGHT_NORM]
            raise Diverged(f"the adaptive weights' norm reached {wnorm:.3g} (bound {MAX_WEIGHT_NORM:g})")
        if status == pk.STATE_RAN_AWAY:  # guard names the quantity; where it finds none, the period goes on
            guard(q, dq, self.x, self.x_d, self._view("f_x"))
            self._advance(self.buf, self.ix, self.ts.flat, self.ts.rates)
            if self.parametric and self.log_true:  # θ̂'s matrices, which the period logs after θ̂ advanced
                from .parametric_period import parametric_matrices

                q_c, dq_c, jac_c = (self.enc[3], self.enc[4], self.jac_m) if self.encoder else (q, dq, jac)
                step = self._copy(self.ts.robot)
                parametric_matrices(self.buf, self.ix, q_c, dq_c, jac_c, self.ts.flat, step.regressor_addresses[1],
                                    step.addresses[2], self.mats[k, :21])
        return self.tau

    def log(self, done: int) -> dict[str, FloatArray]:
        """The logged rows of the first ``done`` periods, by name (as ClosedLoop's log); parametric's controller
        takes the last one's measured state (ParametricController.hold_state)."""
        out = {}
        law = self.ts.law
        if isinstance(law, ParametricController) and done:
            row = self.rows[done - 1]
            law.hold_state(row[self.ix[pk.C_Q_MEASURED]:self.ix[pk.C_DQ_MEASURED]],
                           row[self.ix[pk.C_DQ_MEASURED]:self.ix[pk.C_END]])
        for slot, name in enumerate(pk.ROW_COLUMNS, start=pk.C_X_D):
            start, stop = int(self.ix[slot]), int(self.ix[slot + 1])
            block = self.rows[:done, start:stop]
            out[name] = block[:, 0].copy() if name in ("weight_norm", "drive_flags") else np.ascontiguousarray(block)
        return out

    def matrices_log(self, done: int) -> dict[str, FloatArray]:
        """The learned D̂_x, Ĉ_x (done, 3, 3) and Ĝ_x (done, 3) of an rbf law's first ``done`` periods, and the
        plant's D_x, C_x, G_x where the period or a C++ copy of the plant's arm computed them (:attr:`logs_model`)."""
        mats, out = self.mats[:done], {}
        if self.logs_model and not self.truth_in_period and self.log_true:  # after the run, from the C++ model
            from .period_kernels import model_matrices

            truth = self._copy(self.truth)
            rows = self.rows[:done]
            q = np.ascontiguousarray(rows[:, self.ix[pk.C_Q]:self.ix[pk.C_DQ]])
            dq = np.ascontiguousarray(rows[:, self.ix[pk.C_DQ]:self.ix[pk.C_TAU]])
            model_matrices(truth.addresses[1], truth.dynamics_address, truth.addresses[2], q, dq, mats[:, 21:42])
        names = []
        if isinstance(self.ts.law, (RBFAdaptiveController, ParametricController)):
            names.append(("Dx_hat", "Cx_hat", "Gx_hat", 0))
        if self.logs_model:
            names.append(("Dx", "Cx", "Gx", 21))
        for d, c, g, at in names:
            out[d] = mats[:, at:at + 9].reshape(done, 3, 3)
            out[c] = mats[:, at + 9:at + 18].reshape(done, 3, 3)
            out[g] = np.ascontiguousarray(mats[:, at + 18:at + 21])
        return out
