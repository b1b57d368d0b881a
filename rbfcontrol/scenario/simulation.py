"""``simulate``: one scenario's closed loop, run, with its metrics and provenance (the public entry).

It builds the parts with :func:`rbfcontrol.scenario.build.build`, runs the
:class:`~rbfcontrol.sim.loop.ClosedLoop`, and returns a :class:`Result`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .._version import __version__
from ..control.controllers import Controller, RBFAdaptiveController
from ..control.learned_model import LearnedModel
from ..control.parameter_file import LearnedParameters
from ..control.parametric import ParametricController
from ..errors import SimulationError, UnknownNameError
from ..model.robot import Robot
from ..sim.heldout import HELDOUT_COUNT, States, heldout_states, relative_errors, summary
from ..sim.identification import capacity, ceiling
from ..sim.loop import ClosedLoop, LoopRun, Observer
from ..sim.metrics import compute_metrics
from ..sim.planning import posture_errors
from ..sim.plant import PlantLike
from .build import Parts, build, engine_key
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]
#: What ``simulate(engine=...)`` takes.
ENGINES = ("auto", "reference")
Logged = Callable[[dict[str, FloatArray], dict[str, FloatArray], dict[str, Any]], None]


@dataclass
class Result:
    """One closed-loop run: the log (the ``log.npz`` arrays of docs/outputs.md), its metrics and provenance.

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
    #: what the controller learned, at the end: the rbf networks, or the parametric controller's θ̂
    model: LearnedModel | LearnedParameters | None = field(default=None, repr=False)
    heldout: States | None = field(default=None, repr=False)  # the held-out states of the learning metrics
    snapshots: list[tuple[float, FloatArray]] = field(default_factory=list, repr=False)  # (t [s], weights)


def simulate(scenario: Scenario, controller: str | Controller | None = None, *,
             progress: Callable[[int, int], None] | None = None, log_true_matrices: bool = True,
             observer: Observer | None = None, observer_period_s: float = 0.04,
             plant: PlantLike | None = None, references: bool = False,
             snapshot_period_s: float | None = None, logged: Logged | None = None, engine: str = "auto") -> Result:
    """Run the closed loop of ``scenario`` and return its :class:`Result`.

    Args:
        scenario: a validated :class:`Scenario`.
        controller: ``"rbf"``, ``"pd"``, ``"exact"``, a :class:`Controller` instance, or None for the
            scenario's own.
        progress: called as ``progress(steps_done, steps_total)`` now and then.
        log_true_matrices: compute Pinocchio's D_x, C_x, G_x every step for ``err_*`` (the ``exact``
            controller needs them anyway).
        observer: called as ``observer(t_s, q_rad, x_m, x_d_m, f_e_n)`` every ``observer_period_s`` [s]
            of simulated time (e.g. a live viewer).
        plant: a stand-in for :class:`rbfcontrol.sim.plant.Plant` (``step(q, dq, tau, h)``).
        references: for an rbf controller, also compute the networks' offline capacity and the least-squares
            ceiling of the run's own data on the held-out states (:mod:`rbfcontrol.sim.identification`;
            seconds of work); the held-out errors themselves are always computed.
        snapshot_period_s: keep the rbf controller's weights every so many seconds [s] (``Result.snapshots``).
        engine: ``"auto"``, the compiled engine where its declaration implements the run
            (:mod:`rbfcontrol.sim.engine.declaration`), or ``"reference"``: one Python call a period and the plant
            in NumPy on Pinocchio's Python API, to check a compiled run against (``Result.meta["engine"]`` says
            which path ran).
        logged: called as ``logged(log, matrices, meta)`` (``Result``'s, ``meta`` with ``stopped``) as soon as the
            loop is done and its log complete, before the held-out errors and the metrics (the command starts
            drawing its figures then).

    Raises:
        SimulationError: the run stopped early; ``err.result`` holds the log so far.
    """
    wall_start = time.perf_counter()
    if engine not in ENGINES:
        raise UnknownNameError("engine", engine, ENGINES)
    parts = build(scenario, controller, plant=plant, native=engine == "auto")
    loop = parts.loop(log_true_matrices=log_true_matrices, fused=engine == "auto")
    run = loop.run(progress=progress, observer=observer, observer_period_s=observer_period_s,
                   snapshot_period_s=snapshot_period_s)
    result = result_of(parts, loop, run, wall_start, references=references, logged=logged)
    if run.stopped:
        raise SimulationError(run.stopped, time_s=run.steps_done * scenario.dt_s, result=result)
    return result


def result_of(parts: Parts, loop: ClosedLoop, run: LoopRun, wall_start: float, *, references: bool = False,
              logged: Logged | None = None) -> Result:
    """The :class:`Result` of a finished ``run`` of ``loop`` on ``parts`` (stopped or not: :func:`simulate` raises,
    a batch keeps it), its wall time counted from ``wall_start`` (``time.perf_counter()``): the posture error of a
    redundant arm, the metrics, and for an rbf controller what the networks learned on held-out states."""
    scenario = parts.scenario
    if parts.posture is not None:  # a redundant arm: how far the null space is from where the posture task holds it
        run.log["posture_error_rad"] = posture_errors(parts.robot, parts.plan, run.log["t"], run.log["q"])
    meta = _meta(scenario, loop.kind, parts.robot, parts.timing.substeps)
    meta["engine"] = engine_key(scenario, loop.engine).meta()
    if logged is not None:
        logged(run.log, run.matrices, dict(meta, stopped=run.stopped))
    metrics = compute_metrics(run.log, scenario.dt_s, time.perf_counter() - wall_start, scenario.wall)
    metrics["loop_seconds"] = run.loop_seconds  # the stepping alone, without set-up and planning
    metrics["stopped"] = run.stopped  # None, or where and why the run stopped early (as in metrics.json)
    model: LearnedModel | LearnedParameters | None = None
    held = None
    if isinstance(parts.controller, RBFAdaptiveController):  # what the networks learned, on held-out states
        robot, networks = loop.truth, parts.controller.networks  # "true": the plant's arm
        model = LearnedModel(networks, robot.name, robot.n, robot.ee_frame)
        held = _heldout(robot, run.log["q"], run.log["dq"], seed=scenario.seed)
        metrics.update(summary(relative_errors(networks, held), "heldout"))
        metrics["heldout_states"] = len(held)
        if references:
            metrics.update(summary(capacity(networks, robot, run.log["q"], run.log["dq"], held, seed=scenario.seed),
                                   "capacity"))
            metrics.update(summary(ceiling(networks, robot, run.log, scenario.dt_s, held), "ceiling"))
    if isinstance(parts.controller, ParametricController):  # what θ̂ says, on held-out states
        model = parts.controller.learned()
        held = _heldout(loop.truth, run.log["q"], run.log["dq"], seed=scenario.seed)
        errors = relative_errors(parts.controller.estimate(), held)
        definite = np.isfinite(errors["Dx"])  # θ̂'s D positive definite there (else NaN: parametric.py)
        metrics.update(summary({k: v[definite] for k, v in errors.items()}, "heldout"))
        metrics["heldout_states"] = int(definite.sum())
        metrics["indefinite_fraction"] = float(1.0 - definite.mean()) if definite.size else None
    return Result(scenario=scenario, controller=loop.kind, log=run.log, matrices=run.matrices, robot=parts.robot,
                  stopped=run.stopped, metrics=metrics, meta=meta, model=model, heldout=held, snapshots=run.snapshots)


def _heldout(robot: Robot, q_log: FloatArray, dq_log: FloatArray, *, seed: int) -> States:
    """The held-out states (:func:`rbfcontrol.sim.heldout.heldout_states`); on a serial chain of revolute joints
    in blocks (:func:`rbfcontrol.sim.heldout.heldout_states_many`: the same states, their true matrices to
    round-off, in a tenth of the time)."""
    from ..model.chain import Chain
    from ..model.true_matrices import TrueMatrices
    from ..sim.heldout import heldout_states_many

    chain = Chain.of(robot.model, robot.ee_id)
    if chain is None:
        return heldout_states(robot, q_log, dq_log, seed=seed)
    return heldout_states_many(TrueMatrices(robot, chain), robot.max_condition, q_log, dq_log, seed=seed,
                               count=HELDOUT_COUNT)


def arm_meta(robot: Robot) -> dict[str, Any]:
    """What the run chose about its arm (``meta["arm"]``, ``run.json``): its tool frame (``ee_frame_chosen``: by
    default, no ``robot.ee_frame`` given), every locked joint [rad or m], those locked by default, and the
    lines the command prints about them."""
    return {"ee_frame": robot.ee_frame, "ee_frame_chosen": robot.ee_frame_chosen,
            "locked_joints": dict(robot.locked_joints), "locked_by_default": sorted(robot.default_locked),
            "notes": list(robot.arm_notes)}


def _meta(scenario: Scenario, controller: str, robot: Robot, substeps: int) -> dict[str, Any]:
    return {"scenario": scenario.name, "scenario_source": scenario.source, "controller": controller,
            "robot": robot.name, "dt_s": scenario.dt_s, "start": scenario.start, "seed": scenario.seed,
            "integrator": scenario.integrator, "substeps": substeps, "arm": arm_meta(robot),
            "versions": {"rbfcontrol": __version__, "pinocchio": pin.__version__, "numpy": np.__version__}}
