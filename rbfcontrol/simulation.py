"""The closed loop: reference, wall, impedance model, controller and the true plant (DESIGN.md).

Per control period dt (1 kHz by default), at t_k = k dt (:class:`ClosedLoop`):

1. measure q, q̇ → x, ẋ = J q̇ (eq. 2), the contact force F_e (eq. 25) through the sensor model;
2. impedance model (eq. 16): x_d, ẋ_d and ẍ_d from x_c(t_k) and the measured F_e;
3. controller (eq. 21) → F_x, joint torque τ = Jᵀ F_x (eq. 4), held over the period (zero-order hold);
4. log the row (and Pinocchio's true D_x, C_x, G_x beside the learned ones);
5. plant (:mod:`rbfcontrol.plant`): RK4 or Euler on Pinocchio's ABA with the wall's reaction, in as many
   sub-steps as the wall's stiffness needs;
6. the impedance state and the adaptive weights advance by dt.

A non-finite or runaway state or weight, a near-singular Jacobian or Ctrl-C stops the run; the log up
to the last completed step is kept in the :class:`SimulationError`'s ``result``.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from . import __version__
from .controllers import Controller, ExactController, Measurement, RBFAdaptiveController
from .errors import ScenarioError, SimulationError, SingularityError
from .factory import make_controller
from .impedance import Wall
from .kernels import impedance_advance, impedance_outputs
from .planning import plan, reference_arrays
from .plant import ForceSensor, Plant, add_payload, contact_step
from .robot import Robot
from .scenario import Scenario

__all__ = ["ClosedLoop", "Result", "compute_metrics", "make_controller", "plan", "plant_substeps", "simulate"]

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: A run stops when the joint rates' norm exceeds this [rad/s], the tracking error exceeds MAX_ERROR_M
#: [m] or the adaptive weights' norm exceeds MAX_WEIGHT_NORM [-] (a drifting or diverging adaptive law).
MAX_JOINT_RATE_RAD_S = 100.0
MAX_ERROR_M = 1.0
MAX_WEIGHT_NORM = 1.0e6
PROGRESS_EVERY = 200  # steps between progress callbacks

LOG_VECTOR_KEYS = ("x_c", "x_d", "x", "F_e", "F_e_measured", "F_x")
LOG_JOINT_KEYS = ("q", "dq", "tau")


@dataclass
class Result:
    """One closed-loop run: the log (DESIGN.md ``log.npz`` arrays), its metrics and provenance.

    ``log["F_e"]`` is the true contact force; ``F_e_measured`` (N, 3) is what the sensor gave the
    controller (noise, dropout). ``log`` also holds ``rel_err_Dx``, ``rel_err_Cx``, ``rel_err_Gx`` (N,)
    (‖learned − true‖/‖true‖, Frobenius) and ``weight_norm`` (N,); ``matrices``
    holds the true ``Dx``, ``Cx`` (N, 3, 3), ``Gx`` (N, 3) and the learned ``Dx_hat``, ``Cx_hat``, ``Gx_hat``
    (NaN where nothing is learned).
    ``stopped`` is None for a complete run, else why and when it stopped.
    """

    scenario: Scenario
    controller: str
    log: dict[str, FloatArray]
    metrics: dict[str, Any]
    meta: dict[str, Any]
    robot: Robot = field(repr=False)
    matrices: dict[str, FloatArray] = field(default_factory=dict, repr=False)
    stopped: str | None = None


class PlantLike(Protocol):
    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]: ...


class _Diverged(Exception):
    pass


class _InterruptFlag:
    """Ctrl-C (SIGINT) during the loop sets a flag that the loop reads between steps, instead of raising
    KeyboardInterrupt wherever the signal lands: inside a compiled kernel's call back into Python that
    would surface as a SystemError with a half-written step. Off the main thread (where signal handlers
    cannot be set) Ctrl-C raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.raised = False
        self._previous: Any = None

    def _handler(self, signum: int, frame: Any) -> None:
        self.raised = True

    def __enter__(self) -> _InterruptFlag:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


class ClosedLoop:
    """The state of one run and its two halves per period: :meth:`control` (measure, impedance model,
    control law, log) and :meth:`advance` (plant, impedance state, weights). :func:`simulate` drives it;
    the speed benchmark times the halves apart."""

    def __init__(self, scenario: Scenario, controller: str | Controller | None = None, *,
                 log_true_matrices: bool = True, plant: PlantLike | None = None) -> None:
        self.scenario = scenario
        self.robot = robot = scenario.make_robot()
        self.q, self.dq, x_d, dx_d, q_path, dq_path = plan(scenario, robot)
        if isinstance(controller, Controller):
            self.ctrl, self.kind = controller, controller.name
        else:
            self.kind = controller or scenario.controller
            self.ctrl = make_controller(scenario, self.kind, robot, q_path, dq_path)
        self.need_true = log_true_matrices or isinstance(self.ctrl, ExactController)
        self.is_rbf = isinstance(self.ctrl, RBFAdaptiveController)
        self.substeps = plant_substeps(scenario, robot, q_path)
        self.plant: PlantLike = plant if plant is not None else Plant(robot, scenario.wall, scenario.integrator)
        self.sensor = ForceSensor(scenario.sensor, scenario.seed)
        payload = scenario.payload
        self.payload_step = round(payload.time_s / scenario.dt_s) if payload is not None else -1
        self.dt = dt = scenario.dt_s
        self.steps = steps = round(scenario.duration_s / dt)
        self.h = dt / self.substeps
        n = robot.n
        log: dict[str, FloatArray] = {k: np.full((steps, 3), np.nan) for k in LOG_VECTOR_KEYS}
        log.update({k: np.full((steps, n), np.nan) for k in LOG_JOINT_KEYS})
        log["weight_norm"] = np.full(steps, np.nan)  # err_* and rel_err_* are derived in result()
        log["t"] = np.arange(steps, dtype=float) * dt
        self.log = log
        # learned and true matrices per step; their differences' norms are taken once, after the run
        self.mats: dict[str, FloatArray] = {k: np.full((steps, 3, 3), np.nan)
                                            for k in ("Dx", "Cx", "Dx_hat", "Cx_hat")}
        self.mats.update({k: np.full((steps, 3), np.nan) for k in ("Gx", "Gx_hat")})
        # the reference at every sampling instant (and at the end of the last period)
        self.ref_x, self.ref_v, self.ref_a = reference_arrays(scenario, np.arange(steps + 1, dtype=float) * dt)
        log["x_c"][:] = self.ref_x[:steps]
        # impedance model: exact discretization in the offset ε = x_c - x_d (ImpedanceModel.discretize)
        imp = scenario.impedance
        self.phi, self.gam = imp.discretize(dt)
        self.eps = np.vstack((self.ref_x[0] - x_d, self.ref_v[0] - dx_d))  # (2, 3): ε and ε̇ per axis
        self.inv_m, self.b_m, self.k_m = 1.0 / imp.mass_kg, imp.damping_n_s_m, imp.stiffness_n_m
        self.f_e = np.zeros(3)
        self.x = np.zeros(3)
        self.x_d = x_d

    def control(self, k: int) -> FloatArray:
        """Steps 1-4 of the module docstring at t_k = k dt; returns τ [N m] to hold over the period."""
        q, dq, log = self.q, self.dq, self.log
        robot = self.robot
        model, data, fid = robot.model, robot.data, robot.ee_id
        t = k * self.dt
        if k == self.payload_step and self.scenario.payload is not None:
            add_payload(robot, self.scenario.payload.mass_kg, np.asarray(self.scenario.payload.offset_m))
        pin.computeJointJacobians(model, data, q)
        x = pin.updateFramePlacement(model, data, fid).translation.copy()
        jac = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
        dx = jac @ dq
        wall = self.scenario.wall
        f_true = wall.force(x) if wall is not None else np.zeros(3)
        f_e = self.sensor.read(t, f_true)  # what the controller and the impedance model see
        # eq. (16): M (ẍ_c - ẍ_d) = F_e - B (ẋ_c - ẋ_d) - K (x_c - x_d)
        x_d, dx_d, ddx_d = impedance_outputs(self.ref_x[k], self.ref_v[k], self.ref_a[k], self.eps, f_e,
                                             self.inv_m, self.b_m, self.k_m)
        true = None
        if self.need_true:
            true = robot.workspace_dynamics_unchecked(q, dq, jac)
        ctrl = self.ctrl
        f_x = ctrl.force(Measurement(t_s=t, q_rad=q, dq_rad_s=dq, x_m=x, dx_m_s=dx, f_e_n=f_e,
                                     true_matrices=true), x_d, dx_d, ddx_d)
        tau = jac.T @ f_x
        log["x_d"][k], log["x"][k], log["F_e"][k], log["F_e_measured"][k], log["F_x"][k] = x_d, x, f_true, f_e, f_x
        log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
        if true is not None:
            mats = self.mats
            mats["Dx"][k], mats["Cx"][k], mats["Gx"][k] = true
            if (learned := ctrl.learned_matrices()) is not None:
                mats["Dx_hat"][k], mats["Cx_hat"][k], mats["Gx_hat"][k] = learned
        if self.is_rbf:
            log["weight_norm"][k] = wnorm = ctrl.weight_norm()  # type: ignore[attr-defined]
            if not wnorm < MAX_WEIGHT_NORM:
                raise _Diverged(f"the adaptive weights' norm reached {wnorm:.3g} (bound {MAX_WEIGHT_NORM:g})")
        _guard(q, dq, x, x_d, f_x)
        self.f_e, self.x, self.x_d = f_e, x, x_d
        return tau

    def advance(self, tau: FloatArray) -> None:
        """Steps 5-6: the plant under τ held for dt, the impedance state, the weights."""
        q, dq, step, h = self.q, self.dq, self.plant.step, self.h
        for _ in range(self.substeps):
            q, dq = step(q, dq, tau, h)
        self.q, self.dq = q, dq
        self.eps = impedance_advance(self.phi, self.gam, self.eps, self.f_e)
        self.ctrl.advance(self.dt)

    def result(self, done: int, stopped: str | None, wall_seconds: float) -> Result:
        """The :class:`Result` of the first ``done`` steps."""
        log = {key: val[:done] for key, val in self.log.items()}
        mats = {key: val[:done] for key, val in self.mats.items()}
        for name in ("Dx", "Cx", "Gx"):  # NaN where the controller learns none
            axes = (1, 2) if name != "Gx" else (1,)
            log[f"err_{name}"] = np.sqrt(np.sum((mats[f"{name}_hat"] - mats[name]) ** 2, axis=axes))
            log[f"rel_err_{name}"] = log[f"err_{name}"] / np.maximum(np.sqrt(np.sum(mats[name] ** 2, axis=axes)),
                                                                       1e-12)
        sc = self.scenario
        return Result(scenario=sc, controller=self.kind, log=log, matrices=mats, robot=self.robot, stopped=stopped,
                      metrics=compute_metrics(log, self.dt, wall_seconds, sc.wall),
                      meta=_meta(sc, self.kind, self.robot, self.substeps))


def plant_substeps(scenario: Scenario, robot: Robot, q_path: FloatArray) -> int:
    """Plant steps per control period: ``simulation.substeps``, or with 'auto' the fewest that the wall's
    stiffness needs (:func:`rbfcontrol.plant.contact_step`). An explicit count that is too coarse is
    refused before the run, with the count it would need."""
    need = contact_step(robot, scenario.wall, q_path)
    if need is None:
        return scenario.substeps or 1
    needed = need.substeps(scenario.dt_s)
    if scenario.substeps is None:
        return needed
    if scenario.substeps < needed:
        wall_k = scenario.wall.stiffness_n_m if scenario.wall is not None else 0.0
        raise ScenarioError(
            f"{scenario.substeps} plant step(s) per period give h = {scenario.dt_s / scenario.substeps:.3g} s, "
            f"but the wall (K_e = {wall_k:g} N/m against a tip mass of {need.tip_mass_kg:.3g} kg, "
            f"ω = {need.omega_rad_s:.3g} rad/s) needs h <= {need.h_max_s:.3g} s: use substeps >= {needed} or 'auto'",
            source=scenario.source, key="simulation.substeps")
    return scenario.substeps


def simulate(scenario: Scenario, controller: str | Controller | None = None, *,
             progress: Callable[[int, int], None] | None = None, log_true_matrices: bool = True,
             observer: Callable[[float, FloatArray, FloatArray, FloatArray, FloatArray], None] | None = None,
             observer_period_s: float = 0.04, plant: PlantLike | None = None) -> Result:
    """Run the closed loop of ``scenario`` (module docstring) and return its :class:`Result`.

    Args:
        scenario: a validated :class:`Scenario`.
        controller: ``"rbf"``, ``"pd"``, ``"exact"``, a :class:`Controller` instance, or None for the
            scenario's own.
        progress: called as ``progress(steps_done, steps_total)`` now and then.
        log_true_matrices: compute Pinocchio's D_x, C_x, G_x every step for ``err_*`` (the ``exact``
            controller needs them anyway).
        observer: called as ``observer(t_s, q_rad, x_m, x_d_m, f_e_n)`` every ``observer_period_s`` [s]
            of simulated time (e.g. a live viewer).
        plant: a stand-in for :class:`rbfcontrol.plant.Plant` (``step(q, dq, tau, h)``).

    Raises:
        SimulationError: the run stopped early; ``err.result`` holds the log so far.
    """
    wall_start = time.perf_counter()
    loop = ClosedLoop(scenario, controller, log_true_matrices=log_true_matrices, plant=plant)
    steps, dt = loop.steps, loop.dt
    observer_every = max(1, round(observer_period_s / dt))
    control, advance = loop.control, loop.advance
    stopped: str | None = None
    k = 0
    with _InterruptFlag() as interrupt:
        loop_start = time.perf_counter()
        try:
            for k in range(steps):
                if interrupt.raised:
                    raise KeyboardInterrupt
                tau = control(k)
                if observer is not None and k % observer_every == 0:  # the state at t_k, before the step
                    observer(k * dt, loop.q, loop.x, loop.x_d, loop.f_e)
                advance(tau)
                if progress is not None and k % PROGRESS_EVERY == 0:
                    progress(k, steps)
            k = steps
        except (SingularityError, _Diverged) as err:
            stopped = f"stopped at t = {k * dt:.3f} s: {err}"
        except KeyboardInterrupt:
            stopped = f"interrupted at t = {k * dt:.3f} s"
    if progress is not None:
        progress(k, steps)
    done = k if stopped else steps
    end = time.perf_counter()
    result = loop.result(done, stopped, end - wall_start)
    result.metrics["loop_seconds"] = end - loop_start  # the stepping alone, without set-up and planning
    if stopped:
        raise SimulationError(stopped, time_s=done * dt, result=result)
    return result


def _guard(q: FloatArray, dq: FloatArray, x: FloatArray, x_d: FloatArray, f_x: FloatArray) -> None:
    """Stop on a non-finite or runaway state or command, naming the quantity. One cheap test per
    step (NaN fails every comparison); the diagnosis only when it fails."""
    err = x_d - x
    if (dq.dot(dq) < MAX_JOINT_RATE_RAD_S**2 and err.dot(err) < MAX_ERROR_M**2
            and math.isfinite(q.dot(q) + f_x.dot(f_x))):
        return
    for name, value in (("joint angles q", q), ("joint rates dq", dq), ("command F_x", f_x),
                        ("impedance trajectory x_d", x_d)):
        if not np.all(np.isfinite(value)):
            raise _Diverged(f"{name} became non-finite")
    if not dq.dot(dq) < MAX_JOINT_RATE_RAD_S**2:
        raise _Diverged(f"the joint rates' norm |dq| exceeded {MAX_JOINT_RATE_RAD_S:g} rad/s "
                        f"(dq = {np.round(dq, 2).tolist()} rad/s)")
    raise _Diverged(f"the tracking error |x_d - x| = {np.linalg.norm(err):.3g} m exceeded {MAX_ERROR_M:g} m")


def compute_metrics(log: dict[str, FloatArray], dt_s: float, wall_seconds: float, wall: Wall | None = None
                    ) -> dict[str, Any]:
    """The metrics of DESIGN.md (plus a few) from a log. NaN (nothing learned) becomes None in JSON.

    ``rms_force_error_N`` compares F_e with the ideal impedance force, the force the wall would exert if
    the tip were exactly on the impedance trajectory: ``K_e max(n · x_d - p, 0) n``."""
    steps = len(log["t"])
    imp_err = np.linalg.norm(log["x_d"] - log["x"], axis=1) if steps else np.zeros(0)
    ref_err = np.linalg.norm(log["x_c"] - log["x"], axis=1) if steps else np.zeros(0)
    force = np.linalg.norm(log["F_e"], axis=1) if steps else np.zeros(0)
    last = log["t"] >= (log["t"][-1] - 2.0) if steps else np.zeros(0, dtype=bool)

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
        "steps": steps,
        "sim_seconds": steps * dt_s,
        "wall_seconds": wall_seconds,
    }
    return {k: (None if isinstance(val, float) and not math.isfinite(val) else val) for k, val in metrics.items()}


def _meta(scenario: Scenario, controller: str, robot: Robot, substeps: int) -> dict[str, Any]:
    return {"scenario": scenario.name, "scenario_source": scenario.source, "controller": controller,
            "robot": robot.name, "dt_s": scenario.dt_s, "start": scenario.start, "seed": scenario.seed,
            "integrator": scenario.integrator, "substeps": substeps,
            "versions": {"rbfcontrol": __version__, "pinocchio": pin.__version__, "numpy": np.__version__}}


