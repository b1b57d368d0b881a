"""The parametric (Slotine and Li) controller on the compiled engine (sim/engine/parametric_period.py) against its
reference (ParametricController's NumPy, ClosedLoop(fused=False)): the C++ regressor against Pinocchio's Python
one, then whole runs of every law and option on 3 and 7 joints, to round-off; the path a run takes; θ̂, P and
the learned matrices read back after a compiled run."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rbfcontrol.control.parametric import ParametricController
from rbfcontrol.model.regressor import dynamic_parameters, joint_matrices, slotine_li_regressor
from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.engine.native_plant import NativeStep, _library
from rbfcontrol.sim.loop_parts import LoopRun

pytestmark = pytest.mark.skipif(_library() is None, reason="the C++ plant library cannot be built here")

HEAVY = {"plant.mass_scale": 1.3, "controller.law": "tracking"}  # as tests/test_parametric.py's
POSITION_TOL_M = 1e-12  # x, x_d [m], q [rad]
RELATIVE_TOL = 1e-10  # τ, F_x, θ̂, the learned matrices: of the largest value
RLS_TOL = 1e-8  # rls's P (p×p, from P(0) = 10 I) carries the round-off of the 3×3 solve into θ̂
#: the learned workspace matrices: J⁻ᵀ D̂ J⁻¹ near the 3R's stretched elbow (paper-mismatch, q₂ = 0.02 rad at
#: t = 0.347 s) multiplies the round-off of D̂ by cond(J)²
MATRIX_TOL = 1e-8

CASES = {
    "3r-tracking": ("paper-tuned", HEAVY),
    "3r-composite": ("paper-tuned", {**HEAVY, "controller.law": "composite", "controller.composite": 50.0}),
    "3r-rls": ("paper-tuned", {**HEAVY, "controller.law": "rls", "controller.rls_every": 1,
                               "controller.forgetting": 0.999}),
    "3r-friction": ("paper-tuned", {**HEAVY, "controller.theta_friction": True}),
    "3r-base-rls": ("paper-tuned", {**HEAVY, "controller.theta_base": True, "controller.law": "rls"}),
    "mismatch": ("paper-mismatch", {}),
    "panda-tracking": ("panda-wall", {}),
    "panda-rls": ("panda-wall", {"controller.law": "rls", "simulation.duration": 0.5}),  # rls runs away at 0.9 s
    "panda-composite-base-friction": ("panda-wall", {"controller.law": "composite", "controller.composite": 50.0,
                                                     "controller.theta_base": True, "controller.theta_friction": True}),
}


def _scenario(name: str, overrides: dict[str, Any], duration_s: float = 1.0) -> Scenario:
    return apply_overrides(Scenario.load(name), {"simulation.duration": duration_s, "controller.kind": "parametric",
                                                 **overrides})


def _both(scenario: Scenario) -> tuple[tuple[LoopRun, ParametricController], tuple[LoopRun, ParametricController]]:
    out = []
    for fused in (True, False):
        loop = build(scenario).loop(fused=fused)
        assert loop.engine.path == ("compiled" if fused else "reference")
        controller = loop.ctrl
        assert isinstance(controller, ParametricController)
        out.append((loop.run(), controller))
    return out[0], out[1]


def _relative(mine: np.ndarray, theirs: np.ndarray) -> float:
    scale = float(np.nanmax(np.abs(theirs))) if theirs.size and not np.all(np.isnan(theirs)) else 0.0
    return float(np.nanmax(np.abs(mine - theirs))) / scale if scale > 0 else 0.0


@pytest.mark.parametrize("arm", ["paper-tuned", "panda-wall"])
def test_the_cpp_regressor_and_parameter_matrices_are_pinocchios(rng: np.random.Generator, arm: str) -> None:
    """rbf_plant_regressor is slotine_li_regressor, rbf_plant_parameter_matrices joint_matrices (with the model's
    D, C, G computed or reused), to round-off."""
    robot = make_robot(Scenario.load(arm))
    step = NativeStep.of(robot, None)
    assert step is not None
    theta = dynamic_parameters(robot.model) * rng.uniform(0.5, 1.5, 10 * robot.n)
    for _ in range(3):
        q, dq, dq_r, ddq_r = rng.uniform(-1.5, 1.5, robot.n), *rng.normal(size=(3, robot.n))
        ref = slotine_li_regressor(robot.model, robot.data, robot.config(q), dq, dq_r, ddq_r)
        np.testing.assert_allclose(step.regressor(q, dq, dq_r, ddq_r), ref, rtol=0, atol=1e-13 * np.abs(ref).max())
        fresh = step.parameter_matrices(q, dq, theta)
        step.dynamics(q, dq)  # the model's D, C, G at this state, which it then reuses
        reference = joint_matrices(robot.model, robot.data, robot.config(q), dq, theta)
        for mine, again, theirs in zip(fresh, step.parameter_matrices(q, dq, theta), reference, strict=True):
            np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-12 * np.abs(theirs).max())
            np.testing.assert_allclose(again, theirs, rtol=0, atol=1e-12 * np.abs(theirs).max())


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_period_is_the_reference(case: str) -> None:
    """Every logged array, θ̂, P and the learned matrices of the compiled run are the reference run's: x, q to
    1e-12 m (rad), the rest to 1e-10 of its largest value (rls, the learned matrices: 1e-8)."""
    name, overrides = CASES[case]
    (fused, mine), (general, theirs) = _both(_scenario(name, overrides))
    assert fused.stopped == general.stopped and fused.steps_done == general.steps_done
    tol = RLS_TOL if "rls" in case or overrides.get("controller.law") == "rls" else RELATIVE_TOL
    assert set(fused.log) == set(general.log) and set(fused.matrices) == set(general.matrices)
    for key, ref in general.log.items():
        got = fused.log[key]
        assert np.array_equal(np.isnan(got), np.isnan(ref)), key
        if key in ("x", "x_d", "x_c", "q", "q_measured", "t"):
            assert np.nanmax(np.abs(got - ref), initial=0.0) <= POSITION_TOL_M, key
        elif not key.startswith(("err_", "rel_err_")):  # the errors of near-zero matrices: relative to their own
            assert _relative(got, ref) <= tol, key
    for key, ref in general.matrices.items():
        got = fused.matrices[key]
        assert np.array_equal(np.isnan(got), np.isnan(ref)), key
        assert _relative(got, ref) <= max(tol, MATRIX_TOL), key
    assert _relative(mine.theta, theirs.theta) <= tol
    assert _relative(mine.covariance, theirs.covariance) <= tol
    for a, b in zip(mine.learned_matrices() or (), theirs.learned_matrices() or (), strict=True):
        assert _relative(a, b) <= max(tol, MATRIX_TOL)
    assert mine.learned_matrices() is not None


def test_a_parametric_run_takes_the_compiled_path_but_its_projection() -> None:
    """simulate says "compiled" for parametric runs; the projection alone falls back, naming its key."""
    result = simulate(_scenario("panda-wall", {"controller.law": "rls"}, 0.05))
    assert result.meta["engine"]["path"] == "compiled"
    assert simulate(_scenario("paper-mismatch", {}, 0.05)).meta["engine"]["path"] == "compiled"
    refused = simulate(_scenario("paper-tuned", {"controller.theta_projection": True}, 0.05)).meta["engine"]
    assert refused["path"] == "reference" and refused["key"] == "controller.theta_projection"


def test_a_run_that_runs_away_stops_by_the_guard() -> None:
    """rls updating every period from a small P on panda-wall runs away at t = 7.77 s: the compiled run stops there
    by the guard (the period the guard stopped runs again through the single-period call, and learns from its sample
    once: a second time, its dt would be 0). The reference is not run: 8 s of it take minutes."""
    scenario = _scenario("panda-wall", {"controller.law": "rls", "controller.rls_every": 1,
                                        "controller.initial_covariance": 0.01}, 8.0)
    run = build(scenario).loop(fused=True).run()
    assert run.stopped is not None and "joint rates" in run.stopped and 7000 < run.steps_done < 8000, run.stopped
