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
from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import Parts, build, make_controller, make_robot, plan_run
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.loop import LoopRun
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
#: Plain least squares (ridge 0) solves the normal equations ΦᵀΦ w = Φᵀ y: recovered weights are exact to
#: the round-off bound cond(ΦᵀΦ) × ε of the worse of the two layers, computed in the test (2.6e-7 here;
#: measured 2.6e-8). A ridge of 1e-12 (error 9e-6, which the old fixed 1e-5 passed) is far above it.
#: The default ridge λ = RIDGE × mean diagonal of ΦᵀΦ shrinks the weights by at most λ / (λ_min + λ)
#: (λ_min the smallest eigenvalue of ΦᵀΦ; 0.005 here, measured 0.001) and moves the targets Φw by at most
#: √λ/2 ‖w‖ in the aggregate: both bounds computed in the test from the layers' ΦᵀΦ.
ROUND_OFF_MARGIN = 1.0  # [-] the bounds above as they are: no fudge factor
#: [-] the warm start's learned matrices at the start state are the offline fit's (the same samples, the
#: same networks) to round-off, and within the 90th percentile of that fit's own held-out errors
#: (D_x 4.4 %, C_x 38 %, G_x 3.9 %; measured at the start state 2.3 %, 3.3 %, 1.4 %).
WARM_START_TOL = 1e-9
WARM_START_PERCENTILE = 90.0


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


def _grams(networks: RBFNetworks, states: fitting.Samples) -> tuple[np.ndarray, np.ndarray]:
    """ΦᵀΦ of the q layer (D̂_x, Ĝ_x) and of the z layer (Ĉ_x) on ``states``."""
    phi_q, phi_z = fitting.activations(networks, states)
    return phi_q.T @ phi_q, phi_z.T @ phi_z


def recovery_bound(networks: RBFNetworks, states: fitting.Samples) -> float:
    """cond(ΦᵀΦ) ε of the worse layer [-]: the relative round-off of solving the normal equations."""
    return ROUND_OFF_MARGIN * max(float(np.linalg.cond(g)) for g in _grams(networks, states)) * np.finfo(float).eps


def _recovery_error(tuned: Setup, data: fitting.Samples, truth: np.ndarray, ridge: float) -> float:
    fitted = _fresh(tuned.networks)
    fitting.fit(fitted, data, ridge=ridge)
    return float(np.linalg.norm(fitted.flat - truth) / np.linalg.norm(truth))


@pytest.mark.parametrize(("ridge", "recovers"), [(0.0, True), (1e-12, False)], ids=["plain", "ridge 1e-12"])
def test_least_squares_recovers_the_weights_that_generated_the_data_to_round_off(
        ridge: float, recovers: bool, tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples],
        rng: np.random.Generator) -> None:
    """Plain least squares recovers them to cond(ΦᵀΦ) ε; a fit biased by a ridge of 1e-12 (which the old
    fixed tolerance 1e-5 passed, at 9e-6) does not."""
    truth = rng.normal(size=tuned.networks.flat.shape)
    data = _generated(_fresh(tuned.networks, truth), samples[0])
    error = _recovery_error(tuned, data, truth, ridge)
    assert (error < recovery_bound(tuned.networks, samples[0])) == recovers, error


def test_default_ridge_moves_the_weights_and_the_targets_by_no_more_than_its_bounds(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples], rng: np.random.Generator) -> None:
    """w_λ = (G + λI)⁻¹ G w, G = ΦᵀΦ: ‖w - w_λ‖ <= λ/(λ_min + λ) ‖w‖ and ‖Φ(w - w_λ)‖ <= √λ/2 ‖w‖, per
    network (each weight column shares its layer's G)."""
    truth = rng.normal(size=tuned.networks.flat.shape)
    truth_net = _fresh(tuned.networks, truth)
    data = _generated(truth_net, samples[0])
    fitted = _fresh(tuned.networks)
    fitting.fit(fitted, data)
    gram_q, gram_z = _grams(tuned.networks, samples[0])
    phi_q, phi_z = fitting.activations(tuned.networks, samples[0])
    for weights, true_w, gram, phi in zip(fitted.split(fitted.flat), truth_net.split(truth_net.flat),
                                          (gram_q, gram_z, gram_q), (phi_q, phi_z, phi_q), strict=True):
        lam = fitting.RIDGE * float(np.trace(gram)) / gram.shape[0]
        lam_min = float(np.linalg.eigvalsh(gram)[0])
        moved = (weights - true_w).reshape(-1, gram.shape[0])  # one row per matrix element
        assert np.linalg.norm(moved) <= lam / (lam_min + lam) * np.linalg.norm(true_w)
        assert np.linalg.norm(phi @ moved.T) <= 0.5 * np.sqrt(lam) * np.linalg.norm(true_w)


def test_fit_starts_from_nothing_it_overwrites_every_weight(
        tuned: Setup, samples: tuple[fitting.Samples, fitting.Samples], rng: np.random.Generator) -> None:
    """fit sets the weights; whatever they were before does not matter."""
    from_zero, from_noise = _fresh(tuned.networks), _fresh(tuned.networks, rng.normal(size=tuned.networks.flat.shape))
    fitting.fit(from_zero, samples[0])
    fitting.fit(from_noise, samples[0])
    np.testing.assert_array_equal(from_zero.flat, from_noise.flat)


def _warm_start_loop(tmp_path: Path, initial: str) -> tuple[Parts, LoopRun]:
    text = scenario_text("paper-tuned")
    if initial == "fit":
        text = edited(text, "width_factor = 2.0", 'width_factor = 2.0\ninitial = "fit"  #')
    path = tmp_path / f"warm-{initial}.toml"
    path.write_text(text)
    scenario = Scenario.load(path)
    assert scenario.rbf.initial == initial
    parts = build(scenario)
    loop = parts.loop()
    loop.control(0)  # the first control step: learned and true matrices at the start state, before any update
    run = loop.finish(1, None, 0.0)  # the true matrices of step 0, as the run would log them
    assert np.array_equal(run.log["q"][0], loop.q)  # row 0 is the start state
    return parts, run


def _offline_matrices_at(networks: RBFNetworks, q: np.ndarray, dq: np.ndarray) -> dict[str, np.ndarray]:
    """D̂_x, Ĉ_x, Ĝ_x of ``networks`` at one state (eqs. 10-12, by the fitting module's design matrices)."""
    zero = np.zeros((1, 3, 3))
    out = _generated(networks, fitting.Samples(q[None, :], dq[None, :], zero, zero, np.zeros((1, 3))))
    return {"Dx": out.dx[0], "Cx": out.cx[0], "Gx": out.gx[0]}


@pytest.fixture(scope="module")
def warm_start(tmp_path_factory: pytest.TempPathFactory) -> tuple[Parts, LoopRun]:
    return _warm_start_loop(tmp_path_factory.mktemp("warm"), "fit")


def _offline_fit(parts: Parts, seed: int) -> RBFNetworks:
    """The run's networks (zero weights) fitted offline on ``fit_samples`` tube states drawn with ``seed``."""
    ctrl = parts.controller
    assert isinstance(ctrl, RBFAdaptiveController)
    fitted = _fresh(ctrl.networks)
    fitting.fit(fitted, tube_samples(parts.robot, parts.plan, parts.scenario.rbf.fit_samples, seed=seed))
    return fitted


def test_warm_start_fit_is_the_offline_fit_and_as_close_to_pinocchio_as_its_held_out_states(
        warm_start: tuple[Parts, LoopRun], samples: tuple[fitting.Samples, fitting.Samples]) -> None:
    parts, loop = warm_start
    offline = _offline_fit(parts, parts.scenario.seed)
    at_start = _offline_matrices_at(offline, loop.log["q"][0], loop.log["dq"][0])
    held_out = fitting.relative_errors(offline, samples[1])
    for name, matrix in at_start.items():
        true, learned = loop.matrices[name][0], loop.matrices[f"{name}_hat"][0]
        np.testing.assert_allclose(learned, matrix, rtol=WARM_START_TOL, atol=WARM_START_TOL * np.abs(true).max(),
                                   err_msg=name)
        rel = float(np.linalg.norm(learned - true) / np.linalg.norm(true))
        assert rel < np.percentile(held_out[name], WARM_START_PERCENTILE), (name, rel)


def test_a_warm_start_fitted_to_another_draw_of_the_tube_is_not_the_runs(warm_start: tuple[Parts, LoopRun]
                                                                          ) -> None:
    """Fitted on the tube drawn with another seed, the networks are as close to Pinocchio at the start state
    (what the old check looked at: under 5 %, 10 %, 5 %) but are not the run's warm start."""
    parts, loop = warm_start
    other = _offline_matrices_at(_offline_fit(parts, parts.scenario.seed + 1), loop.log["q"][0], loop.log["dq"][0])
    differs = []
    for name, matrix in other.items():
        true, learned = loop.matrices[name][0], loop.matrices[f"{name}_hat"][0]
        assert np.linalg.norm(matrix - true) / np.linalg.norm(true) < {"Dx": 0.05, "Cx": 0.10, "Gx": 0.05}[name]
        differs.append(not np.allclose(learned, matrix, rtol=WARM_START_TOL, atol=WARM_START_TOL * np.abs(true).max()))
    assert all(differs)


def test_zero_start_learns_nothing_before_the_first_update(tmp_path: Path) -> None:
    _, loop = _warm_start_loop(tmp_path, "zero")
    for name in ("Dx", "Cx", "Gx"):
        np.testing.assert_array_equal(loop.matrices[f"{name}_hat"][0], 0.0)
