"""Batch equals single: every episode of :func:`rbfcontrol.simulate_batch` gives the log, the matrices and the
metrics of its own :func:`rbfcontrol.simulate` run (the same-run reference), whatever its episodes differ in
(gains, adaptation gains, σ-modification and projection, wall stiffness, impedance model, noise seed, the
controller, the law, a payload, a dropout, the arm), on one thread or two; an episode that diverges stops alone
with the single run's message; bad input is refused."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import rbfcontrol
from rbfcontrol.errors import InputError, SimulationError, UnreachableTrajectoryError
from rbfcontrol.scenario.batch import batch_outcomes
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

DURATION_S = 0.6  # [s] per run: three walls' contact transients and enough adaptation to tell gains apart
POSITION_TOL_M = 1e-9  # [m] x, x_d, x_c of an episode against its single run (issue); q [rad], q̇ [rad/s] alike
FORCE_TOL_N = 1e-6  # [N] F_x, F_e, F_e_measured; τ [N m] alike
RELATIVE_TOL = 1e-9  # [-] of the largest value: the learned and true matrices, their errors, the weights' norm
METRIC_RTOL = 1e-9  # [-] every metric but the timings
TIMINGS = ("wall_seconds", "loop_seconds")
POSITION_KEYS = ("x_c", "x_d", "x", "q", "dq", "t")
FORCE_KEYS = ("F_e", "F_e_measured", "F_x", "tau")

#: Episodes of one batch of ``paper-robust`` (σ-modification, projection and a boundary layer in the kernels).
RBF_EPISODES: list[dict[str, Any]] = [
    {},
    {"controller.gamma": 4.0, "controller.m": 0.5, "controller.n": 1000.0},
    {"controller.lambda": 14.0, "controller.k": 150.0, "controller.k_s": 2.0},
    {"environment.stiffness": 1500.0},
    {"impedance.damping": 60.0, "impedance.stiffness": 700.0},
    {"sensor.noise_std": 0.5, "simulation.seed": 3},
    {"sensor.noise_std": 0.5, "simulation.seed": 4, "controller.sigma": 0.5, "controller.projection": 5.0},
]


def _scenario(name: str, overrides: dict[str, Any]) -> Scenario:
    return apply_overrides(Scenario.load(name), {"simulation.duration": DURATION_S, **overrides})


def _single(scenario: Scenario, controller: str | None = None) -> Result:
    try:
        return simulate(scenario, controller)
    except SimulationError as err:
        assert isinstance(err.result, Result)
        return err.result


def assert_same_run(batch: Result, single: Result) -> None:
    """The episode's Result is the single run's: log, matrices and metrics (module docstring's tolerances)."""
    assert batch.stopped == single.stopped
    assert batch.controller == single.controller
    assert set(batch.log) == set(single.log)
    for key, theirs in single.log.items():
        mine = batch.log[key]
        assert mine.shape == theirs.shape, key
        assert np.array_equal(np.isnan(mine), np.isnan(theirs)), key
        if key in POSITION_KEYS:
            atol = POSITION_TOL_M
        elif key in FORCE_KEYS:
            atol = FORCE_TOL_N
        else:
            atol = RELATIVE_TOL * max(1.0, float(np.nanmax(np.abs(theirs), initial=0.0)))
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=atol, err_msg=key)
    for key, theirs in single.matrices.items():
        scale = max(1.0, float(np.nanmax(np.abs(theirs), initial=0.0)))
        np.testing.assert_allclose(batch.matrices[key], theirs, rtol=0, atol=RELATIVE_TOL * scale, err_msg=key)
    assert set(batch.metrics) == set(single.metrics)
    for key, theirs in single.metrics.items():
        if key in TIMINGS:
            continue
        if isinstance(theirs, float):
            assert batch.metrics[key] == pytest.approx(theirs, rel=METRIC_RTOL, abs=1e-12, nan_ok=True), key
        else:
            assert batch.metrics[key] == theirs, key
    if single.model is not None:
        assert batch.model is not None
        np.testing.assert_allclose(batch.model.networks.flat, single.model.networks.flat, rtol=0,
                                   atol=RELATIVE_TOL * max(1.0, float(np.abs(single.model.networks.flat).max())))
    assert {k: v for k, v in batch.meta.items() if not k.startswith("batch_")} == single.meta  # its engine's path too
    assert batch.meta["batch_episodes"] >= 1 and 1 <= batch.meta["batch_threads"] <= batch.meta["batch_episodes"]


@pytest.fixture(scope="module")
def rbf_batch() -> tuple[list[Scenario], list[Result]]:
    scenarios = [_scenario("paper-robust", o) for o in RBF_EPISODES]
    return scenarios, rbfcontrol.simulate_batch(scenarios, threads=2)


@pytest.mark.parametrize("episode", range(len(RBF_EPISODES)))
def test_every_rbf_episode_of_a_batch_equals_its_single_run(episode: int,
                                                            rbf_batch: tuple[list[Scenario], list[Result]]) -> None:
    scenarios, results = rbf_batch
    assert_same_run(results[episode], _single(scenarios[episode]))


def test_episodes_of_a_batch_differ_as_their_scenarios_do(rbf_batch: tuple[list[Scenario], list[Result]]) -> None:
    _, results = rbf_batch
    peaks = [r.metrics["peak_force_N"] for r in results]
    assert len({round(p, 9) for p in peaks}) == len(peaks)  # not one episode's log handed to all
    assert all(r.meta["batch_episodes"] >= 2 for r in results)  # and they did share batches


@pytest.mark.parametrize("controller", ["pd", "exact"])
def test_pd_and_exact_episodes_equal_their_single_runs(controller: str) -> None:
    scenarios = [_scenario("paper", o) for o in ({}, {"controller.lambda": 6.0, "controller.k": 300.0},
                                                 {"sensor.noise_std": 1.0, "simulation.seed": 9})]
    results = rbfcontrol.simulate_batch(scenarios, controller)
    for scenario, result in zip(scenarios, results, strict=True):
        assert result.meta["batch_episodes"] == 3
        assert_same_run(result, _single(scenario, controller))


#: runs no batch took before the episodes were single runs: other laws, a payload, a dropout, other arms, and
#: plants that are not the model (friction, drives, delay, joint sensors)
ANY_RUN = [("paper", {"controller.law": "composite", "controller.composite": 0.5}, None),
           ("excite", {}, None), ("fault-payload", {"payload.time": 0.3}, None),
           ("fault-dropout", {"sensor.dropout": [0.2, 0.4]}, None), ("ur5-wall", {}, None),
           ("panda-wall", {}, "pd"), ("ur5-wall", {"controller.k": 300.0}, "exact"),
           ("paper-mismatch", {}, None), ("panda-real", {}, None), ("panda-real", {}, "exact")]


@pytest.mark.parametrize("threads", [1, 2])
def test_a_batch_of_any_arms_laws_and_options_gives_each_its_single_run(threads: int) -> None:
    scenarios = [_scenario(name, o) for name, o, _ in ANY_RUN]
    outcomes = batch_outcomes(scenarios, threads=threads)
    for (_, _, controller), scenario, outcome in zip(ANY_RUN, scenarios, outcomes, strict=True):
        assert isinstance(outcome, Result)
        if controller is None:
            assert outcome.meta["batch_episodes"] == len(ANY_RUN)
            assert_same_run(outcome, _single(scenario))
    mixed = [_scenario(name, o) for name, o, c in ANY_RUN if c is not None]
    for scenario, result in zip(mixed, rbfcontrol.simulate_batch(mixed, "exact", threads=threads), strict=True):
        assert_same_run(result, _single(scenario, "exact"))


def test_a_payload_on_one_episode_leaves_the_others_arm_as_it_was() -> None:
    """Each episode steps its own copy of the arm: the payload that one attaches reaches no other."""
    plain = _scenario("fault-payload", {})  # its payload comes at 5 s, after the run's 0.6 s
    carrying = _scenario("fault-payload", {"payload.time": 0.3})
    results = rbfcontrol.simulate_batch([carrying, plain, plain], threads=2)
    assert_same_run(results[1], _single(plain))
    assert_same_run(results[0], _single(carrying))
    np.testing.assert_array_equal(results[1].log["x"], results[2].log["x"])


def test_threads_below_one_are_refused() -> None:
    with pytest.raises(InputError, match="threads: must be an integer >= 1, got 0"):
        rbfcontrol.simulate_batch([_scenario("paper", {})], threads=0)


def test_a_diverging_episode_stops_alone_with_its_single_runs_message() -> None:
    scenarios = [_scenario("paper", o) for o in ({}, {"controller.gamma": 4000.0, "controller.lambda": 8.0})]
    calm, wild = rbfcontrol.simulate_batch(scenarios)
    single = _single(scenarios[1])
    assert single.stopped is not None and wild.stopped == single.stopped
    assert len(wild.log["t"]) == len(single.log["t"]) < round(DURATION_S / 0.001)
    np.testing.assert_allclose(wild.log["x"], single.log["x"], rtol=0, atol=POSITION_TOL_M)
    assert calm.stopped is None
    assert_same_run(calm, _single(scenarios[0]))


def test_the_results_come_in_the_input_order() -> None:
    scenarios = [_scenario("paper", {}), _scenario("ur5-wall", {}), _scenario("paper", {"controller.gamma": 2.0})]
    results = rbfcontrol.simulate_batch(scenarios, threads=2)
    assert [r.scenario for r in results] == scenarios


def test_an_infeasible_run_is_refused_before_any_run_steps() -> None:
    far = _scenario("paper", {"trajectory.center": [3.0, 3.0, 0.0]})
    with pytest.raises(UnreachableTrajectoryError):
        rbfcontrol.simulate_batch([_scenario("paper", {}), far])
    outcomes = batch_outcomes([_scenario("paper", {}), far])
    assert isinstance(outcomes[0], Result) and isinstance(outcomes[1], UnreachableTrajectoryError)


def test_an_empty_list_of_scenarios_is_refused() -> None:
    with pytest.raises(InputError, match="at least one scenario"):
        rbfcontrol.simulate_batch([])


def test_an_item_that_is_not_a_scenario_is_refused_with_its_index() -> None:
    with pytest.raises(InputError, match=r"scenarios\[1\]: is a str, not a Scenario"):
        rbfcontrol.simulate_batch([_scenario("paper", {}), "paper"])  # type: ignore[list-item]


def test_a_single_scenario_instead_of_a_list_is_refused() -> None:
    with pytest.raises(InputError, match="expects a list of Scenario, got a Scenario"):
        rbfcontrol.simulate_batch(_scenario("paper", {}))  # type: ignore[arg-type]
