"""``simulate_batch``: many scenarios run as one batch, their set-up shared and their loops on threads.

Each run is the closed loop :func:`rbfcontrol.scenario.simulation.simulate` runs, on its own copy of the arm
(:func:`rbfcontrol.sim.batch.run_loops`): any arm, controller and option, each taking the engine it takes alone,
so its :class:`Result` is the one ``simulate`` gives (``tests/test_batch.py``), except that a run that stops is a
Result with ``stopped`` set, not an exception, and that its timings (``wall_seconds``, ``loop_seconds``) are its
share of its batch's. What the runs share is their set-up: one arm per distinct ``[robot]`` table (each run a copy),
one plan per distinct path (arm, trajectory, wall, impedance model, start, posture), the networks' layers and
initial weights per distinct layout, and the sampled reference.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence

from ..control.controllers import Controller, RBFAdaptiveController
from ..control.laws import make_law
from ..control.networks import RBFNetworks
from ..errors import InputError, RbfControlError
from ..model.robot import Robot
from ..sim.batch import default_threads, run_loops
from ..sim.loop import SampledReference, Timing
from ..sim.planning import Plan
from .build import Parts, assemble, make_controller, make_networks, make_robot, plan_run, plant_robot, plant_substeps
from .scenario import Scenario
from .simulation import Result, result_of
from .stability import check_control_period, smallest_task_inertia

#: Episodes per batch, at most; and control periods of all its episodes together (its logs hold ~540 B a period:
#: 400 000 periods are ~220 MB, e.g. 40 runs of 10 s at 1 kHz).
MAX_BATCH = 256
MAX_EPISODE_STEPS = 400_000
Outcome = Result | RbfControlError


def simulate_batch(scenarios: Iterable[Scenario], controller: str | None = None, *,
                   threads: int | None = None) -> list[Result]:
    """Run every scenario (module docstring) and return their Results in the input order.

    Args:
        scenarios: validated :class:`Scenario` s, at least one.
        controller: ``"rbf"``, ``"pd"`` or ``"exact"`` for every run, or None for each scenario's own.
        threads: threads the runs step on (None: the cores this process may use).

    Raises:
        InputError: no scenario, an item that is not a :class:`Scenario`, or ``threads`` < 1.
        RbfControlError: a scenario refused before it steps (an infeasible path, a value the controller cannot
            take): every run is prepared before any of them steps, so such an error comes before any runs.
    """
    scenarios = checked(scenarios)
    outcomes = batch_outcomes(scenarios, controller, fail_fast=True, threads=threads)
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
                   max_batch: int = MAX_BATCH, threads: int | None = None) -> list[Outcome]:
    """Each scenario's Result, or the error that refused it (raised instead with ``fail_fast``); the runs in
    batches of at most ``max_batch`` episodes and :data:`MAX_EPISODE_STEPS` periods, on ``threads`` threads."""
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise InputError(f"must be an integer >= 1, got {threads!r}", source="simulate_batch", key="threads")
    scenarios = list(scenarios)
    outcomes: dict[int, Outcome] = {}
    shared = _Shared()
    prepared: list[tuple[int, Parts]] = []
    for i, sc in enumerate(scenarios):
        try:
            prepared.append((i, shared.parts(sc, controller or sc.controller)))
        except RbfControlError as err:
            if fail_fast:
                raise
            outcomes[i] = err
    for batch in _split(prepared, max_batch):
        for (i, _), result in zip(batch, _run_batch([parts for _, parts in batch], threads), strict=True):
            outcomes[i] = result
    return [outcomes[i] for i in range(len(scenarios))]


class _Shared:
    """The set-up the runs share (module docstring), built at a run's first need of it."""

    def __init__(self) -> None:
        self.robots: dict[str, Robot] = {}
        self.plans: dict[tuple[object, ...], Plan] = {}
        self.networks: dict[tuple[object, ...], RBFNetworks] = {}
        self.substeps: dict[tuple[object, ...], int] = {}
        self.inertia: dict[tuple[object, ...], float] = {}  # Λ_min [kg] of each path (the control period's check)
        self.references: dict[tuple[object, ...], SampledReference] = {}

    def parts(self, sc: Scenario, kind: str) -> Parts:
        """The parts of one run, on a copy of its arm (refused as :func:`rbfcontrol.scenario.build.build` refuses)."""
        arm_key = repr(sorted(sc.robot.items()))
        if arm_key not in self.robots:
            self.robots[arm_key] = make_robot(sc)
        base = self.robots[arm_key]
        path_key = (arm_key, repr(sc.trajectory), repr(sc.wall), repr(sc.impedance), sc.start, sc.duration_s,
                    repr(sc.posture))
        if path_key not in self.plans:
            self.plans[path_key] = plan_run(sc, base)
        run_plan = self.plans[path_key]
        step_key = (path_key, sc.substeps, sc.dt_s, repr(sc.plant))
        if step_key not in self.substeps:  # against the plant's own tip mass, as build() does
            self.substeps[step_key] = plant_substeps(sc, plant_robot(sc, base), run_plan.q_path_rad)
        if path_key not in self.inertia:
            self.inertia[path_key] = smallest_task_inertia(base, run_plan.q_path_rad)
        check_control_period(sc, base, run_plan.q_path_rad, lam_min_kg=self.inertia[path_key])  # as build() does
        robot = base.copy()
        ctrl = self._controller(sc, kind, robot, run_plan, path_key)
        substeps = self.substeps[step_key]
        timing = Timing(dt_s=sc.dt_s, steps=round(sc.duration_s / sc.dt_s), substeps=substeps)
        ref_key = (repr(sc.trajectory), sc.dt_s, timing.steps)
        if ref_key not in self.references:
            self.references[ref_key] = SampledReference.of(sc.trajectory, timing)
        return assemble(sc, robot, run_plan, substeps, ctrl, reference=self.references[ref_key])

    def _controller(self, sc: Scenario, kind: str, robot: Robot, run_plan: Plan, path_key: tuple[object, ...]
                    ) -> Controller:
        """:func:`rbfcontrol.scenario.build.make_controller`, with an rbf controller's networks built once for the
        runs that share their layout and initial weights (each run gets its own copy of the weights)."""
        if kind != "rbf":
            return make_controller(sc, kind, robot, run_plan)
        key = (path_key, repr(sc.rbf), sc.seed if sc.rbf.initial == "fit" else None)
        if key not in self.networks:
            self.networks[key] = make_networks(sc, robot, run_plan)
        base = self.networks[key]
        nets = RBFNetworks(base.d.layer, base.c.layer, base.flat.copy(), base.c_form)
        return RBFAdaptiveController(gains=sc.gains, adaptation=sc.adaptation, networks=nets,
                                     law=make_law(sc.law, nets, sc.prediction))


def _split(prepared: list[tuple[int, Parts]], max_batch: int) -> list[list[tuple[int, Parts]]]:
    """The runs in input order, in batches of at most ``max_batch`` runs and :data:`MAX_EPISODE_STEPS` periods (a
    run longer than that is a batch alone)."""
    batches: list[list[tuple[int, Parts]]] = []
    steps = 0
    for item in prepared:
        run_steps = item[1].timing.steps
        if not batches or len(batches[-1]) >= max_batch or steps + run_steps > MAX_EPISODE_STEPS:
            batches.append([])
            steps = 0
        batches[-1].append(item)
        steps += run_steps
    return batches


def _run_batch(runs: Sequence[Parts], threads: int | None) -> list[Result]:
    """Step one batch on threads and make each run's Result as ``simulate`` makes it."""
    start = time.perf_counter()
    loops = [parts.loop() for parts in runs]
    stepping = time.perf_counter()
    done = run_loops(loops, threads)
    stepped_s = time.perf_counter() - stepping
    share = (time.perf_counter() - start) / len(runs)
    results = []
    for parts, loop, run in zip(runs, loops, done, strict=True):
        result = result_of(parts, loop, run, time.perf_counter() - share)  # its wall time: its share of the batch's
        result.meta.update(batch_episodes=len(runs), batch_threads=min(len(runs), threads or default_threads()),
                           batch_loop_seconds=stepped_s)  # the stepping of all the batch's loops, on its threads
        results.append(result)
    return results
