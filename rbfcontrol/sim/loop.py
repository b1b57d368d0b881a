"""The closed loop on plain objects: arm, controller, impedance model, wall, sampled reference, plant,
force sensor and timing (``../../docs/architecture.md`` shows where each comes from).

Per control period dt (1 kHz by default), at t_k = k dt (:class:`ClosedLoop`):

1. measure q, q̇ → x, the contact force F_e (eq. 25) through the sensor model;
2. the controller's step (:class:`rbfcontrol.control.torque.TaskSpaceTorque`, a joint-torque controller):
   ẋ = J q̇ (eq. 2), the impedance model (eq. 16), the force law (eq. 21) → F_x, the joint torque
   τ = Jᵀ F_x (eq. 4), plus on a redundant arm the posture task through the null space, τ = Jᵀ F_x + Nᵀ τ₀
   (:mod:`rbfcontrol.control.posture`), held over the period (zero-order hold); its impedance state and
   adaptive weights then advance by dt;
3. log the row (and Pinocchio's true D_x, C_x, G_x beside the learned ones);
4. plant (:mod:`rbfcontrol.sim.plant`): RK4 or Euler on Pinocchio's ABA with the wall's reaction, in
   ``timing.substeps`` steps.

The paper's rbf controller runs steps 1-3 in one compiled call instead where the engine's declaration covers
the run (:mod:`rbfcontrol.sim.engine.fused_period`, :mod:`rbfcontrol.sim.engine.declaration`).

A non-finite or runaway state or weight, a near-singular Jacobian or Ctrl-C stops the run; the log up
to the last completed step is kept in the :class:`LoopRun`. Nothing here reads a file or knows the
scenario schema: :func:`rbfcontrol.scenario.build.build` assembles a loop from a scenario, and
``examples/06_loop_by_hand.py`` assembles one in Python.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..control.controllers import Controller, RBFAdaptiveController
from ..control.environment import Wall
from ..control.impedance import ImpedanceModel
from ..control.parametric import ParametricController
from ..control.posture import PostureTask
from ..control.torque import JointMeasurement, JointTorqueController, TaskSpaceTorque
from ..errors import SingularityError
from ..model.robot import Robot
from .actuator import Actuator, Drives, velocity_reflex
from .encoder import Encoders, JointSensors
from .engine.declaration import loop_engine, period_gap
from .engine.fused_period import FusedPeriod, stretch_end
from .engine.native_plant import model_gap
from .guards import MAX_ERROR_M, MAX_JOINT_RATE_RAD_S, MAX_WEIGHT_NORM, Diverged, InterruptFlag, guard
from .loop_parts import LOG_JOINT_KEYS, LOG_VECTOR_KEYS, LoopRun, SampledReference, StartState, Timing
from .plant import ForceSensor, Payload, PlantLike, add_payload
from .true_log import learned_errors, nan_matrices, true_after_run

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
PROGRESS_EVERY = 200  # steps between progress callbacks
_NAN3, _ZERO3 = np.full(3, np.nan), np.zeros(3)  # a joint-torque controller without x_d, F_x; the guards skip them

Observer = Callable[[float, FloatArray, FloatArray, FloatArray, FloatArray], None]


class ClosedLoop:
    """The state of one run and its two halves per period: :meth:`control` (measure, the controller's step:
    impedance model, control law and their states' advance, log) and :meth:`advance` (the plant). :meth:`run`
    drives them; the speed benchmark times the halves apart.

    Args:
        robot: the controllers' model of the arm, which gives the measurement's kinematics and the model-based laws
            (nominal, the posture task) their matrices; the plant's own arm (``plant.robot``) gives exact and the
            learned-vs-true log theirs, and carries the payload.
        controller: a task-space force law (any :class:`rbfcontrol.control.controllers.Controller`), which the loop
            puts behind the impedance model as a :class:`~rbfcontrol.control.torque.TaskSpaceTorque`; or any
            joint-torque controller (:class:`~rbfcontrol.control.torque.JointTorqueController`: ``step(measurement)
            -> τ``, such as a joint-space PD with gravity compensation), stepped as it is on the reference path.
            The log's ``x_d`` and ``F_x`` are then its attributes of those names where it has them, else NaN.
        impedance: the impedance model of eq. (16).
        wall: the environment, or None for free space.
        reference: x_c sampled at every control instant.
        plant: the true plant (``step(q, dq, tau, h)``).
        sensor: the force sensor the controller and the impedance model read.
        timing: control period, number of periods, plant steps per period.
        start: the state at t = 0.
        payload: a point mass attached at the tip mid-run, or None.
        posture: the posture task of a redundant arm (n > 3), or None.
        log_true_matrices: compute Pinocchio's D_x, C_x, G_x every step for the learned-vs-true log (the
            ``exact`` controller needs them anyway).
        fused: run a period's control half in one compiled call where the engine's declaration covers the run
            (:mod:`rbfcontrol.sim.engine.fused_period`); the same log either way.

    ``engine`` is the path the loop takes (:mod:`rbfcontrol.sim.engine.declaration`), ``torque`` the controller
    as a joint-torque controller (:class:`rbfcontrol.control.torque.TaskSpaceTorque`), which the general path steps.
    """

    def __init__(self, robot: Robot, controller: Controller | JointTorqueController, impedance: ImpedanceModel,
                 wall: Wall | None, reference: SampledReference, plant: PlantLike, sensor: ForceSensor, timing: Timing,
                 start: StartState, *, payload: Payload | None = None, posture: PostureTask | None = None,
                 log_true_matrices: bool = True, fused: bool = True, drives: Drives | None = None,
                 encoders: Encoders | None = None) -> None:
        from .kernels import state_ok  # the kernels load with the first loop, not with the package

        self._state_ok = state_ok
        self.robot = robot
        # the tip's position: a view of data.oMf[ee].translation, which computeFrameJacobian updates in place
        self._tip = robot.data.oMf[robot.ee_id].translation
        self.config = None if robot.config_is_angles else robot.config  # angles -> Pinocchio's configuration
        self.ctrl, self.kind = controller, getattr(controller, "name", type(controller).__name__)
        self.wall, self.log_true = wall, log_true_matrices
        # the general path's period: the controller as a joint-torque controller, which holds the impedance model's
        # state and its discretization (the fused period starts from them)
        arm = getattr(plant, "robot", None)
        #: the plant's arm: "true" everywhere (the log's matrices, exact's model); its kinematics are the model's
        self.truth: Robot = arm if isinstance(arm, Robot) else robot
        model = self.truth if getattr(controller, "oracle", False) else robot  # exact reads the plant's own arm
        self.torque: TaskSpaceTorque | JointTorqueController = controller if not isinstance(controller, Controller) \
            else TaskSpaceTorque(model, controller, impedance, reference, timing.dt_s, start.x_d_m, start.dx_d_m_s,
                                 posture=posture, compiled=fused)
        self.posture = getattr(self.torque, "posture", None)  # None on 3 joints: Nᵀ = 0, no null space
        self.drives = drives if drives is not None else Drives()  # between τ_cmd and the plant (sim/actuator.py)
        self.actuator = None if self.drives.none else Actuator(self.drives, robot.n, timing.dt_s)
        self.velocity_max = self.drives.per_joint(robot.n)[2]
        # what the controller reads of q, q̇ (exact, the oracle, reads the plant's state itself)
        self.encoders = Encoders() if encoders is None or getattr(controller, "oracle", False) else encoders
        self.sensors = None if self.encoders.none else JointSensors(self.encoders, robot.n, timing.steps, timing.dt_s)
        #: the true matrices inside the loop only where the control law computes them on the plant's arm at its state
        #: (exact, or the posture task's projector where the plant is the model and no sensor); else after the run
        needs_model = bool(getattr(self.torque, "needs_model", False))
        self.true_in_loop = needs_model and getattr(self.torque, "robot", None) is self.truth and self.sensors is None
        self._learned = getattr(controller, "learned_matrices", lambda: None)  # a force law's D̂_x, Ĉ_x, Ĝ_x
        self.is_rbf = isinstance(controller, RBFAdaptiveController)
        self.plant, self.sensor, self.payload = plant, sensor, payload
        #: F_e(q, q̇) [N] where the plant computes its own contact (rbfcontrol.sim.mujoco_contact), else None
        self._contact = getattr(plant, "contact_force", None)
        self.payload_step = round(payload.time_s / timing.dt_s) if payload is not None else -1
        self._inertia_before_payload: pin.Inertia | None = None  # the carrying body's, kept for true_after_run
        self.timing = timing
        self.dt = dt = timing.dt_s
        self.steps = steps = timing.steps
        self.substeps = timing.substeps
        self.h = dt / timing.substeps
        self.q, self.dq = np.array(start.q_rad, dtype=float), np.array(start.dq_rad_s, dtype=float)
        self.ref_x, self.ref_v, self.ref_a = reference.x_m, reference.dx_m_s, reference.ddx_m_s2  # at each t_k
        self.f_e, self.x, self.x_d = np.zeros(3), np.zeros(3), start.x_d_m
        reads_model = needs_model or isinstance(controller, ParametricController)  # parametric: its J̄, J̇ and Y_SL
        period = period_gap(self) or model_gap(robot, reads_model, self.posture is not None)
        # no gap: the controller is a force law the compiled step implements, behind a TaskSpaceTorque
        self._fused = FusedPeriod(self) if fused and period is None else None  # type: ignore[arg-type]
        self.engine = loop_engine(self, period, fused=fused)
        if self._fused is not None:  # the state at t_k lives in the fused period's buffer, the rows in its log
            self.x, self.x_d, self.f_e = self._fused.x, self._fused.x_d, self._fused.f_e
        general = self._fused is None  # the general path writes the rows period by period (err_* in finish())
        shapes: dict[str, tuple[int, ...]] = {**dict.fromkeys(LOG_VECTOR_KEYS, (steps, 3)), "weight_norm": (steps,),
                                              **dict.fromkeys(LOG_JOINT_KEYS, (steps, robot.n)),
                                              "drive_flags": (steps,)}
        self.log: dict[str, FloatArray] = {key: np.full(shape, np.nan) if key != "x_c" else self.ref_x[:steps].copy()
                                           for key, shape in shapes.items() if general or key == "x_c"}
        self.log.get("drive_flags", np.zeros(0)).fill(0.0)  # no limit acted (sim/actuator.py: 1 clipped, 2 rate)
        self.log["t"] = np.arange(steps, dtype=float) * dt
        self.mats = nan_matrices(steps) if general else {}  # learned and true, per step (their errors: finish())

    def control(self, k: int) -> FloatArray:
        """Steps 1-3 of the module docstring at t_k = k dt; returns τ [N m] to hold over the period."""
        robot = self.robot
        model, data, fid = robot.model, robot.data, robot.ee_id
        if k == self.payload_step and self.payload is not None:  # on the plant's arm: the controllers' model knows none
            truth = self.truth
            joint = truth.model.frames[fid].parentJoint
            self._inertia_before_payload = truth.model.inertias[joint].copy()
            add_payload(truth, self.payload.mass_kg, np.asarray(self.payload.offset_m))
        if self._fused is not None:
            return self._fused.control(k, self.q, self.dq)
        q, dq, log = self.q, self.dq, self.log
        if self.drives.reflex and (why := velocity_reflex(dq, self.velocity_max, robot.joint_names)) is not None:
            raise Diverged(why)
        t = k * self.dt
        # one call: the kinematics, the frame's placement (data.oMf) and its J, for the wall and the controller
        jac = pin.computeFrameJacobian(model, data, q if self.config is None else self.config(q), fid, _LWA)[:3]
        x = self._tip.copy()  # data.oMf[fid].translation, as computeFrameJacobian just updated it
        wall = self.wall
        if self._contact is not None:  # the plant's own contact (MuJoCo's): its force at this state
            f_true = self._contact(q, dq)
        else:
            f_true = wall.force(x, jac @ dq if wall.damping_n_s_m else None) if wall is not None else np.zeros(3)
        f_e = self.sensor.read(t, f_true)  # what the controller and the impedance model see
        ts, q_m, dq_m, jac_m, x_m = self.torque, q, dq, jac, x
        if self.sensors is not None:  # the joint sensors: the controller's x and J at the measured q
            q_m, dq_m = self.sensors.read(k, q, dq)
            jac_m = pin.computeFrameJacobian(model, data, q_m if self.config is None else self.config(q_m), fid,
                                             _LWA)[:3]
            x_m = self._tip.copy()
        tau = tau_cmd = ts.step(JointMeasurement(t_s=t, q_rad=q_m, dq_rad_s=dq_m, f_e_n=f_e, jacobian=jac_m, x_m=x_m))
        if self.actuator is not None:  # the drives: delay, rate limit, saturation
            tau, log["drive_flags"][k] = self.actuator.apply(k, tau_cmd)
        x_d, f_x = getattr(ts, "x_d", _NAN3), getattr(ts, "f_x", _NAN3)
        log["x_d"][k], log["x"][k], log["F_e"][k], log["F_e_measured"][k], log["F_x"][k] = x_d, x, f_true, f_e, f_x
        log["q"][k], log["dq"][k], log["tau"][k], log["tau_cmd"][k] = q, dq, tau, tau_cmd
        log["q_measured"][k], log["dq_measured"][k] = q_m, dq_m
        if self.log_true:
            mats = self.mats
            if (true := getattr(ts, "true", None)) is not None:
                mats["Dx"][k], mats["Cx"][k], mats["Gx"][k] = true
            if (learned := self._learned()) is not None:
                mats["Dx_hat"][k], mats["Cx_hat"][k], mats["Gx_hat"][k] = learned
        if self.is_rbf:
            # the weights of the period, before they advanced
            log["weight_norm"][k] = wnorm = getattr(ts, "weight_norm", np.nan)
            if not wnorm < MAX_WEIGHT_NORM:
                raise Diverged(f"the adaptive weights' norm reached {wnorm:.3g} (bound {MAX_WEIGHT_NORM:g})")
        x_g, f_g = x_d if x_d is not _NAN3 else x, f_x if f_x is not _NAN3 else _ZERO3  # what the guards check
        if not self._state_ok(q, dq, x, x_g, f_g, MAX_JOINT_RATE_RAD_S**2, MAX_ERROR_M**2):
            guard(q, dq, x, x_g, f_g)  # says which quantity ran away, and stops the run
        self.f_e, self.x, self.x_d = f_e, x, x_d
        return tau

    def advance(self, tau: FloatArray) -> None:
        """Step 4: the plant under τ held for dt (the controller's step advanced its own states)."""
        q, dq, step, h = self.q, self.dq, self.plant.step, self.h
        for _ in range(self.substeps):
            q, dq = step(q, dq, tau, h)
        self.q, self.dq = q, dq

    def run(self, *, progress: Callable[[int, int], None] | None = None, observer: Observer | None = None,
            observer_period_s: float = 0.04, snapshot_period_s: float | None = None,
            stop: threading.Event | None = None) -> LoopRun:
        """Step the loop to the end, or until it stops (module docstring).

        Args:
            progress: called as ``progress(steps_done, steps_total)`` every ``PROGRESS_EVERY`` steps.
            observer: called as ``observer(t_s, q_rad, x_m, x_d_m, f_e_n)`` every ``observer_period_s`` [s]
                of simulated time, with the state at t_k (e.g. a live viewer).
            snapshot_period_s: keep a copy of a learning controller's weights (its ``networks.flat``) every so
                many seconds [s] of simulated time, and at the end (for learning curves); None: none.
            stop: an event another thread sets to interrupt the run, as Ctrl-C does (a batch's: rbfcontrol.sim.batch).
        """
        steps, dt = self.steps, self.dt
        observer_every = max(1, round(observer_period_s / dt))
        flat = getattr(getattr(self.ctrl, "networks", None), "flat", None)
        snapshot_every = max(1, round(snapshot_period_s / dt)) if snapshot_period_s and flat is not None else 0
        snapshots: list[tuple[float, FloatArray]] = []
        control, advance = self.control, self.advance
        # whole stretches of periods in one compiled call: the fused period on the compiled plant, no observer
        native = (getattr(self.plant, "compiled_step", None) if self._fused is not None and observer is None
                  and getattr(self.plant, "robot", None) is self.truth else None)  # it measures on its own arm
        stopped: str | None = None
        k = 0
        with InterruptFlag() as interrupt:
            loop_start = time.perf_counter()
            try:
                while k < steps:
                    if interrupt.raised or (stop is not None and stop.is_set()):
                        raise KeyboardInterrupt
                    if snapshot_every and k % snapshot_every == 0:
                        snapshots.append((k * dt, flat.copy()))  # type: ignore[union-attr]
                    if native is not None and self._fused is not None and k != self.payload_step:
                        end = stretch_end(k, steps, PROGRESS_EVERY, snapshot_every, self.payload_step)
                        reached = self._fused.periods(k, end, self.q, self.dq, native, self.h, self.substeps)
                        if reached == end:
                            k = end - 1  # as below: progress after period k; an interrupt there stops at t_k
                            if progress is not None and k % PROGRESS_EVERY == 0:
                                progress(k, steps)
                            k = end
                            continue
                        k = reached  # that period once more on its own: it says why it stopped, or goes on
                    tau = control(k)
                    if observer is not None and k % observer_every == 0:  # the state at t_k, before the step
                        observer(k * dt, self.q, self.x.copy(), self.x_d.copy(), self.f_e.copy())
                    advance(tau)
                    if k == self.payload_step and native is not None:  # the plant's C++ copy, with the payload
                        native = self.plant.compiled_step  # type: ignore[attr-defined]
                    if progress is not None and k % PROGRESS_EVERY == 0:
                        progress(k, steps)
                    k += 1
            except (SingularityError, Diverged) as err:
                stopped = f"stopped at t = {k * dt:.3f} s: {err}"
            except KeyboardInterrupt:
                stopped = f"interrupted at t = {k * dt:.3f} s"
        if progress is not None:
            progress(k, steps)
        done = k if stopped else steps
        if snapshot_every:
            snapshots.append((done * dt, flat.copy()))  # type: ignore[union-attr]
        out = self.finish(done, stopped, time.perf_counter() - loop_start)
        out.snapshots = snapshots
        return out

    def finish(self, done: int, stopped: str | None, loop_seconds: float) -> LoopRun:
        """The :class:`LoopRun` of the first ``done`` steps, with the learned-vs-true errors per step
        (:func:`rbfcontrol.sim.true_log.learned_errors`)."""
        log = {key: val[:done] for key, val in self.log.items()}
        mats = {key: val[:done] for key, val in self.mats.items()}
        if self._fused is not None:
            log.update(self._fused.log(done))
            mats.update(self._fused.matrices_log(done) if self.log_true else {})
            mats.update(nan_matrices(done, skip=mats))  # what the period did not compute
        logged = self.true_in_loop or (self._fused is not None and self._fused.logs_model)
        if self.log_true and not logged:
            true_after_run(self.truth, self.config, log["q"], log["dq"], mats,
                           inertia_before_payload=self._inertia_before_payload, payload_step=self.payload_step)
        log.update(learned_errors(mats))
        return LoopRun(log=log, matrices=mats, stopped=stopped, steps_done=done, loop_seconds=loop_seconds)
