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
from .kernels import rk4_combine, rk4_stage
from .rbf import GaussianLayer, centres, widths
from .robot import Robot, workspace_matrices
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: A run stops when the joint rates' norm exceeds this [rad/s], the tracking error exceeds MAX_ERROR_M [m] or
#: the adaptive weights' norm exceeds MAX_WEIGHT_NORM [-] (a drifting or diverging adaptive law).
MAX_JOINT_RATE_RAD_S = 100.0
MAX_ERROR_M = 1.0
MAX_WEIGHT_NORM = 1.0e6
#: Bound on ω h for the plant step h against the wall, ω = √(K_e / m_n) with m_n the smallest mass the
#: tip shows along the wall normal on the path. RK4 is stable to ω h ≈ 2.8; at 0.5 its error per step on
#: the contact oscillation is ~1e-4, which keeps the contact force smooth.
MAX_OMEGA_STEP = 0.5
PROGRESS_EVERY = 200  # steps between progress callbacks

LOG_VECTOR_KEYS = ("x_c", "x_d", "x", "F_e", "F_x")
LOG_JOINT_KEYS = ("q", "dq", "tau")
LOG_ERROR_KEYS = ("err_Dx", "err_Cx", "err_Gx")


@dataclass
class Result:
    """One closed-loop run: the log (DESIGN.md ``log.npz`` arrays), its metrics and provenance.

    ``log["F_e"]`` is the true contact force; ``F_e_measured`` (N, 3) is what the sensor gave the
    controller (noise, dropout). ``log`` also holds ``rel_err_Gx`` (N,) and ``weight_norm`` (N,); ``matrices``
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
    networks = RBFNetworks(layers[0], layers[1])
    if opt.initial == "fit":  # warm start: least squares to Pinocchio's matrices around the path
        from .fitting import fit, tube_samples

        fit(networks, tube_samples(scenario, robot, opt.fit_samples, seed=scenario.seed))
    return RBFAdaptiveController(gains=scenario.gains, adaptation=scenario.adaptation, networks=networks)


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


def reference_arrays(scenario: Scenario, times_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """x_c [m], ẋ_c [m/s], ẍ_c [m/s²] at ``times_s``, (N, 3) each."""
    samples = [scenario.trajectory.evaluate(float(t)) for t in times_s]
    return tuple(np.array([s[i] for s in samples]) for i in range(3))  # type: ignore[return-value]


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
        """q̈ [rad/s²] = ABA(q, q̇, τ - Jᵀ F_e), F_e = K_e δ n where the tip is δ > 0 inside the wall."""
        model, data = self.model, self.data
        if self.has_wall:
            pin.forwardKinematics(model, data, q)
            depth = self.normal.dot(pin.updateFramePlacement(model, data, self.fid).translation) - self.wall_pos
            if depth > 0.0:  # Jᵀ (k δ n) = k δ (nᵀ J)ᵀ
                jac = pin.computeFrameJacobian(model, data, q, self.fid, _LWA)[:3]
                tau = tau - (self.wall_k * depth) * self.normal.dot(jac)
        return pin.aba(model, data, q, dq, tau)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """Advance (q, q̇) by ``h`` [s] with τ held: RK4, or semi-implicit Euler."""
        if not self.rk4:
            dq_new = dq + h * self.accel(q, dq, tau)
            return q + h * dq_new, dq_new
        accel = self.accel
        a1 = accel(q, dq, tau)
        q2, v2 = rk4_stage(q, dq, dq, a1, 0.5 * h)
        a2 = accel(q2, v2, tau)
        q3, v3 = rk4_stage(q, dq, v2, a2, 0.5 * h)
        a3 = accel(q3, v3, tau)
        q4, v4 = rk4_stage(q, dq, v3, a3, h)
        a4 = accel(q4, v4, tau)
        return rk4_combine(q, dq, v2, v3, v4, a1, a2, a3, a4, h)  # type: ignore[no-any-return]


def plant_substeps(scenario: Scenario, robot: Robot, q_path: FloatArray) -> int:
    """Plant steps per control period: ``scenario.substeps``, or (``None``, 'auto') the fewest with
    ω h <= MAX_OMEGA_STEP against the wall. An explicit count that is too coarse is refused, with the
    step it would need."""
    wall = scenario.wall
    if wall is None or wall.stiffness_n_m <= 0:
        return scenario.substeps or 1
    n = wall.normal_array
    masses = []
    for q in q_path[:: max(1, len(q_path) // 200)]:
        jac = robot.jacobian_unchecked(q)
        mass = pin.crba(robot.model, robot.data, q)
        masses.append(1.0 / float(n @ jac @ np.linalg.solve(mass, jac.T @ n)))
    m_n = min(masses)
    omega = math.sqrt(wall.stiffness_n_m / m_n)
    h_max = MAX_OMEGA_STEP / omega
    needed = max(1, math.ceil(scenario.dt_s / h_max - 1e-9))
    if scenario.substeps is None:
        return needed
    if scenario.substeps < needed:
        from .errors import ScenarioError

        raise ScenarioError(
            f"{scenario.substeps} plant step(s) per period give h = {scenario.dt_s / scenario.substeps:.3g} s, "
            f"but the wall (K_e = {wall.stiffness_n_m:g} N/m against a tip mass of {m_n:.3g} kg, "
            f"ω = {omega:.3g} rad/s) needs h <= {h_max:.3g} s: use substeps >= {needed} or 'auto'",
            source=scenario.source, key="simulation.substeps")
    return scenario.substeps


class _ForceSensor:
    """The measured F_e: the true force with the scenario's noise and dropout (SensorFaults)."""

    def __init__(self, scenario: Scenario) -> None:
        self.faults = scenario.sensor
        self.rng = np.random.default_rng(scenario.seed)
        self.last = np.zeros(3)
        self.active = self.faults.noise_std_n > 0 or self.faults.dropout_s is not None

    def read(self, t_s: float, f_true: FloatArray) -> FloatArray:
        if not self.active:
            return f_true
        f = self.faults
        if f.dropout_s is not None and f.dropout_s[0] <= t_s < f.dropout_s[1]:
            return self.last.copy() if f.dropout_mode == "hold" else np.zeros(3)
        value = f_true + self.rng.normal(0.0, f.noise_std_n, 3) if f.noise_std_n > 0 else f_true
        self.last = value
        return value


def add_payload(robot: Robot, mass_kg: float, offset_m: FloatArray) -> None:
    """Attach a point mass [kg] at ``offset_m`` [m] in the end-effector frame to the body that carries it
    (the plant's model is changed in place: from now on D, C, G and ABA include it)."""
    frame = robot.model.frames[robot.ee_id]
    lever = frame.placement.act(np.asarray(offset_m, dtype=float))
    joint = frame.parentJoint
    robot.model.inertias[joint] = robot.model.inertias[joint] + pin.Inertia(mass_kg, lever, np.zeros((3, 3)))


def simulate(scenario: Scenario, controller: str | Controller | None = None, *,
             progress: Callable[[int, int], None] | None = None, log_true_matrices: bool = True,
             observer: Callable[[float, FloatArray, FloatArray, FloatArray, FloatArray], None] | None = None,
             observer_period_s: float = 0.04) -> Result:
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
    substeps = plant_substeps(scenario, robot, q_path)
    plant = _Plant(robot, scenario)
    sensor = _ForceSensor(scenario)
    payload = scenario.payload
    payload_step = int(round(payload.time_s / scenario.dt_s)) if payload is not None else -1
    wall, imp = scenario.wall, scenario.impedance
    dt = scenario.dt_s
    steps = int(round(scenario.duration_s / dt))
    h = dt / substeps
    n = robot.n
    log = {k: np.full((steps, 3), np.nan) for k in (*LOG_VECTOR_KEYS, "F_e_measured")}
    log.update({k: np.full((steps, n), np.nan) for k in LOG_JOINT_KEYS})
    log.update({k: np.full(steps, np.nan) for k in (*LOG_ERROR_KEYS, "rel_err_Gx", "weight_norm")})
    log["t"] = np.arange(steps) * dt
    # learned and true matrices per step; their differences' norms are taken once, after the run
    mats = {k: np.full((steps, 3, 3), np.nan) for k in ("Dx", "Cx", "Dx_hat", "Cx_hat")}
    mats.update({k: np.full((steps, 3), np.nan) for k in ("Gx", "Gx_hat")})
    # the reference at every sampling instant, and at the end of the last period
    ref_x, ref_v, ref_a = reference_arrays(scenario, np.arange(steps + 1) * dt)
    log["x_c"][:] = ref_x[:steps]
    # impedance model: exact discretization in the offset ε = x_c - x_d (see ImpedanceModel.discretize)
    phi, gam = imp.discretize(dt)
    eps = np.vstack((ref_x[0] - x_d, ref_v[0] - dx_d))  # (2, 3): ε and ε̇ per axis
    inv_m, b_m, k_m = 1.0 / imp.mass_kg, imp.damping_n_s_m, imp.stiffness_n_m
    zeros3 = np.zeros(3)
    is_rbf = isinstance(ctrl, RBFAdaptiveController)
    observer_every = max(1, int(round(observer_period_s / dt)))
    stopped: str | None = None
    k = 0
    try:
        for k in range(steps):
            t = k * dt
            if k == payload_step and payload is not None:
                add_payload(robot, payload.mass_kg, np.asarray(payload.offset_m))
            pin.computeJointJacobians(model, data, q)
            x = pin.updateFramePlacement(model, data, fid).translation.copy()
            jac = pin.getFrameJacobian(model, data, fid, _LWA)[:3]
            dx = jac @ dq
            f_true = wall.force(x) if wall is not None else zeros3
            f_e = sensor.read(t, f_true)  # what the controller and the impedance model see
            x_d = ref_x[k] - eps[0]
            dx_d = ref_v[k] - eps[1]
            # eq. (16): M (ẍ_c - ẍ_d) = F_e - B (ẋ_c - ẋ_d) - K (x_c - x_d)
            ddx_d = ref_a[k] - inv_m * (f_e - b_m * eps[1] - k_m * eps[0])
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
            log["x_d"][k], log["x"][k], log["F_e"][k], log["F_x"][k] = x_d, x, f_true, f_x
            log["F_e_measured"][k] = f_e
            log["q"][k], log["dq"][k], log["tau"][k] = q, dq, tau
            if true is not None:
                mats["Dx"][k], mats["Cx"][k], mats["Gx"][k] = true
                if (learned := ctrl.learned_matrices()) is not None:
                    mats["Dx_hat"][k], mats["Cx_hat"][k], mats["Gx_hat"][k] = learned
            if is_rbf:
                log["weight_norm"][k] = wnorm = ctrl.weight_norm()  # type: ignore[attr-defined]
                if not wnorm < MAX_WEIGHT_NORM:
                    raise _Diverged(f"the adaptive weights' norm reached {wnorm:.3g} (bound {MAX_WEIGHT_NORM:g})")
            _guard(q, dq, x, x_d, f_x)
            for _ in range(substeps):
                q, dq = plant.step(q, dq, tau, h)
            eps = phi @ eps + np.outer(gam, f_e)
            ctrl.advance(dt)
            if progress is not None and k % PROGRESS_EVERY == 0:
                progress(k, steps)
            if observer is not None and k % observer_every == 0:
                observer(t, q, x, x_d, f_e)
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
    mats = {key: val[:done] for key, val in mats.items()}
    for name in ("Dx", "Cx", "Gx"):  # NaN where the controller learns none
        axes = (1, 2) if name != "Gx" else (1,)
        log[f"err_{name}"] = np.sqrt(np.sum((mats[f"{name}_hat"] - mats[name]) ** 2, axis=axes))
    log["rel_err_Gx"] = log["err_Gx"] / np.maximum(np.linalg.norm(mats["Gx"], axis=1), 1e-12)
    result = Result(scenario=scenario, controller=kind, log=log, matrices=mats, robot=robot, stopped=stopped,
                    metrics=compute_metrics(log, dt, time.perf_counter() - wall_start),
                    meta=_meta(scenario, kind, robot, substeps))
    if stopped:
        raise SimulationError(stopped, time_s=done * dt, result=result)
    return result


class _Diverged(Exception):
    pass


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


def meta_json(result: Result) -> str:
    return json.dumps(result.meta, sort_keys=True)
