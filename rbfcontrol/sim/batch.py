"""The closed loop of B episodes stepped in lock-step (:class:`BatchLoop`): the same arm, control period,
duration and reference, and the same controller kind and network shapes, differing in gains, adaptation gains,
initial weights, wall, impedance model and sensor noise.

Each control period is the single loop's (:mod:`rbfcontrol.sim.loop`) for every episode at once: the control
half in one compiled call (:func:`rbfcontrol.sim.engine.batch_kernels.batch_control`), each episode's plant by the
single run's compiled plant (``plant_step.cpp``, one per episode and wall, all stepped in one compiled call:
``plant_steps``; where it is not built, :class:`~rbfcontrol.sim.plant.Plant`'s NumPy reference, episode by
episode), then the impedance state and the weights (``batch_advance``). The
``exact`` controller's true D_x, C_x, G_x come from :class:`rbfcontrol.model.true_matrices.TrueMatrices` each period;
for ``pd`` and ``rbf`` those of the learned-vs-true log are computed in one pass after the run. An episode that
diverges or nears a singularity stops alone, with the single run's message; the others go on. Each episode
gives the :class:`~rbfcontrol.sim.loop.LoopRun` its single run gives, to round-off.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..control.controllers import Controller, ExactController, PDController, RBFAdaptiveController
from ..control.environment import Wall
from ..control.impedance import ImpedanceModel
from ..errors import SingularityError
from ..model.chain import Chain
from ..model.operational import check_jacobian
from ..model.robot import Robot
from ..model.true_matrices import TrueMatrices
from .engine import batch_kernels as kern
from .engine.declaration import COMPILED, REFERENCE, Engine, batch_gap
from .engine.native_plant import NativeStep
from .engine.native_plant import gap as gap_of_plant
from .guards import MAX_WEIGHT_NORM, Diverged, InterruptFlag, guard
from .loop import LOG_JOINT_KEYS, LOG_VECTOR_KEYS, LoopRun, SampledReference, StartState, Timing
from .plant import ForceSensor, Plant

FloatArray = npt.NDArray[np.float64]
NOISE_CHUNK = 1000  # control periods of sensor noise drawn at a time (the same stream as one draw a period)
KINDS = {"pd": kern.PD, "exact": kern.EXACT, "rbf": kern.RBF}
_VECTOR_ROWS = dict(zip((*LOG_VECTOR_KEYS[1:], *LOG_JOINT_KEYS), range(8), strict=True))  # x_c is the reference


@dataclass(frozen=True)
class Episode:
    """One run of a batch: its controller (``pd``, ``exact``, or ``rbf`` with the tracking law of eq. 23),
    impedance model, wall (or None), force sensor (noise only) and start state."""

    controller: Controller
    impedance: ImpedanceModel
    wall: Wall | None
    sensor: ForceSensor
    start: StartState


def batch_problem(robot: Robot, controller: Controller, sensor: ForceSensor) -> Engine | None:
    """Why a run of ``controller`` on ``robot`` cannot be an episode of a batch, or None if it can: the engine's
    declaration (:func:`rbfcontrol.sim.engine.declaration.batch_gap`) asked of these objects."""
    if type(controller) not in (PDController, ExactController, RBFAdaptiveController):
        return Engine.fallback("controller_object", f"{type(controller).__name__} (a batch: pd, exact, rbf)")
    law = controller.law.name if isinstance(controller, RBFAdaptiveController) else "tracking"
    return batch_gap(controller.name, law, payload=False, sensor_dropout=sensor.faults.dropout_s is not None,
                     joints=robot.n, serial_chain=Chain.of(robot.model, robot.ee_id) is not None)


class BatchLoop:
    """B episodes of one arm in lock-step (module docstring); ``integrator`` ``rk4`` or ``euler``, ``threads`` of
    Pinocchio's parallel algorithms (1: a sweep runs one worker process per core).

    Raises:
        ValueError: an episode :func:`batch_problem` refuses, or episodes of different controllers or networks.
    """

    def __init__(self, robot: Robot, episodes: Sequence[Episode], reference: SampledReference, timing: Timing,
                 integrator: str = "rk4", *, threads: int = 1) -> None:
        if not episodes:
            raise ValueError("a batch needs at least one episode")
        for ep in episodes:
            if (why := batch_problem(robot, ep.controller, ep.sensor)) is not None:
                raise ValueError(why.cause)
        kinds = {ep.controller.name for ep in episodes}
        if len(kinds) != 1:
            raise ValueError(f"one controller per batch, got {sorted(kinds)}")
        chain = Chain.of(robot.model, robot.ee_id)
        assert chain is not None
        self.robot, self.chain, self.episodes, self.timing = robot, chain, list(episodes), timing
        self.kind = kinds.pop()
        self.code = KINDS[self.kind]
        self.threads = threads
        self.truth = TrueMatrices(robot, chain, threads)
        # each episode's plant: the single run's compiled one (its own copy of the arm and its wall), else, where
        # the C++ plant cannot step this arm here, the NumPy reference
        gap = gap_of_plant(robot)
        self.plants = [step for ep in episodes if (step := NativeStep.of(robot, ep.wall, integrator)) is not None] \
            if gap is None else []
        self.reference_plants = [] if gap is None else [Plant(robot, ep.wall, integrator, native=False)
                                                         for ep in episodes]
        if self.plants:  # what the compiled call takes: rbf_plant_step's address, each episode's plant
            self.step_fn, self.integrator_code = self.plants[0].addresses[0], self.plants[0].integrator
            self.handles = np.array([step.addresses[2] for step in self.plants], dtype=np.int64)
        plant = "the single run's C++ one" if gap is None else "on Pinocchio's Python API"
        cause = f"an episode of a batch of {len(episodes)} (rbfcontrol.sim.batch: the control half compiled, each " \
                f"episode's plant {plant})"
        #: the path of the batch's episodes (:mod:`rbfcontrol.sim.engine.declaration`)
        self.engine = Engine(COMPILED, cause=cause) if gap is None else Engine(REFERENCE, gap.feature,
                                                                                f"{gap.cause}; {cause}")
        count, steps = len(episodes), timing.steps
        self.count = count
        self.ref_x, self.ref_v, self.ref_a = reference.x_m, reference.dx_m_s, reference.ddx_m_s2
        self.par = np.array([_parameters(ep, timing.dt_s, robot.max_condition) for ep in episodes])
        self.q = np.array([ep.start.q_rad for ep in episodes], dtype=float)
        self.dq = np.array([ep.start.dq_rad_s for ep in episodes], dtype=float)
        self.eps = np.array([np.vstack((self.ref_x[0] - ep.start.x_d_m, self.ref_v[0] - ep.start.dx_d_m_s))
                             for ep in episodes])
        self.nets = _Networks([ep.controller for ep in episodes])
        self.vec_log = np.full((10, count, steps, 3), np.nan)
        self.mat_log = np.full((4, count, steps, 3, 3), np.nan)
        self.wnorm_log = np.full((count, steps), np.nan)
        self.active = np.ones(count, dtype=np.int64)
        self.done = np.full(count, steps, dtype=np.int64)
        self.stopped: list[str | None] = [None] * count
        self.noise = np.zeros((count, NOISE_CHUNK if self.par[:, kern.NOISE_STD].any() else 1, 3))
        shape = (count, 3)
        self.f_e, self.r, self.jac = np.zeros(shape), np.zeros(shape), np.zeros((count, 3, 3))
        self.bound, self.tau, self.flags = np.zeros(count), np.zeros(shape), np.zeros(count, dtype=np.int64)
        self.lam, self.mu, self.p = np.zeros((count, 3, 3)), np.zeros((count, 3, 3)), np.zeros(shape)
        self.true_bound = np.zeros(count)

    def control(self, k: int) -> None:
        """Steps 1-4 of the loop at t_k for every running episode; an episode that must stop, stops."""
        if self.noise.shape[1] > 1 and k % NOISE_CHUNK == 0:
            for b, ep in enumerate(self.episodes):
                if self.active[b] and ep.sensor.faults.noise_std_n > 0:
                    self.noise[b] = ep.sensor.rng.normal(0.0, ep.sensor.faults.noise_std_n, (NOISE_CHUNK, 3))
        if self.code == kern.EXACT:
            self.lam, self.mu, self.p, self.true_bound = self.truth.workspace(self.q, self.dq)
        c, n = self.chain, self.nets
        flagged = kern.batch_control(
            k, self.code, c.place_rot, c.place_pos, c.axes, c.ee_pos, self.ref_x, self.ref_v, self.ref_a, self.par,
            self.active, self.q, self.dq, self.eps, self.noise, k % self.noise.shape[1], self.lam, self.mu, self.p,
            self.true_bound, n.cq, n.nbq, n.cz, n.nbz, n.wd, n.wc, n.wg, n.rd, n.rc, n.rg, n.c_form, self.f_e, self.r,
            self.jac, self.bound, self.tau, self.vec_log, self.mat_log, self.wnorm_log, self.flags)
        if flagged:
            for flagged_b in np.flatnonzero(self.flags):
                why = self._why(int(flagged_b), k)
                if why is not None:
                    self._stop(int(flagged_b), k, f"stopped at t = {k * self.timing.dt_s:.3f} s: {why}")

    def _why(self, b: int, k: int) -> str | None:
        """The single loop's reason to stop episode b at step k, in its order of checks (None: none holds)."""
        flags, q, dq = int(self.flags[b]), self.q[b].copy(), self.dq[b].copy()
        if flags & kern.SINGULAR:  # the single loop's check: the dynamics' for exact, cond(J) alone otherwise
            try:
                if self.code == kern.EXACT:
                    self.robot.operational_space_unchecked(q, dq, self.jac[b].copy())
                else:
                    check_jacobian(self.jac[b].copy(), self.robot.max_condition)
            except SingularityError as err:
                return str(err)
        if flags & kern.WEIGHTS:
            return f"the adaptive weights' norm reached {self.wnorm_log[b, k]:.3g} (bound {MAX_WEIGHT_NORM:g})"
        if flags & kern.GUARD:
            log = self.vec_log[:, b, k]
            try:
                guard(q, dq, log[kern.X].copy(), log[kern.X_D].copy(), log[kern.F_X].copy())
            except Diverged as err:
                return str(err)
        return None

    def _stop(self, b: int, k: int, why: str) -> None:
        """Episode b stops at step k (its log keeps steps 0..k-1); its plant state is parked at its start."""
        self.active[b], self.done[b], self.stopped[b] = 0, k, why
        self.q[b], self.dq[b] = self.episodes[b].start.q_rad, 0.0

    def advance(self) -> None:
        """Steps 5-6 for every running episode: the plant under τ held for dt, the impedance state, the weights."""
        substeps, par, act = self.timing.substeps, self.par, self.active
        h = self.timing.dt_s / substeps
        q, dq, tau = self.q, self.dq, self.tau
        if self.plants:
            failed = kern.plant_steps(self.step_fn, self.handles, act, q, dq, tau, h, substeps, self.integrator_code)
            if failed >= 0:
                raise RuntimeError(f"the compiled plant of episode {failed} failed (a C++ exception in Pinocchio)")
        else:
            for b, plant in enumerate(self.reference_plants):
                if act[b]:
                    for _ in range(substeps):
                        q[b], dq[b] = plant.step(q[b], dq[b], tau[b], h)
        n = self.nets
        kern.batch_advance(self.code, par, act, self.eps, self.f_e, self.r, n.wd, n.wc, n.wg, n.rd, n.rc, n.rg,
                           self.timing.dt_s)

    def run(self) -> list[LoopRun]:
        """Step every episode to the end or until it stops; Ctrl-C stops those still running."""
        dt = self.timing.dt_s
        k = 0
        with InterruptFlag() as interrupt:
            start = time.perf_counter()
            try:
                for k in range(self.timing.steps):
                    if interrupt.raised:
                        raise KeyboardInterrupt
                    if not self.active.any():
                        break
                    self.control(k)
                    self.advance()
            except KeyboardInterrupt:
                for b in np.flatnonzero(self.active):
                    self._stop(int(b), k, f"interrupted at t = {k * dt:.3f} s")
            seconds = time.perf_counter() - start
        if self.code != kern.EXACT:
            self._true_matrices()
        self.nets.write_back([ep.controller for ep in self.episodes])
        return [self._finish(b, seconds / self.count) for b in range(self.count)]

    def _true_matrices(self) -> None:
        """Pinocchio's D_x, C_x, G_x at every logged state of every episode, in one pass."""
        done = self.done
        q = np.concatenate([self.vec_log[kern.Q, b, :done[b]] for b in range(self.count)])
        dq = np.concatenate([self.vec_log[kern.DQ, b, :done[b]] for b in range(self.count)])
        lam, mu, p, _ = self.truth.workspace(q, dq)
        at = 0
        for b in range(self.count):
            rows = slice(at, at + done[b])
            self.mat_log[kern.D_TRUE, b, :done[b]], self.mat_log[kern.C_TRUE, b, :done[b]] = lam[rows], mu[rows]
            self.vec_log[kern.G_TRUE, b, :done[b]] = p[rows]
            at += done[b]

    def _finish(self, b: int, loop_seconds: float) -> LoopRun:
        """Episode b's :class:`LoopRun`, as :meth:`rbfcontrol.sim.loop.ClosedLoop.finish` makes it."""
        done = int(self.done[b])  # copies: an episode's Result does not hold its whole batch's logs
        log = {"x_c": self.ref_x[:done].copy()}
        log.update({key: self.vec_log[row, b, :done].copy() for key, row in _VECTOR_ROWS.items()})
        log["weight_norm"] = self.wnorm_log[b, :done].copy()
        log["t"] = np.arange(self.timing.steps, dtype=float)[:done] * self.timing.dt_s
        mat, vec = self.mat_log, self.vec_log
        mats = {"Dx": mat[kern.D_TRUE, b, :done].copy(), "Cx": mat[kern.C_TRUE, b, :done].copy(),
                "Dx_hat": mat[kern.D_HAT, b, :done].copy(), "Cx_hat": mat[kern.C_HAT, b, :done].copy(),
                "Gx": vec[kern.G_TRUE, b, :done].copy(), "Gx_hat": vec[kern.G_HAT, b, :done].copy()}
        for name in ("Dx", "Cx", "Gx"):
            axes = (1, 2) if name != "Gx" else (1,)
            log[f"err_{name}"] = np.sqrt(np.sum((mats[f"{name}_hat"] - mats[name]) ** 2, axis=axes))
            log[f"rel_err_{name}"] = log[f"err_{name}"] / np.maximum(np.sqrt(np.sum(mats[name] ** 2, axis=axes)),
                                                                       1e-12)
        return LoopRun(log=log, matrices=mats, stopped=self.stopped[b], steps_done=done, loop_seconds=loop_seconds)


class _Networks:
    """The rbf episodes' layers, weights and rates stacked (B, ...), or empty stand-ins for pd and exact."""

    def __init__(self, controllers: Sequence[Controller]) -> None:
        rbf = [c for c in controllers if isinstance(c, RBFAdaptiveController)]
        if not rbf:
            self.cq = self.cz = np.zeros((len(controllers), 0, 3))
            self.nbq = self.nbz = np.zeros((len(controllers), 0))
            self.wd = self.wc = self.rd = self.rc = np.zeros((len(controllers), 3, 3, 0))
            self.wg = self.rg = np.zeros((len(controllers), 3, 0))
            self.c_form = 0
            return
        nets = [c.networks for c in rbf]
        shapes = {(n.d.layer.centres.shape, n.c.layer.centres.shape, n.c_form) for n in nets}
        if len(shapes) != 1:
            raise ValueError(f"the networks of a batch must have one shape, got {sorted(shapes)}")
        self.cq = np.array([n.d.layer.centres for n in nets])
        self.nbq = np.array([n.d.layer.neg_half_inv_b2 for n in nets])
        self.cz = np.array([n.c.layer.centres for n in nets])
        self.nbz = np.array([n.c.layer.neg_half_inv_b2 for n in nets])
        self.wd, self.wc, self.wg = (np.array([n.split(n.flat)[i] for n in nets]) for i in range(3))
        self.rd, self.rc, self.rg = np.zeros_like(self.wd), np.zeros_like(self.wc), np.zeros_like(self.wg)
        self.c_form = 0 if nets[0].c_form == "z" else 1

    def write_back(self, controllers: Sequence[Controller]) -> None:
        """Each rbf controller's networks take their episode's final weights."""
        for b, ctrl in enumerate(c for c in controllers if isinstance(c, RBFAdaptiveController)):
            wd, wc, wg = ctrl.networks.split(ctrl.networks.flat)
            wd[...], wc[...], wg[...] = self.wd[b], self.wc[b], self.wg[b]


def _parameters(ep: Episode, dt_s: float, max_condition: float) -> FloatArray:
    """An episode's row of the parameter table (:mod:`rbfcontrol.sim.engine.batch_kernels`)."""
    row = np.zeros(kern.N_PARAMS)
    g = ep.controller.gains
    row[[kern.LAMBDA, kern.K_GAIN, kern.K_S, kern.BOUNDARY]] = (g.lambda_1_s, g.k_n_s_m, g.k_s_n, g.boundary_layer_m_s)
    if isinstance(ep.controller, RBFAdaptiveController):
        a = ep.controller.adaptation
        row[kern.GAMMA:kern.DEAD_ZONE + 1] = (a.gamma, a.m, a.n, a.sigma_1_s, a.projection, a.dead_zone_m_s)
    if ep.wall is not None:
        row[kern.WALL_K], row[kern.WALL_P] = ep.wall.stiffness_n_m, ep.wall.position_m
        row[kern.WALL_N:kern.WALL_N + 3] = ep.wall.normal_array
    imp = ep.impedance
    row[[kern.INV_M, kern.B_M, kern.K_M]] = (1.0 / imp.mass_kg, imp.damping_n_s_m, imp.stiffness_n_m)
    phi, gam = imp.discretize(dt_s)
    row[kern.PHI:kern.PHI + 4], row[kern.GAM:kern.GAM + 2] = phi.ravel(), gam
    row[kern.NOISE_STD], row[kern.MAX_COND] = ep.sensor.faults.noise_std_n, max_condition
    return row
