"""A control period that cannot be stable is refused before the run (issue 15, item 7), by the two
criteria of :mod:`rbfcontrol.scenario.stability`: (a) the sampled impedance model against the wall,
(b) the task-space velocity loop, K dt / Λ_min < 2 on the planned path; between 1 and 2 a warning."""

from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.control.impedance import ImpedanceModel
from rbfcontrol.errors import ControlPeriodWarning, ScenarioError, SimulationError
from rbfcontrol.scenario import build as build_module
from rbfcontrol.scenario.build import make_robot, plan_run
from rbfcontrol.scenario.extends import scenario_names
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.scenario.stability import (
    check_control_period,
    impedance_wall_radius,
    largest_impedance_period,
    smallest_task_inertia,
)

UR5_DH = {"extends": "ur5-wall", "robot": {"preset": "ur5", "ik_seed_deg": [180.0, -60.0, 90.0, -120.0, -90.0, 0.0]}}
RADIUS_RTOL = 1e-3  # the delayed force shifts the radius off exp(-B dt / 2M) by this much at 1 ms
BOUNDARY_STEP = 1e-3  # [-] relative step across the largest stable period
PRINTED_RTOL = 5e-3  # a period printed with 3 significant digits


def _largest_s(message: str) -> float:
    match = re.search(r"use dt < ([0-9.e+-]+) s", message)
    assert match, message
    return float(match.group(1))


def _checked(scenario: Scenario) -> None:
    robot = make_robot(scenario)
    check_control_period(scenario, robot, plan_run(scenario, robot).q_path_rad)


#: [s] planned for the check of a built-in scenario: as shipped, but the 60 s drift runs repeat one flat
#: circle (the same path 30 times), whose first 10 s hold every configuration of the run
PERIODIC_CHECK_S = 10.0


@pytest.mark.parametrize("name", scenario_names())
def test_every_built_in_scenario_passes_as_shipped(name: str) -> None:
    scenario = Scenario.load(name)
    if name.startswith("drift-circle"):
        assert scenario.trajectory.z_rate_m_s == 0.0  # flat: periodic
        scenario = scenario.with_overrides(duration_s=PERIODIC_CHECK_S)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ControlPeriodWarning)  # not even close to unstable
        _checked(scenario)


def test_a_period_of_one_second_is_refused_naming_the_key_and_the_largest_stable_period(
        capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    path = tmp_path / "slow.toml"
    path.write_text('extends = "paper"\n\n[simulation]\ndt = 1.0\n')
    assert main(["simulate", "--scenario", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "simulation.dt: 1 s cannot be stable" in err and "K dt / Λ_min" in err
    assert not (tmp_path / "out").exists()  # refused before the run: nothing written
    # the largest period is Λ_min / K, Λ_min from Pinocchio's D_x (workspace_dynamics) on the planned path
    scenario = Scenario.load(path)
    robot = make_robot(scenario)
    q_path = plan_run(scenario, robot).q_path_rad
    lam_min = min(float(np.linalg.eigvalsh(robot.workspace_dynamics(q, np.zeros(robot.n))[0])[0]) for q in q_path)
    assert _largest_s(err) == pytest.approx(2 * lam_min / scenario.gains.k_n_s_m, rel=PRINTED_RTOL)


def test_the_dh_ur5_whose_wrist_weighs_grams_is_refused_at_2_ms_warned_at_1_ms_and_accepted_at_half() -> None:
    scenario = Scenario.from_dict({**UR5_DH, "simulation": {"dt": 0.002}}).with_overrides(duration_s=2.0)
    with pytest.raises(ScenarioError, match=r"0\.002 s cannot be stable") as info:
        _checked(scenario)
    assert info.value.key == "simulation.dt"
    robot = make_robot(scenario)
    lam_min = smallest_task_inertia(robot, plan_run(scenario, robot).q_path_rad)
    assert lam_min == pytest.approx(0.10, abs=0.005)
    assert _largest_s(str(info.value)) == pytest.approx(2 * lam_min / scenario.gains.k_n_s_m, rel=PRINTED_RTOL)
    with pytest.warns(ControlPeriodWarning, match=r"simulation\.dt: 0\.001 s is close to unstable.*may diverge"):
        _checked(Scenario.from_dict(UR5_DH).with_overrides(duration_s=2.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ControlPeriodWarning)
        _checked(Scenario.from_dict({**UR5_DH, "simulation": {"dt": 0.0005}}).with_overrides(duration_s=2.0))


def test_what_the_criterion_refuses_or_warns_diverges_and_what_it_accepts_runs(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The DH UR5 with the rbf controller: at 1 ms (warned) it stops within 0.3 s; at 2 ms, the check
    bypassed, too; at 0.5 ms it runs."""
    with pytest.warns(ControlPeriodWarning), pytest.raises(SimulationError, match=r"exceeded"):
        simulate(Scenario.from_dict(UR5_DH).with_overrides(duration_s=0.3), "rbf")
    result = simulate(Scenario.from_dict({**UR5_DH, "simulation": {"dt": 0.0005}}).with_overrides(duration_s=0.3),
                      "rbf")
    assert result.stopped is None
    monkeypatch.setattr(build_module, "check_control_period", lambda *args: None)
    with pytest.raises(SimulationError, match=r"exceeded"):
        simulate(Scenario.from_dict({**UR5_DH, "simulation": {"dt": 0.002}}).with_overrides(duration_s=0.3), "rbf")


def test_the_gain_searchs_best_gains_of_the_readme_are_warned_and_run() -> None:
    """K = 292.66 N s/m at 1 ms is K dt / Λ_min = 1.18 on the paper's arm: close, not unstable."""
    scenario = Scenario.from_dict({"extends": "paper-tuned", "controller": {
        "lambda": 42.62, "k": 292.66, "gamma": 18.27, "m": 39.98, "n": 41418.0}}).with_overrides(duration_s=2.0)
    with pytest.warns(ControlPeriodWarning, match=r"gives 1\.18"):
        result = simulate(scenario)
    assert result.stopped is None


def test_the_impedance_wall_radius_has_its_two_limits() -> None:
    """Short periods: the continuous model's decay exp(-B dt / 2M); long ones: K_e / K_m."""
    model = ImpedanceModel(mass_kg=1.0, damping_n_s_m=40.0, stiffness_n_m=900.0)
    assert impedance_wall_radius(model, 800.0, 1e-3) == pytest.approx(math.exp(-40.0 * 1e-3 / 2.0), rel=RADIUS_RTOL)
    assert impedance_wall_radius(model, 800.0, 50.0) == pytest.approx(800.0 / 900.0, rel=1e-6)
    assert largest_impedance_period(model, 800.0) == math.inf  # a wall softer than K_m: every period


def test_a_stiff_wall_at_a_long_period_is_refused_and_its_largest_period_is_the_stability_boundary() -> None:
    scenario = Scenario.from_dict({"extends": "paper", "environment": {"stiffness": 1e5},
                                   "simulation": {"dt": 0.01}})
    with pytest.raises(ScenarioError, match=r"spectral radius [0-9.]+ >= 1") as info:
        _checked(scenario)
    assert info.value.key == "simulation.dt"
    boundary = largest_impedance_period(scenario.impedance, 1e5)
    assert impedance_wall_radius(scenario.impedance, 1e5, boundary * (1 - BOUNDARY_STEP)) < 1.0
    assert impedance_wall_radius(scenario.impedance, 1e5, boundary * (1 + BOUNDARY_STEP)) >= 1.0
    assert _largest_s(str(info.value)) <= boundary * (1 + BOUNDARY_STEP)


def test_a_gain_that_makes_the_period_unstable_is_refused_before_the_run() -> None:
    """K = 1e7 N s/m at 10 ms used to run and diverge; K dt / Λ_min ≈ 4e5 is refused before any step."""
    scenario = Scenario.from_dict({"extends": "paper", "controller": {"k": 1e7}, "simulation": {"dt": 0.01}})

    def never(done: int, total: int) -> None:
        raise AssertionError("the run started")

    with pytest.raises(ScenarioError, match=r"simulation\.dt: 0\.01 s cannot be stable.*K = 1e\+07 N s/m") as info:
        simulate(scenario, progress=never)
    assert _largest_s(str(info.value)) == pytest.approx(2 * 0.248 / 1e7, rel=0.01)


def test_a_batch_refuses_the_period_a_single_run_refuses_and_runs_the_others() -> None:
    from rbfcontrol.scenario.batch import batch_outcomes

    good = Scenario.load("paper").with_overrides(duration_s=0.05)
    bad = Scenario.from_dict({"extends": "paper", "controller": {"k": 1e5}}).with_overrides(duration_s=0.05)
    with pytest.raises(ScenarioError) as single:
        simulate(bad)
    outcomes = batch_outcomes([good, bad, good])
    assert isinstance(outcomes[1], ScenarioError) and str(outcomes[1]) == str(single.value)
    assert all(o.stopped is None for o in (outcomes[0], outcomes[2]))  # type: ignore[union-attr]
