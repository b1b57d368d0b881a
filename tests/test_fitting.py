"""The offline least-squares fit of the RBF networks to Pinocchio's D_x, C_x, G_x (rbfcontrol.control.fitting):
what paper-tuned's path networks can represent on held-out states of the tube around the path, how
much worse the textbook's b = 10 networks are, recovery of a known weight vector, and the warm start
``initial = "fit"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scenario_text import edited, scenario_text

from rbfcontrol.control import fitting
from rbfcontrol.control.controllers import RBFAdaptiveController, RBFNetworks
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import build, make_controller, make_robot, plan_run
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.loop import ClosedLoop
from rbfcontrol.sim.planning import Plan
from rbfcontrol.sim.sampling import tube_samples

TRAIN_SAMPLES, HELD_OUT_SAMPLES = 1500, 500  # states in the tube (±5 cm, ±0.2 m/s) around the path
TRAIN_SEED, HELD_OUT_SEED = 1, 2  # two different draws of the same tube
TUBE_RADIUS_M = 0.05  # [m] tube_samples' default
#: [-] median held-out relative error ‖M̂ - M‖_F / ‖M‖_F of paper-tuned's networks (40 path nodes, widths
#: 2 × the centre spacing): the issue's bar. Measured here 1.6 % (D_x) and 1.5 % (G_x);
#: benchmarks/results/approximation.md (3000 / 1000 samples): 1.8 % and 1.6 %.
PATH_NETWORKS_BOUND = 0.05
#: [-] the textbook networks (7 nodes on the diagonal of ±1.5, b = 10: every Gaussian ≈ 1) are an adaptive
#: constant: their median D_x error stays above 10 % (measured 13.0 %).
TEXTBOOK_D_X_FLOOR = 0.10
#: [-] relative error of weights recovered by plain least squares (ridge 0) from targets the networks
#: themselves generated: cond(Φ) ≈ 3e4, so cond(ΦᵀΦ) ≈ 1e9 and round-off ~1e-7 (measured 3.8e-8).
RECOVERY_TOL = 1e-5
#: [-] with the default ridge (1e-10 of the mean diagonal) the targets are reproduced to 1e-4 (measured
#: 3.4e-6) while the weights along the weakest directions shrink a little (measured 7e-4 relative).
RIDGE_TARGET_TOL = 1e-4
RIDGE_WEIGHT_TOL = 1e-2
#: [-] relative error of the warm start's learned matrices at the start state (measured: D_x 2.3 %,
#: C_x 3.3 %, G_x 1.4 %); C_x, a function of six inputs, gets the looser bound.
WARM_START_BOUND = {"Dx": 0.05, "Cx": 0.10, "Gx": 0.05}


@dataclass
class Setup:
    scenario: Scenario
    robot: Robot
    plan: Plan
    networks: RBFNetworks  # the scenario's layers, zero weights


def _setup(name: str) -> Setup:
    scenario = Scenario.load(name)
    robot = make_robot(scenario)
    run_plan = plan_run(scenario, robot)
    ctrl = make_controller(scenario, "rbf", robot, run_plan)
    assert isinstance(ctrl, RBFAdaptiveController)
    return Setup(scenario, robot, run_plan, ctrl.networks)


@pytest.fixture(scope="module")
def tuned() -> Setup:
    return _setup("paper-tuned")


@pytest.fixture(scope="module")
def samples(tuned: Setup) -> tuple[fitting.Samples, fitting.Samples]:
    """Training and held-out states of the tube around the paper's path (paper and paper-tuned share it)."""
    return (tube_samples(tuned.robot, tuned.plan, TRAIN_SAMPLES, seed=TRAIN_SEED),
            tube_samples(tuned.robot, tuned.plan, HELD_OUT_SAMPLES, seed=HELD_OUT_SEED))


def _fresh(networks: RBFNetworks, flat: np.ndarray | None = None) -> RBFNetworks:
    return RBFNetworks(networks.d.layer, networks.c.layer, flat)


def _median_errors(networks: RBFNetworks, train: fitting.Samples, held_out: fitting.Samples) -> dict[str, float]:
    fitted = _fresh(networks)
    fitting.fit(fitted, train)
    return {k: float(np.median(v)) for k, v in fitting.relative_errors(fitted, held_out).items()}


def test_tube_samples_lie_within_five_centimetres_of_the_path(tuned: Setup,
                                                              samples: tuple[fitting.Samples, ...]) -> None:
    path = tuned.plan.path.x_m
    for sample in samples:
        x = np.array([tuned.robot.position(q) for q in sample.q])
        nearest = np.min(np.linalg.norm(x[:, None, :] - path[None, :, :], axis=2), axis=1)
        assert nearest.max() <= TUBE_RADIUS_M + 1e-8


def test_path_networks_fit_dx_and_gx_to_under_five_percent_median_on_held_out_states(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples]) -> None:
    assert (tuned.scenario.rbf.centres, tuned.scenario.rbf.nodes, tuned.scenario.rbf.width_rule,
            tuned.scenario.rbf.width_factor) == ("path", 40, "spacing", 2.0)
    errors = _median_errors(tuned.networks, *samples)
    assert errors["Dx"] < PATH_NETWORKS_BOUND, errors
    assert errors["Gx"] < PATH_NETWORKS_BOUND, errors


def test_textbook_b10_networks_fit_dx_much_worse_than_ten_percent(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples]) -> None:
    textbook = _setup("paper")
    assert (textbook.scenario.rbf.centres, textbook.scenario.rbf.width) == ("line", 10.0)
    errors = _median_errors(textbook.networks, *samples)
    assert errors["Dx"] > TEXTBOOK_D_X_FLOOR, errors
    assert errors["Dx"] > 2 * _median_errors(tuned.networks, *samples)["Dx"]


def _generated(networks: RBFNetworks, states: fitting.Samples) -> fitting.Samples:
    """The states with targets D̂_x, Ĉ_x, Ĝ_x that ``networks`` (with its weights) gives there (eqs. 10-12)."""
    phi_q, phi_z = fitting.activations(networks, states)
    wd, wc, wg = networks.split(networks.flat)
    return fitting.Samples(states.q, states.dq, np.einsum("kjl,nl->nkj", wd, phi_q),
                           np.einsum("kjl,nl->nkj", wc, phi_z), phi_q @ wg.T)


def test_least_squares_recovers_the_weights_that_generated_the_data(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples], rng: np.random.Generator) -> None:
    truth = rng.normal(size=tuned.networks.flat.shape)
    data = _generated(_fresh(tuned.networks, truth), samples[0])
    fitted = _fresh(tuned.networks)
    fitting.fit(fitted, data, ridge=0.0)
    assert np.linalg.norm(fitted.flat - truth) / np.linalg.norm(truth) < RECOVERY_TOL


def test_default_ridge_reproduces_generated_targets_and_nearly_the_weights(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples], rng: np.random.Generator) -> None:
    truth = rng.normal(size=tuned.networks.flat.shape)
    data = _generated(_fresh(tuned.networks, truth), samples[0])
    fitted = _fresh(tuned.networks)
    fitting.fit(fitted, data)
    for key, errors in fitting.relative_errors(fitted, data).items():
        assert errors.max() < RIDGE_TARGET_TOL, key
    assert np.linalg.norm(fitted.flat - truth) / np.linalg.norm(truth) < RIDGE_WEIGHT_TOL


def test_fit_starts_from_nothing_it_overwrites_every_weight(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples], rng: np.random.Generator) -> None:
    """fit sets the weights; whatever they were before does not matter."""
    from_zero, from_noise = _fresh(tuned.networks), _fresh(tuned.networks, rng.normal(size=tuned.networks.flat.shape))
    fitting.fit(from_zero, samples[0])
    fitting.fit(from_noise, samples[0])
    np.testing.assert_array_equal(from_zero.flat, from_noise.flat)


def _warm_start_loop(tmp_path: Path, initial: str) -> ClosedLoop:
    text = scenario_text("paper-tuned")
    if initial == "fit":
        text = edited(text, "width_factor = 2.0", 'width_factor = 2.0\ninitial = "fit"  #')
    path = tmp_path / f"warm-{initial}.toml"
    path.write_text(text)
    scenario = Scenario.load(path)
    assert scenario.rbf.initial == initial
    loop = build(scenario).loop()
    loop.control(0)  # the first control step: learned and true matrices at the start state, before any update
    return loop


def test_warm_start_fit_gives_learned_matrices_close_to_pinocchios_at_the_start_state(tmp_path: Path) -> None:
    loop = _warm_start_loop(tmp_path, "fit")
    mats = loop.mats
    for name, bound in WARM_START_BOUND.items():
        true, learned = mats[name][0], mats[f"{name}_hat"][0]
        rel = float(np.linalg.norm(learned - true) / np.linalg.norm(true))
        assert rel < bound, (name, rel)
    np.testing.assert_allclose(loop.log["q"][0], loop.q)  # row 0 is the start state


def test_zero_start_learns_nothing_before_the_first_update(tmp_path: Path) -> None:
    loop = _warm_start_loop(tmp_path, "zero")
    for name in ("Dx", "Cx", "Gx"):
        np.testing.assert_array_equal(loop.mats[f"{name}_hat"][0], 0.0)
