"""``simulate_batch``: many scenarios, the runs that can share a batch stepped together, the others alone.

Runs share a batch (:class:`rbfcontrol.sim.batch.BatchLoop`) when they have the same arm, reference, control
period, duration, controller kind, integrator, plant steps per period and network shapes; they may differ in
the gains, the adaptation gains, the initial weights, the wall, the impedance model and the sensor's noise
(σ, seed). The arm is built once per group and each distinct path (wall, impedance model, start) planned once.
A run with anything else (3+ joints of another kind, the laws ``composite`` and ``rls``, a payload, a sensor
dropout) runs alone through :func:`rbfcontrol.scenario.simulation.simulate`. Either way its :class:`Result`
is the one ``simulate`` gives, to round-off (``tests/test_batch.py``), except that a run that stops is a Result
with ``stopped`` set, not an exception, and that its timings (``wall_seconds``, ``loop_seconds``) are its
share of its batch's.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from ..control.controllers import Controller, RBFAdaptiveController
from ..control.laws import make_law
from ..control.learned_model import LearnedModel
from ..control.networks import RBFNetworks
from ..errors import InputError, RbfControlError, SimulationError
from ..model.robot import Robot
from ..sim.batch import BatchLoop, Episode, batch_problem
from ..sim.engine.declaration import Engine, batch_gap
from ..sim.heldout import HELDOUT_COUNT, heldout_states_many, relative_errors, summary
from ..sim.loop import SampledReference, StartState, Timing
from ..sim.metrics import compute_metrics
from ..sim.planning import Plan
from ..sim.plant import ForceSensor
from .build import engine_key, make_controller, make_networks, make_robot, plan_run, plant_substeps
from .scenario import Scenario
from .simulation import Result, _meta, simulate
from .stability import check_control_period, smallest_task_inertia

#: Episodes per batch, at most; and control periods of all its episodes together (its logs hold ~540 B a period:
#: 400 000 periods are ~220 MB, e.g. 40 runs of 10 s at 1 kHz).
MAX_BATCH = 256
MAX_EPISODE_STEPS = 400_000
Outcome = Result | RbfControlError


def simulate_batch(scenarios: Iterable[Scenario], controller: str | None = None) -> list[Result]:
    """Run every scenario (module docstring) and return their Results in the input order.

    Args:
        scenarios: validated :class:`Scenario` s, at least one.
        controller: ``"rbf"``, ``"pd"`` or ``"exact"`` for every run, or None for each scenario's own.

    Raises:
        InputError: no scenario, or an item that is not a :class:`Scenario`.
        RbfControlError: a scenario refused before it steps (an infeasible path, a value the controller cannot
            take): the runs that share batches are all prepared before any of them steps, so such an error
            comes before any batch runs (a run alone may have run by then).
    """
    scenarios = checked(scenarios)
    outcomes = batch_outcomes(scenarios, controller, fail_fast=True)
    return [o for o in outcomes if isinstance(o, Result)]


def checked(scenarios: Iterable[Scenario]) -> list[Scenario]:
    """The scenarios as a list, refused (:class:`InputError`) if empty or if one is not a :class:`Scenario`."""
    if isinstance(scenarios, Scenario | str) or not isinstance(scenarios, Iterable):
        raise InputError(f"expects a list of Scenario, got a {type(scenarios).__name__}", source="simulate_batch")
    items = list(scenarios)
    if not items:
        raise InputError("needs at least one scenario, got none", source="simulate_batch")
    for i, sc in enumerate(items):
        if not isinstance(sc, Scenario):
            raise InputError(f"is a {type(sc).__name__}, not a Scenario (Scenario.load(name_or_path) makes one)",
                             source="simulate_batch", key=f"scenarios[{i}]")
    return items


def batch_outcomes(scenarios: Iterable[Scenario], controller: str | None = None, *, fail_fast: bool = False,
                   max_batch: int = MAX_BATCH) -> list[Outcome]:
    """Each scenario's Result, or the error that refused it (raised instead with ``fail_fast``)."""
    scenarios = list(scenarios)
    outcomes: dict[int, Outcome] = {}
    groups: dict[tuple[object, ...], list[int]] = {}
    alone: dict[int, Engine] = {}  # runs that share no batch, and why (the engine's declaration)
    for i, sc in enumerate(scenarios):
        kind = controller or sc.controller
        gap = batch_gap(kind, sc.law, payload=sc.payload is not None, sensor_dropout=sc.sensor.dropout_s is not None)
        if gap is None:
            key = (repr(sorted(sc.robot.items())), repr(sc.trajectory), sc.dt_s, sc.duration_s, kind, sc.integrator)
            groups.setdefault(key, []).append(i)
        else:
            alone[i] = gap
    prepared: list[list[_Run]] = []
    for members in groups.values():
        runs = _prepare(scenarios, members, controller, outcomes, fail_fast)
        for run in runs:
            if (gap := batch_problem(run.robot, run.episode.controller, run.episode.sensor)) is not None:
                alone[run.index] = gap
        prepared += _split([r for r in runs if r.index not in alone], max_batch)
    for i in sorted(alone):
        outcomes[i] = _alone(scenarios[i], controller, fail_fast, engine_key(scenarios[i], alone[i]))
    for runs in prepared:
        for run, result in zip(runs, _run_batch(runs), strict=True):
            outcomes[run.index] = result
    return [outcomes[i] for i in range(len(scenarios))]


@dataclass(eq=False)
class _Run:
    """A scenario ready for a batch: its place in the input, parts and timing."""

    index: int
    scenario: Scenario
    robot: Robot
    episode: Episode
    timing: Timing
    reference: SampledReference
    key: tuple[object, ...]


def _prepare(scenarios: Sequence[Scenario], members: list[int], controller: str | None,
             outcomes: dict[int, Outcome], fail_fast: bool) -> list[_Run]:
    """The parts of a group's runs: one arm, one plan per distinct path, networks built once per distinct
    layout; a run refused here is an outcome (or raised with ``fail_fast``)."""
    robot: Robot | None = None
    plans: dict[tuple[object, ...], Plan] = {}
    networks: dict[tuple[object, ...], RBFNetworks] = {}
    substeps: dict[tuple[object, ...], int] = {}
    inertia: dict[tuple[object, ...], float] = {}  # Λ_min [kg] of each path (the control period's check)
    reference: SampledReference | None = None
    runs = []
    for i in members:
        sc = scenarios[i]
        kind = controller or sc.controller
        try:
            robot = robot or make_robot(sc)
            path_key = (repr(sc.wall), repr(sc.impedance), sc.start, repr(sc.robot.get("ik_seed_deg")),
                        repr(sc.posture))
            if path_key not in plans:
                plans[path_key] = plan_run(sc, robot)
            run_plan = plans[path_key]
            ctrl = _controller(sc, kind, robot, run_plan, networks, path_key)
            step_key = (path_key, sc.substeps)
            if step_key not in substeps:
                substeps[step_key] = plant_substeps(sc, robot, run_plan.q_path_rad)
            if path_key not in inertia:
                inertia[path_key] = smallest_task_inertia(robot, run_plan.q_path_rad)
            check_control_period(sc, robot, run_plan.q_path_rad, lam_min_kg=inertia[path_key])  # as build() does
            timing = Timing(dt_s=sc.dt_s, steps=round(sc.duration_s / sc.dt_s), substeps=substeps[step_key])
            reference = reference or SampledReference.of(sc.trajectory, timing)
        except RbfControlError as err:
            if fail_fast:
                raise
            outcomes[i] = err
            continue
        p = run_plan
        episode = Episode(ctrl, sc.impedance, sc.wall, ForceSensor(sc.sensor, sc.seed),
                          StartState(p.q0_rad, p.dq0_rad_s, p.x_d0_m, p.dx_d0_m_s))
        shape = _shape(ctrl)
        runs.append(_Run(i, sc, robot, episode, timing, reference, (timing.substeps, shape)))
    return runs


def _controller(sc: Scenario, kind: str, robot: Robot, run_plan: Plan, cache: dict[tuple[object, ...], RBFNetworks],
                path_key: tuple[object, ...]) -> Controller:
    """:func:`rbfcontrol.scenario.build.make_controller`, with an rbf controller's networks built once for the
    runs that share their layout and initial weights (each run gets its own copy of the weights)."""
    if kind != "rbf":
        return make_controller(sc, kind, robot, run_plan)
    key = (path_key, repr(sc.rbf), sc.seed if sc.rbf.initial == "fit" else None)
    if key not in cache:
        cache[key] = make_networks(sc, robot, run_plan)
    base = cache[key]
    nets = RBFNetworks(base.d.layer, base.c.layer, base.flat.copy(), base.c_form)
    return RBFAdaptiveController(gains=sc.gains, adaptation=sc.adaptation, networks=nets,
                                 law=make_law(sc.law, nets, sc.prediction))


def _shape(ctrl: Controller) -> tuple[object, ...]:
    if not isinstance(ctrl, RBFAdaptiveController):
        return ()
    net = ctrl.networks
    return net.d.layer.centres.shape, net.c.layer.centres.shape, net.c_form


def _split(runs: list[_Run], max_batch: int) -> list[list[_Run]]:
    """The runs in batches of one key (plant steps, network shapes), each of at most ``max_batch`` episodes and
    :data:`MAX_EPISODE_STEPS` control periods."""
    by_key: dict[tuple[object, ...], list[_Run]] = {}
    for run in runs:
        by_key.setdefault(run.key, []).append(run)
    batches = []
    for members in by_key.values():
        size = max(1, min(max_batch, MAX_EPISODE_STEPS // max(1, members[0].timing.steps)))
        batches += [members[i:i + size] for i in range(0, len(members), size)]
    return batches


def _alone(scenario: Scenario, controller: str | None, fail_fast: bool, why: Engine) -> Outcome:
    """A run that shares no batch, through ``simulate``; a stopped run is its Result. Its meta says why it ran
    alone (``batch_fallback``: the key and the cause, as ``engine``'s)."""
    try:
        result = simulate(scenario, controller)
        result.meta["batch_fallback"] = why.meta()
        return result
    except SimulationError as err:
        if isinstance(err.result, Result):
            err.result.meta["batch_fallback"] = why.meta()
            return err.result
        if fail_fast:
            raise
        return err
    except RbfControlError as err:
        if fail_fast:
            raise
        return err


def _run_batch(runs: list[_Run]) -> list[Result]:
    """Step one batch and make each episode's Result as ``simulate`` makes it."""
    start = time.perf_counter()
    first = runs[0]
    loop = BatchLoop(first.robot, [r.episode for r in runs], first.reference, first.timing,
                     first.scenario.integrator)
    done = loop.run()
    share = (time.perf_counter() - start) / len(runs)
    results = []
    for run, out in zip(runs, done, strict=True):
        sc, robot, ctrl = run.scenario, run.robot, run.episode.controller
        metrics = compute_metrics(out.log, sc.dt_s, share, sc.wall)
        metrics["loop_seconds"] = out.loop_seconds
        model = held = None
        if isinstance(ctrl, RBFAdaptiveController):
            model = LearnedModel(ctrl.networks, robot.name, robot.n, robot.ee_frame)
            held = heldout_states_many(loop.truth, robot.max_condition, out.log["q"], out.log["dq"], seed=sc.seed,
                                       count=HELDOUT_COUNT)
            metrics.update(summary(relative_errors(ctrl.networks, held), "heldout"))
            metrics["heldout_states"] = len(held)
        meta = _meta(sc, loop.kind, robot, run.timing.substeps)
        meta["batch_episodes"] = len(runs)
        meta["engine"] = loop.engine.meta()
        results.append(Result(scenario=sc, controller=loop.kind, log=out.log, matrices=out.matrices, robot=robot,
                              stopped=out.stopped, metrics=metrics, meta=meta, model=model, heldout=held))
    return results
