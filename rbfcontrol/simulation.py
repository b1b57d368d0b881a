"""The closed loop: reference, wall, impedance model, controller and the true plant (DESIGN.md).

Per control period dt (1 kHz by default), at t_k = k dt:

1. measure q, q̇ → x, ẋ = J q̇ (eq. 2), the contact force F_e (eq. 25);
2. impedance model (eq. 16): ẍ_d from x_c(t_k), the state (x_d, ẋ_d) and the measured F_e;
3. controller (eq. 21) → F_x, joint torque τ = Jᵀ F_x (eq. 4), held over the period (zero-order hold);
4. log the row;
5. plant: D q̈ + C q̇ + G = τ - Jᵀ F_e (eq. 22 in joint space), Pinocchio's ABA, RK4 (or Euler) in
   ``substeps`` steps, the wall force recomputed from the actual position at every stage (it is
   physics, not a sensor);
6. impedance state and adaptive weights advance by dt.

A non-finite or runaway state, a near-singular Jacobian or Ctrl-C stops the run; the log up to the
last completed step is kept in the :class:`SimulationError`'s ``result``.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from . import __version__
from .controllers import (Controller, ExactController, Measurement, PDController, RBFAdaptiveController,
                          RBFNetworks)
from .errors import NotSquareError, SimulationError, SingularityError
from .feasibility import check_path, impedance_path, initial_configuration
from .impedance import contact_equilibrium
from .rbf import GaussianLayer, centres, widths
from .robot import Robot, workspace_matrices
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: A run stops when a joint rate exceeds this [rad/s] or the tracking error exceeds MAX_ERROR_M [m].
MAX_JOINT_RATE_RAD_S = 100.0
MAX_ERROR_M = 1.0
PROGRESS_EVERY = 200  # steps between progress callbacks

LOG_VECTOR_KEYS = ("x_c", "x_d", "x", "F_e", "F_x")
LOG_JOINT_KEYS = ("q", "dq", "tau")
LOG_ERROR_KEYS = ("err_Dx", "err_Cx", "err_Gx")


@dataclass
class Result:
    """One closed-loop run: the log (DESIGN.md ``log.npz`` arrays), its metrics and provenance.

    ``log`` also holds ``rel_err_Gx`` (N,) and ``weight_norm`` (N,) beyond the contract.
    ``stopped`` is None for a complete run, else why and when it stopped.
    """

    scenario: Scenario
    controller: str
    log: dict[str, FloatArray]
    metrics: dict[str, Any]
    meta: dict[str, Any]
    robot: Robot = field(repr=False)
    stopped: str | None = None


def make_controller(scenario: Scenario, kind: str, robot: Robot, q_path: FloatArray, dq_path: FloatArray
                    ) -> Controller:
    """The controller ``kind`` with the scenario's gains and, for ``rbf``, its networks."""
    if kind == "pd":
        return PDController(scenario.gains)
    if kind == "exact":
        return ExactController(scenario.gains)
    opt = scenario.rbf
    n = robot.n
    z_path = np.hstack((q_path, dq_path))
    layers = []
    for dim, box, path, given in ((n, opt.q_box_rad, q_path, opt.centres_q),
                                  (2 * n, None, z_path, opt.centres_z)):
        if box is None:  # z = [q; q̇]: q box for the angles, dq box for the rates
            low = np.r_[np.full(n, opt.q_box_rad[0]), np.full(n, opt.dq_box_rad_s[0])]
            high = np.r_[np.full(n, opt.q_box_rad[1]), np.full(n, opt.dq_box_rad_s[1])]
        else:
            low, high = np.full(dim, box[0]), np.full(dim, box[1])
        c = centres(opt.centres, nodes=opt.nodes, low=low, high=high, samples=path, given=given)
        if c.shape[1] != dim:
            from .errors import ScenarioError

            raise ScenarioError(f"centres must have {dim} columns, got {c.shape[1]}", source=scenario.source,
                                key="controller.rbf")
        layers.append(GaussianLayer(c, widths(opt.width_rule, c, width=opt.width, factor=opt.width_factor)))
    return RBFAdaptiveController(gains=scenario.gains, adaptation=scenario.adaptation,
                                 networks=RBFNetworks.zeros(layers[0], layers[1]))


def plan(scenario: Scenario, robot: Robot) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray,
                                                     FloatArray]:
    """Feasibility before the run: the start state and the joint path along the impedance path.

    Returns ``(q0, dq0, x_d0, dx_d0, q_path, dq_path)``; raises UnreachableTrajectoryError."""
    if robot.n != 3:
        raise NotSquareError(f"the workspace controllers need a 3-joint arm; {robot.name!r} has {robot.n}")
    ref = scenario.trajectory
    xc0, vc0, _ = ref.evaluate(0.0)
    if scenario.start == "equilibrium" and scenario.wall is not None:
        x_d0, dx_d0 = contact_equilibrium(xc0, vc0, scenario.impedance, scenario.wall)
    else:  # the paper's verbatim x(0) = x_c(0)
        x_d0, dx_d0 = xc0.copy(), vc0.copy()
    seed = None
    if "ik_seed_deg" in scenario.robot:
        seed = np.radians(np.asarray(scenario.robot["ik_seed_deg"], dtype=float))
    q0 = initial_configuration(robot, x_d0, seed)
    times, path, vel = impedance_path(ref, scenario.impedance, scenario.wall, scenario.duration_s) \
        if scenario.wall is not None else _free_path(scenario)
    q_path = check_path(robot, times, path, q0)
    dq_path = np.array([np.linalg.solve(robot.jacobian_unchecked(q), v) for q, v in zip(q_path, vel, strict=True)])
    dq0 = np.linalg.solve(robot.jacobian_unchecked(q0), dx_d0)
    return q0, dq0, x_d0, dx_d0, q_path, dq_path


def _free_path(scenario: Scenario) -> tuple[FloatArray, FloatArray, FloatArray]:
    times = np.arange(0.0, scenario.duration_s + 1e-12, 0.01)
    samples = [scenario.trajectory.evaluate(float(t)) for t in times]
    return times, np.array([s[0] for s in samples]), np.array([s[1] for s in samples])


class _Plant:
    """Joint-space plant with the wall reaction, integrated by RK4 or Euler (ABA)."""

    def __init__(self, robot: Robot, scenario: Scenario) -> None:
        self.model, self.data, self.fid = robot.model, robot.model.createData(), robot.ee_id
        wall = scenario.wall
        self.has_wall = wall is not None and wall.stiffness_n_m > 0
        self.normal = wall.normal_array if wall is not None else np.zeros(3)
        self.wall_pos = wall.position_m if wall is not None else 0.0
        self.wall_k = wall.stiffness_n_m if wall is not None else 0.0
        self.rk4 = scenario.integrator == "rk4"

    def accel(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        model, data = self.model, self.data
        if self.has_wall:
            pin.forwardKinematics(model, data, q)
            x = pin.updateFramePlacement(model, data, self.fid).translation
            depth = float(self.normal @ x) - self.wall_pos
            if depth > 0.0:
                jac = pin.computeFrameJacobian(model, data, q, self.fid, _LWA)[:3]
                tau = tau - jac.T @ ((self.wall_k * depth) * self.normal)
        return pin.aba(model, data, q, dq, tau)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        if not self.rk4:  # semi-implicit Euler
            dq_new = dq + h * self.accel(q, dq, tau)
            return q + h * dq_new, dq_new
        a1 = self.accel(q, dq, tau)
        q2, v2 = q + 0.5 * h * dq, dq + 0.5 * h * a1
        a2 = self.accel(q2, v2, tau)
        q3, v3 = q + 0.5 * h * v2, dq + 0.5 * h * a2
        a3 = self.accel(q3, v3, tau)
        q4, v4 = q + h * v3, dq + h * a3
        a4 = self.accel(q4, v4, tau)
        return (q + h / 6.0 * (dq + 2.0 * v2 + 2.0 * v3 + v4),
                dq + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4))


def simulate(scenario: Scenario, controller: str | Controller | None = None, *,
             progress: Callable[[int, int], None] | None = None, log_true_matrices: bool = True) -> Result:
    """Run the closed loop of ``scenario`` (module docstring) and return its :class:`Result`.

    Args:
        scenario: a validated :class:`Scenario`.
        controller: ``"rbf"``, ``"pd"``, ``"exact"``, a :class:`Controller` instance, or None for the
            scenario's own.
        progress: called as ``progress(steps_done, steps_total)`` now and then.
        log_true_matrices: compute Pinocchio's D_x, C_x, G_x every step for ``err_*`` (the ``exact``
            controller needs them anyway).

    Raises:
        SimulationError: the run stopped early; ``err.result`` holds the log so far.
    """
    wall_start = time.perf_counter()
    robot = scenario.make_robot()
    q, dq, x_d, dx_d, q_path, dq_path = plan(scenario, robot)
    if isinstance(controller, Controller):
        ctrl, kind = controller, controller.name
    else:
        kind = controller or scenario.controller
        ctrl = make_controller(scenario, kind, robot, q_path, dq_path)
    need_true = log_true_matrices or isinstance(ctrl, ExactController)

    model, data, fid = robot.model, robot.data, robot.ee_id
    plant = _Plant(robot, scenario)
    wall, imp, ref = scenario.wall, scenario.impedance, scenario.trajectory
    dt = scenario.dt_s
    steps = int(round(scenario.duration_s / dt))
    h = dt / scenario.substeps
    n = robot.n
    log = {k: np.full((steps, 3), np.nan) for k in LOG_VECTOR_KEYS}
    log.update({k: np.full((steps, n), np.nan) for k in LOG_JOINT_KEYS})
    log.update({k: np.full(steps, np.nan) for k in (*LOG_ERROR_KEYS, "rel_err_Gx", "weight_norm")})
    log["t"] = np.arange(steps) * dt
    zeros3 = np.zeros(3)
    stopped: str | None = None
    k = 0
    try:
        for k in range(steps):
            t = k * dt
            pin.computeJointJacobians(model, data, q)
            x = pin.updateFramePlacement(model, data, fid).translation.copy()
            jac = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
            dx = jac @ dq
            f_e = wall.force(x) if wall is not None else zeros3
            x_c, dx_c, ddx_c = ref.evaluate(t)
            ddx_d = imp.acceleration(x_d, dx_d, x_c, dx_c, ddx_c, f_e)
            true = None
            if need_true:
                mass = pin.crba(model, data, q)
                cor = pin.computeCoriolisMatrix(model, data, q, dq)
                grav = pin.computeGeneralizedGravity(model, data, q)
                pin.computeJointJacobiansTimeVariation(model, data, q, dq)
                jac_dot = pin.getFrameJacobianTimeVariation(model, data, fid, _LWA)[:3]
                true = workspace_matrices(mass, cor, grav, jac, jac_dot, robot.max_condition)
            meas = Measurement(t_s=t, q_rad=q, dq_rad_s=dq, x_m=x, dx_m_s=dx, f_e_n=f_e, true_matrices=true)
            f_x = ctrl.force(meas, x_d, dx_d, ddx_d)
            tau = jac.T @ f_x
            row = (x_c, x_d, x, f_e, f_x)
            for key, value in zip(LOG_VECTOR_KEYS, row, strict=True):
                log[key][k] = value
            log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
            learned = ctrl.learned_matrices()
            if learned is not None and true is not None:
                log["err_Dx"][k] = np.linalg.norm(learned[0] - true[0])
                log["err_Cx"][k] = np.linalg.norm(learned[1] - true[1])
                log["err_Gx"][k] = np.linalg.norm(learned[2] - true[2])
                log["rel_err_Gx"][k] = log["err_Gx"][k] / max(np.linalg.norm(true[2]), 1e-12)
            if isinstance(ctrl, RBFAdaptiveController):
                log["weight_norm"][k] = ctrl.weight_norm()
            _guard(t, q, dq, x, x_d, f_x)
            for _ in range(scenario.substeps):
                q, dq = plant.step(q, dq, tau, h)
            x_d, dx_d = imp.step(x_d, dx_d, t, dt, ref, f_e)
            ctrl.advance(dt)
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(k, steps)
        k = steps
    except SingularityError as err:
        stopped = f"stopped at t = {k * dt:.3f} s: {err}"
    except _Diverged as err:
        stopped = f"stopped at t = {k * dt:.3f} s: {err}"
    except KeyboardInterrupt:
        stopped = f"interrupted at t = {k * dt:.3f} s"
    if progress is not None:
        progress(k, steps)
    done = k if stopped else steps
    log = {key: val[:done] for key, val in log.items()}
    result = Result(scenario=scenario, controller=kind, log=log, robot=robot, stopped=stopped,
                    metrics=compute_metrics(log, dt, time.perf_counter() - wall_start),
                    meta=_meta(scenario, kind, robot))
    if stopped:
        raise SimulationError(stopped, time_s=done * dt, result=result)
    return result


class _Diverged(Exception):
    pass


def _guard(t: float, q: FloatArray, dq: FloatArray, x: FloatArray, x_d: FloatArray, f_x: FloatArray) -> None:
    """Stop on a non-finite or runaway state or command (the quantity is named)."""
    for name, value in (("joint angles q", q), ("joint rates dq", dq), ("command F_x", f_x),
                        ("impedance trajectory x_d", x_d)):
        if not np.all(np.isfinite(value)):
            raise _Diverged(f"{name} became non-finite")
    if float(np.max(np.abs(dq))) > MAX_JOINT_RATE_RAD_S:
        raise _Diverged(f"a joint rate exceeded {MAX_JOINT_RATE_RAD_S:g} rad/s (dq = {np.round(dq, 2).tolist()})")
    error = float(np.linalg.norm(x_d - x))
    if error > MAX_ERROR_M:
        raise _Diverged(f"the tracking error |x_d - x| = {error:.3g} m exceeded {MAX_ERROR_M:g} m")


def compute_metrics(log: dict[str, FloatArray], dt_s: float, wall_seconds: float) -> dict[str, Any]:
    """The metrics of DESIGN.md (plus a few) from a log. NaN (nothing learned) becomes None in JSON."""
    steps = len(log["t"])
    imp_err = np.linalg.norm(log["x_d"] - log["x"], axis=1) if steps else np.zeros(0)
    ref_err = np.linalg.norm(log["x_c"] - log["x"], axis=1) if steps else np.zeros(0)
    force = np.linalg.norm(log["F_e"], axis=1) if steps else np.zeros(0)
    last = log["t"] >= (log["t"][-1] - 2.0) if steps else np.zeros(0, dtype=bool)

    def rms(a: FloatArray) -> float:
        return float(np.sqrt(np.mean(a**2))) if a.size else math.nan

    chatter = float(np.sum(np.linalg.norm(np.diff(log["F_x"], axis=0), axis=1)) / (steps * dt_s)) \
        if steps > 1 else math.nan
    metrics = {
        "rms_impedance_error_m": rms(imp_err),
        "max_impedance_error_m": float(imp_err.max()) if steps else math.nan,
        "rms_reference_error_m": rms(ref_err),
        "rms_impedance_error_last_2s_m": rms(imp_err[last]),
        "peak_force_N": float(force.max()) if steps else math.nan,
        "final_rel_err_Gx": float(log["rel_err_Gx"][-1]) if steps else math.nan,
        "final_err_Dx": float(log["err_Dx"][-1]) if steps else math.nan,
        "final_err_Cx": float(log["err_Cx"][-1]) if steps else math.nan,
        "chattering_N_per_s": chatter,
        "steps": steps,
        "sim_seconds": steps * dt_s,
        "wall_seconds": wall_seconds,
    }
    return {k: (None if isinstance(val, float) and not math.isfinite(val) else val) for k, val in metrics.items()}


def _meta(scenario: Scenario, controller: str, robot: Robot) -> dict[str, Any]:
    return {"scenario": scenario.name, "scenario_source": scenario.source, "controller": controller,
            "robot": robot.name, "dt_s": scenario.dt_s, "start": scenario.start, "seed": scenario.seed,
            "integrator": scenario.integrator, "substeps": scenario.substeps,
            "versions": {"rbfcontrol": __version__, "pinocchio": pin.__version__, "numpy": np.__version__}}


def meta_json(result: Result) -> str:
    return json.dumps(result.meta, sort_keys=True)
