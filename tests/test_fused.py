"""The fused period (rbfcontrol/sim/engine/fused_period.py) against the general path, one Python call per step, as the
second implementation: the same log, learned matrices, snapshots, progress calls, stops and messages, on the
scenarios that take it, both with the compiled plant (whole stretches of periods in one compiled call) and
with the plant on Pinocchio's Python API (one fused call a period), for every controller and option of the
engine's declaration; and what it does not implement takes the general path.

The two paths differ by rounding only: ẋ = J q̇ and τ = Jᵀ F_x are NumPy's matrix products (BLAS, with fused
multiply-adds) on the general path and plain sums in the kernel. Measured over the paper's 10 s: 4.4e-16 m in x,
9.1e-13 N in F_x; the tolerances below are a thousand times that, and a millionth of the issue's (1e-9 m,
1e-6 N).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.control.laws import RLSLaw
from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.engine.fused_period import stretch_end
from rbfcontrol.sim.engine.native_plant import _library
from rbfcontrol.sim.loop import PROGRESS_EVERY, LoopRun
from rbfcontrol.sim.plant import Plant

DURATION_S = 1.0
POSITION_TOL_M = 1e-12  # x_c, x_d, x [m], and q [rad]
FORCE_TOL_N = 1e-9  # F_e, F_x [N], τ [N m]
RELATIVE_TOL = 1e-12  # of the largest value: rates, learned and true matrices, their errors, the weights' norm
POSITION_KEYS = ("t", "x_c", "x_d", "x", "q")
FORCE_KEYS = ("F_e", "F_e_measured", "F_x", "tau")


def _scenario(name: str, overrides: dict[str, Any] | None = None, duration_s: float = DURATION_S) -> Scenario:
    return apply_overrides(Scenario.load(name), {"simulation.duration": duration_s, **(overrides or {})})


#: the fused path on the compiled plant (stretches of periods in one call) where it was built, and on the plant
#: of Pinocchio's Python API (a fused call a period)
PLANTS = ["compiled", "python"] if _library() is not None else ["python"]


def _both(scenario: Scenario, plant: str = "python", controller: str | None = None) -> tuple[LoopRun, LoopRun]:
    parts = build(scenario, controller)
    if plant == "python":
        parts.plant = Plant(parts.robot, scenario.wall, native=False)
    fused = parts.loop(fused=True)
    assert fused._fused is not None, "this scenario should take the fused path"
    general_parts = build(scenario, controller)
    if plant == "python":  # the general path as before the fused one: Pinocchio's Python API throughout
        general_parts.plant = Plant(general_parts.robot, scenario.wall, native=False)
    general = general_parts.loop(fused=False)
    assert general._fused is None
    calls: dict[str, list[int]] = {"fused": [], "general": []}
    runs = [loop.run(snapshot_period_s=0.25, progress=lambda done, total, out=calls[name]: out.append(done))
            for name, loop in (("fused", fused), ("general", general))]
    assert calls["fused"] == calls["general"]
    return runs[0], runs[1]


def _assert_same(fused: LoopRun, general: LoopRun, loosen: float = 1.0, tail: int = 0) -> None:
    """Same stop, rows and NaNs, and values within the module's tolerances times ``loosen`` but in the last
    ``tail`` rows."""
    assert fused.stopped == general.stopped
    assert fused.steps_done == general.steps_done
    assert set(fused.log) == set(general.log) and set(fused.matrices) == set(general.matrices)
    for key, theirs in general.log.items():
        mine = fused.log[key]
        assert mine.shape == theirs.shape and mine.dtype == theirs.dtype, key
        assert np.array_equal(np.isnan(mine), np.isnan(theirs)), key
        mine, theirs = mine[:len(mine) - tail], theirs[:len(theirs) - tail]
        if key in POSITION_KEYS:
            atol = loosen * POSITION_TOL_M
        elif key in FORCE_KEYS:
            atol = loosen * FORCE_TOL_N
        else:
            atol = loosen * RELATIVE_TOL * max(float(np.nanmax(np.abs(theirs), initial=0.0)), 1.0)
        np.testing.assert_allclose(mine, theirs, rtol=0.0, atol=atol, err_msg=key)
    for key, theirs in general.matrices.items():
        theirs = theirs[:len(theirs) - tail]
        scale = max(float(np.nanmax(np.abs(theirs), initial=0.0)), 1.0)
        np.testing.assert_allclose(fused.matrices[key][:len(theirs)], theirs, rtol=0.0,
                                   atol=loosen * RELATIVE_TOL * scale, err_msg=key)
    assert [t for t, _ in fused.snapshots] == [t for t, _ in general.snapshots]
    for (_, mine), (_, theirs) in zip(fused.snapshots[:-1] if tail else fused.snapshots,
                                      general.snapshots[:-1] if tail else general.snapshots, strict=True):
        np.testing.assert_allclose(mine, theirs, rtol=0.0,
                                   atol=loosen * RELATIVE_TOL * max(np.abs(theirs).max(), 1.0))


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize(("name", "overrides"), [("paper", {}), ("paper-tuned", {}), ("paper-learned", {}),
                                                 ("paper", {"simulation.substeps": 4})])
def test_the_fused_period_logs_what_the_general_path_logs(name: str, overrides: dict[str, Any], plant: str) -> None:
    fused, general = _both(_scenario(name, overrides), plant)
    assert fused.stopped is None
    assert not np.any(np.isnan(fused.log["weight_norm"])) and fused.log["weight_norm"][-1] > 0.0  # it learned
    assert np.any(fused.log["F_e"][:, 0] > 0.0)  # and touched the wall
    _assert_same(fused, general)


#: a diverging run grows the paths' rounding difference as it runs away (7e-12 m in x and 5e-4 N of 1e5 N in F_x
#: in the last two steps before the stop, measured): its rows are held to the issue's tolerances, 1e-9 m and
#: 1e-6 N, but the last DIVERGING_TAIL, where the forces reach 1e5 N
DIVERGING_LOOSEN, DIVERGING_TAIL = 1000.0, 10


@pytest.mark.parametrize("plant", PLANTS)
def test_a_run_whose_weights_run_away_stops_at_the_same_step_with_the_same_message(plant: str) -> None:
    scenario = _scenario("paper", {"controller.gamma": 4000.0, "controller.lambda": 8.0}, duration_s=2.0)
    fused, general = _both(scenario, plant)
    assert general.stopped is not None and 0 < general.steps_done < 2000
    _assert_same(fused, general, loosen=DIVERGING_LOOSEN, tail=DIVERGING_TAIL)


@pytest.mark.parametrize("plant", PLANTS)
def test_a_run_that_leaves_the_tracking_bounds_stops_alike(plant: str) -> None:
    scenario = _scenario("paper", {"controller.k_s": 1e4}, duration_s=2.0)
    fused, general = _both(scenario, plant)
    assert general.stopped is not None
    _assert_same(fused, general, loosen=DIVERGING_LOOSEN, tail=DIVERGING_TAIL)


@pytest.mark.parametrize("plant", PLANTS)
def test_the_conditioning_guard_decides_as_on_the_general_path(plant: str) -> None:
    """A limit on cond(J) that the cheap bound exceeds at some steps: the SVD decides there, on both paths (the
    run stops where cond(J) itself exceeds it, at the same step, with the same message)."""
    runs = []
    for fused in (True, False):
        parts = build(_scenario("paper"))
        if plant == "python":
            parts.plant = Plant(parts.robot, parts.scenario.wall, native=False)
        q = parts.plan.q_path_rad
        conds = [np.linalg.cond(parts.robot.jacobian_unchecked(qi)) for qi in q[:: max(1, len(q) // 50)]]
        parts.robot.max_condition = float(np.percentile(conds, 50))  # passed at the start, exceeded later
        loop = parts.loop(fused=fused)
        assert (loop._fused is not None) == fused
        runs.append(loop.run())
    assert runs[1].stopped is not None and "near-singular" in runs[1].stopped
    _assert_same(runs[0], runs[1])


#: every controller and option the fused period implements beyond the paper's law, each on the plant of
#: Pinocchio's Python API (a fused call a period) and the compiled plant (stretches): exact and the posture task
#: read D, C, G, J̇ from the C++ model in the period, the sensor's noise is drawn before the run, a payload ends a
#: stretch and rebuilds both C++ copies
OPTIONS = [("paper", {}, "pd"), ("paper", {}, "exact"), ("paper", {"controller.sigma": 0.5}, None),
           ("paper", {"controller.dead_zone": 0.001}, None), ("paper", {"controller.projection": 5.0}, None),
           ("paper", {"sensor.noise_std": 0.5}, None), ("fault-payload", {"payload.time": 0.3}, None),
           ("fault-payload", {"payload.time": 0.3}, "exact"), ("fault-dropout", {"sensor.dropout": [0.2, 0.4]}, None),
           ("fault-dropout", {"sensor.dropout": [0.2, 0.4], "sensor.dropout_mode": "hold",
                              "sensor.noise_std": 0.5}, None),
           ("ur5-wall", {}, None), ("ur5-wall", {}, "exact"), ("panda-wall", {}, "pd"),
           ("paper", {"controller.law": "composite", "controller.composite": 20.0}, None),
           ("excite", {"controller.rls_every": 3}, None),
           ("fault-noise", {"controller.law": "rls", "controller.rls_gain": 0.5, "controller.forgetting": 0.99}, None)]


@pytest.mark.skipif(_library() is None, reason="exact and the posture task read the C++ model")
@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize(("name", "overrides", "controller"), OPTIONS)
def test_every_controller_and_option_of_the_declaration_logs_what_the_general_path_logs(
        name: str, overrides: dict[str, Any], controller: str | None, plant: str) -> None:
    fused, general = _both(_scenario(name, overrides, duration_s=0.6), plant, controller)
    assert fused.stopped is None
    _assert_same(fused, general)


def test_what_the_declaration_lacks_takes_the_general_path() -> None:
    """An adaptive law class of one's own (its own observe, in Python) is not the declaration's rls."""
    class MyLaw(RLSLaw):
        pass

    parts = build(_scenario("paper", {"controller.law": "rls"}, duration_s=0.05))
    rbf = parts.controller
    assert isinstance(rbf, RBFAdaptiveController)
    rbf.law = MyLaw(rbf.networks, rbf.law.gains)
    loop = parts.loop()
    assert loop._fused is None and loop.engine.feature == "law" and "MyLaw" in loop.engine.cause


def test_the_observer_sees_the_same_states_on_both_paths() -> None:
    seen: dict[bool, list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]]] = {True: [], False: []}
    for fused in (True, False):
        loop = build(_scenario("paper", duration_s=0.2)).loop(fused=fused)
        loop.run(observer=lambda t, q, x, x_d, f_e, out=seen[fused]: out.append((t, q.copy(), x, x_d, f_e)),
                 observer_period_s=0.01)
    assert len(seen[True]) == len(seen[False]) == 20
    for mine, theirs in zip(seen[True], seen[False], strict=True):
        assert mine[0] == theirs[0]
        for a, b in zip(mine[1:], theirs[1:], strict=True):
            np.testing.assert_allclose(a, b, rtol=0.0, atol=FORCE_TOL_N)
    assert len({id(x) for _, _, x, _, _ in seen[True]}) == 20  # each call its own arrays, not the buffer's views


@pytest.mark.parametrize(("steps", "snapshot_every"), [(1, 0), (10_000, 0), (10_000, 250), (1_234, 7), (401, 200)])
def test_the_stretches_end_after_each_progress_period_and_before_each_snapshot(steps: int,
                                                                            snapshot_every: int) -> None:
    """Against the loop it stands for: progress after period k with k ≡ 0 (mod PROGRESS_EVERY), a snapshot
    before period k with k ≡ 0 (mod snapshot_every)."""
    ends, k = [], 0
    while k < steps:
        k = stretch_end(k, steps, PROGRESS_EVERY, snapshot_every)
        ends.append(k)
    wanted = sorted({steps} | {k + 1 for k in range(0, steps, PROGRESS_EVERY)}
                    | ({k for k in range(snapshot_every, steps, snapshot_every)} if snapshot_every else set()))
    assert ends == wanted
