"""Robust adaptation beyond the paper (AdaptationGains, Gains.boundary_layer_m_s): each option on the
controller by itself (σ-modification, projection, dead zone, boundary layer), the paper's law with large
gains diverging under sensor noise while paper-robust (and small Γ, M alone) completes the same run,
and the weight norm over 60 s of the same circle with and without σ-modification.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rbfcontrol.control.controllers import AdaptationGains, Gains, Measurement, RBFAdaptiveController
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.control.rbf import GaussianLayer
from rbfcontrol.control.reference import robust_term as reference_robust_term
from rbfcontrol.errors import SimulationError
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

DT_S = 0.001  # [s] control period
NODES_Q, NODES_Z = 5, 7  # nodes of the q layer (D̂_x, Ĝ_x) and of the z = [q; q̇] layer (Ĉ_x)
ROUND_OFF = 1e-13  # [-] relative: one multiplication in another order
#: words that name the quantity that ran away, in the SimulationError's message
DIVERGED_QUANTITIES = ("joint rate", "joint angles", "command F_x", "impedance trajectory", "tracking error",
                       "weights")
TURN_S = 2.0  # [s] one turn of the circle: 2π / ω with ω = π rad/s
DRIFT_CHECK_S = 30.0  # [s] the weight norm over the last 30 s against the turn that ends at 30 s
#: [-] σ-modification holds ‖W‖ over 30-60 s: the largest per-turn mean and the largest value exceed
#: those of the turn ending at 30 s by under 1 % and 3 % (measured +0.34 % and +1.97 %), and the trend of
#: the per-turn mean, as a fraction of its level per 30 s, stays under 1 % (measured +0.31 %). The paper's
#: law without σ, same run otherwise, fails all three: +2.47 %, +3.85 %, +2.85 %.
DRIFT_MEAN_RISE_BOUND, DRIFT_MAX_RISE_BOUND, DRIFT_TREND_BOUND = 0.01, 0.03, 0.01
#: [-] RMS |x_d - x| of an rbf run against the exact model's in the same scenario (the issue's bar for
#: paper-tuned): measured 0.67-0.77 here (under sensor noise the exact model's D_x ẍ_r carries the noise
#: that reaches ẍ_d); a controller that learns nothing (pd) is at 24 (noisy spiral) and 65 (circle).
OVER_EXACT_BOUND = 2.0
REFERENCE_TURNS_S = 4.0  # [s] the exact model's run on the flat circle: periodic once its 0.1 s transient is over


# --- each option on the controller -----------------------------------------------------------------
def _controller(rng: np.random.Generator, adaptation: AdaptationGains, gains: Gains | None = None,
                flat: np.ndarray | None = None) -> RBFAdaptiveController:
    layer_q = GaussianLayer(rng.uniform(-1.5, 1.5, (NODES_Q, 3)), rng.uniform(0.5, 3.0, NODES_Q))
    layer_z = GaussianLayer(rng.uniform(-1.5, 1.5, (NODES_Z, 6)), rng.uniform(0.5, 3.0, NODES_Z))
    if flat is None:
        flat = rng.normal(scale=2.0, size=9 * NODES_Q + 9 * NODES_Z + 3 * NODES_Q)
    return RBFAdaptiveController(gains or Gains(), adaptation, RBFNetworks(layer_q, layer_z, flat))


def _state(rng: np.random.Generator, r_m_s: np.ndarray) -> tuple[Measurement, np.ndarray, np.ndarray, np.ndarray]:
    """A measured state and an impedance trajectory with e = x_d - x = 0, so r = ẋ_d - ẋ = ``r_m_s``."""
    meas = Measurement(t_s=1.0, q_rad=rng.uniform(-1.5, 1.5, 3), dq_rad_s=rng.uniform(-1.5, 1.5, 3),
                       x_m=rng.uniform(0.5, 1.5, 3), dx_m_s=rng.normal(scale=0.5, size=3),
                       f_e_n=rng.uniform(0.0, 150.0, 3))
    return meas, meas.x_m.copy(), meas.dx_m_s + r_m_s, rng.normal(scale=3.0, size=3)


def _step(ctrl: RBFAdaptiveController, state: tuple[Measurement, np.ndarray, np.ndarray, np.ndarray]
          ) -> np.ndarray:
    f_x = ctrl.force(*state)
    ctrl.advance(DT_S)
    return f_x


def test_sigma_modification_shrinks_the_weights_by_one_minus_sigma_dt_when_the_rates_are_zero(
        rng: np.random.Generator) -> None:
    sigma = 0.5  # [1/s]
    ctrl = _controller(rng, AdaptationGains(gamma=50.0, m=50.0, n=4000.0, sigma_1_s=sigma))
    before = ctrl.networks.flat.copy()
    _step(ctrl, _state(rng, np.zeros(3)))  # r = 0: every rate of eq. (23) is zero
    np.testing.assert_allclose(ctrl.networks.flat, before * (1.0 - sigma * DT_S), rtol=ROUND_OFF, atol=0)
    assert not np.array_equal(ctrl.networks.flat, before)


def _network_norms(ctrl: RBFAdaptiveController) -> list[float]:
    return [float(np.linalg.norm(w)) for w in ctrl.networks.split(ctrl.networks.flat)]


def test_projection_scales_a_network_outside_the_ball_back_exactly_onto_it_and_leaves_the_others(
        rng: np.random.Generator) -> None:
    bound = 20.0
    ctrl = _controller(rng, AdaptationGains(projection=bound))
    d, c, g = ctrl.networks.split(ctrl.networks.flat)
    d *= 50.0 / np.linalg.norm(d)  # D̂_x outside the ball, Ĉ_x and Ĝ_x inside it
    c *= 5.0 / np.linalg.norm(c)
    g *= 19.9 / np.linalg.norm(g)
    before = [w.copy() for w in (d, c, g)]
    _step(ctrl, _state(rng, np.zeros(3)))  # zero rates, no leakage: only the projection acts
    after = ctrl.networks.split(ctrl.networks.flat)
    assert _network_norms(ctrl) == pytest.approx([bound, 5.0, 19.9], rel=ROUND_OFF)
    np.testing.assert_allclose(after[0], before[0] * (bound / 50.0), rtol=ROUND_OFF, atol=0)  # same direction
    np.testing.assert_array_equal(after[1], before[1])
    np.testing.assert_array_equal(after[2], before[2])


def test_dead_zone_skips_the_update_while_the_sliding_variable_is_inside_it(rng: np.random.Generator) -> None:
    dead_zone = 0.05  # [m/s]
    ctrl = _controller(rng, AdaptationGains(gamma=50.0, m=50.0, n=4000.0, dead_zone_m_s=dead_zone))
    before = ctrl.networks.flat.copy()
    _step(ctrl, _state(rng, np.array([0.02, -0.02, 0.02])))  # ‖r‖ = 0.035 m/s
    np.testing.assert_array_equal(ctrl.networks.flat, before)


def test_dead_zone_applies_the_papers_update_once_the_sliding_variable_leaves_it(
        rng: np.random.Generator) -> None:
    adaptation = AdaptationGains(gamma=50.0, m=50.0, n=4000.0)
    seed = int(rng.integers(2**31))
    with_zone = _controller(np.random.default_rng(seed), dataclasses.replace(adaptation, dead_zone_m_s=0.05))
    without = _controller(np.random.default_rng(seed), adaptation)
    before = with_zone.networks.flat.copy()
    r = np.array([0.04, -0.04, 0.04])  # ‖r‖ = 0.069 m/s
    state = _state(rng, r)
    np.testing.assert_array_equal(_step(with_zone, state), _step(without, state))
    np.testing.assert_array_equal(with_zone.networks.flat, without.networks.flat)
    assert not np.array_equal(with_zone.networks.flat, before)


def robust_term(r: np.ndarray, gains: Gains) -> np.ndarray:
    """eq. (21)'s robust term by the reference (rbfcontrol/control/reference.py)."""
    return reference_robust_term(r, gains.k_s_n, gains.boundary_layer_m_s)


def test_boundary_layer_gives_k_s_r_over_phi_inside_and_plus_minus_k_s_outside(rng: np.random.Generator) -> None:
    k_s, phi, k = 2.0, 0.1, 50.0  # [N], [m/s], [N s/m]
    gains = Gains(lambda_1_s=5.0, k_n_s_m=k, k_s_n=k_s, boundary_layer_m_s=phi)
    r = np.array([0.25 * phi, -0.6 * phi, 0.0])
    np.testing.assert_allclose(robust_term(r, gains), k_s * r / phi, rtol=ROUND_OFF, atol=0)
    for outside in (np.array([1.5 * phi, -4.0 * phi, 100.0 * phi]), np.array([-phi, phi, -1.01 * phi])):
        np.testing.assert_array_equal(robust_term(outside, gains), k_s * np.sign(outside))
    # through the controller, with zero weights: F_x = F_e + K r + k_s sat(r/φ)
    ctrl = _controller(rng, AdaptationGains(), gains, np.zeros(9 * NODES_Q + 9 * NODES_Z + 3 * NODES_Q))
    mixed = np.array([0.5 * phi, -3.0 * phi, 2.0 * phi])
    meas, x_d, dx_d, ddx_d = _state(rng, mixed)
    np.testing.assert_allclose(ctrl.force(meas, x_d, dx_d, ddx_d),
                               meas.f_e_n + k * mixed + k_s * np.array([0.5, -1.0, 1.0]), rtol=ROUND_OFF, atol=1e-12)


def test_without_a_boundary_layer_the_robust_term_is_k_s_sgn_r() -> None:
    gains = Gains(k_s_n=2.0, boundary_layer_m_s=0.0)
    r = np.array([1e-9, -0.5, 0.0])
    np.testing.assert_array_equal(robust_term(r, gains), [2.0, -2.0, 0.0])


# --- the paper's law with large gains under sensor noise, and what fixes it -----------------------
def _papers_law(scenario: Scenario) -> Scenario:
    """``scenario`` under paper-tuned's gains and networks (Γ = M = 100, N = 4000, sgn(r), no σ, projection
    or dead zone): the adaptive law as printed (benchmarks/bench_faults.py)."""
    tuned = Scenario.load("paper-tuned")
    return dataclasses.replace(scenario, adaptation=tuned.adaptation, gains=tuned.gains, rbf=tuned.rbf)


@pytest.fixture(scope="module")
def noisy() -> Scenario:
    return Scenario.load("fault-noise")  # paper-robust with 5 N of sensor noise, 10 s


def test_papers_law_with_tuned_gains_diverges_under_sensor_noise_keeping_its_log(noisy: Scenario) -> None:
    scenario = _papers_law(noisy)
    with pytest.raises(SimulationError) as info:
        simulate(scenario)
    err = info.value
    assert 0.0 < err.time_s < scenario.duration_s  # measured: 0.640 s
    message = str(err)
    assert f"t = {err.time_s:.3f} s" in message
    assert any(word in message for word in DIVERGED_QUANTITIES), message
    result = err.result
    assert isinstance(result, Result) and result.stopped == message
    rows = round(err.time_s / scenario.dt_s)
    assert len(result.log["t"]) == rows < round(scenario.duration_s / scenario.dt_s)
    for key in ("x", "x_d", "q", "dq", "F_x", "F_e_measured"):
        assert result.log[key].shape[0] == rows and np.all(np.isfinite(result.log[key])), key


@pytest.fixture(scope="module")
def noisy_exact_rms_m(noisy: Scenario) -> float:
    """RMS |x_d - x| [m] of the exact model on the noisy run (paper-robust's Λ, K, k_s, φ): 0.249 mm."""
    return float(simulate(noisy, "exact").metrics["rms_impedance_error_m"])


def test_paper_robust_completes_the_same_noisy_run_within_twice_the_exact_models_error(
        noisy: Scenario, noisy_exact_rms_m: float) -> None:
    tuned = Scenario.load("paper-tuned")
    assert noisy.rbf == tuned.rbf  # the same networks: only the adaptation and the robust term differ
    result = simulate(noisy)
    assert result.stopped is None and len(result.log["t"]) == round(noisy.duration_s / noisy.dt_s)
    assert result.metrics["rms_impedance_error_m"] < OVER_EXACT_BOUND * noisy_exact_rms_m  # 0.168 mm


def test_small_gamma_and_m_alone_fix_the_papers_law_under_sensor_noise(noisy: Scenario,
                                                                      noisy_exact_rms_m: float) -> None:
    """The D̂_x and Ĉ_x laws are driven by ẍ_r and ẋ_r, and ẍ_d = ẍ_c - (F_e - ...)/M_m carries every newton
    of sensor noise into ẍ_r: paper-robust's Γ = M = 1, with none of its guards, completes the run.
    (Measured, not asserted: projection, σ, the boundary layer or a dead zone alone, or all of them with
    Γ = M = 100, still stop at about 0.64 s.)"""
    law = _papers_law(noisy)
    scenario = dataclasses.replace(law, adaptation=dataclasses.replace(law.adaptation, gamma=noisy.adaptation.gamma,
                                                                       m=noisy.adaptation.m))
    assert (scenario.adaptation.sigma_1_s, scenario.adaptation.projection, scenario.gains.boundary_layer_m_s) == (
        0.0, 0.0, 0.0)
    result = simulate(scenario)
    assert result.stopped is None and len(result.log["t"]) == round(noisy.duration_s / noisy.dt_s)
    assert result.metrics["rms_impedance_error_m"] < OVER_EXACT_BOUND * noisy_exact_rms_m  # 0.171 mm


# --- weight drift over 60 s ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def drift_runs() -> dict[str, Result]:
    """60 s of the flat circle with 2 N of sensor noise: the paper's law and σ-modification (~5 s each)."""
    return {name: simulate(Scenario.load(name)) for name in ("drift-circle-60s", "drift-circle-60s-sigma")}


def _per_turn(result: Result) -> np.ndarray:
    """‖W‖ (turns, steps per turn): one row per turn of the circle."""
    steps = round(TURN_S / result.scenario.dt_s)
    norms = result.log["weight_norm"]
    assert len(norms) % steps == 0
    return norms.reshape(-1, steps)


def _trend_per_30_s(result: Result) -> float:
    """The slope of the per-turn mean ‖W‖ over the last 30 s, × 30 s, over its level at 30 s."""
    turns = _per_turn(result).mean(axis=1)
    first = round(DRIFT_CHECK_S / TURN_S)
    slope = np.polyfit(np.arange(len(turns) - first) * TURN_S, turns[first:], 1)[0]
    return float(slope * DRIFT_CHECK_S / turns[first - 1])


def drift_measures(result: Result) -> dict[str, float]:
    """How much ‖W‖ grows over 30-60 s, compared turn by turn (‖W‖ swings by ~5 % within one turn, so
    single samples are not comparable) with the turn ending at 30 s: the rise of the largest per-turn mean
    and of the largest value [-], and the trend of the per-turn mean per 30 s [-]."""
    turns = _per_turn(result)
    first = round(DRIFT_CHECK_S / TURN_S)
    reference, later = turns[first - 1], turns[first:]
    return {"mean rise": float(later.mean(axis=1).max() / reference.mean() - 1.0),
            "max rise": float(later.max() / reference.max() - 1.0), "trend": _trend_per_30_s(result)}


DRIFT_BOUNDS = {"mean rise": DRIFT_MEAN_RISE_BOUND, "max rise": DRIFT_MAX_RISE_BOUND, "trend": DRIFT_TREND_BOUND}


@pytest.fixture(scope="module")
def circle_exact_last_2s_m(drift_runs: dict[str, Result]) -> float:
    """RMS |x_d - x| [m] over the last 2 s of the exact model on the same circle, REFERENCE_TURNS_S long (the
    circle is flat and periodic: pd's last-2-s RMS is 6.874 mm after 4 s and 6.878 mm after 60 s)."""
    scenario = drift_runs["drift-circle-60s"].scenario.with_overrides(duration_s=REFERENCE_TURNS_S)
    return float(simulate(scenario, "exact").metrics["rms_impedance_error_last_2s_m"])  # 0.106 mm


def test_drift_runs_cover_60_s_and_track_within_twice_the_exact_models_error(
        drift_runs: dict[str, Result], circle_exact_last_2s_m: float) -> None:
    for name, result in drift_runs.items():
        assert result.stopped is None and len(result.log["t"]) == 60_000, name
        assert result.scenario.trajectory.z_rate_m_s == 0.0 and result.scenario.sensor.noise_std_n == 2.0
        last_2s = result.metrics["rms_impedance_error_last_2s_m"]  # 0.071 mm (no σ), 0.081 mm (σ)
        assert last_2s < OVER_EXACT_BOUND * circle_exact_last_2s_m, name


def test_sigma_modification_holds_the_weight_norm_over_the_last_30_s(drift_runs: dict[str, Result]) -> None:
    result = drift_runs["drift-circle-60s-sigma"]
    assert result.scenario.adaptation.sigma_1_s == 0.05 and result.scenario.adaptation.projection == 0.0
    measures = drift_measures(result)
    for key, bound in DRIFT_BOUNDS.items():
        assert abs(measures[key]) < bound, (key, measures)


def test_the_papers_law_without_sigma_fails_every_bound_sigma_modification_meets(
        drift_runs: dict[str, Result]) -> None:
    measures = drift_measures(drift_runs["drift-circle-60s"])
    for key, bound in DRIFT_BOUNDS.items():
        assert measures[key] > bound, (key, measures)


def test_papers_law_ends_with_a_larger_weight_norm_and_creeps_more_than_sigma_modification(
        drift_runs: dict[str, Result]) -> None:
    law, sigma = drift_runs["drift-circle-60s"], drift_runs["drift-circle-60s-sigma"]
    assert law.scenario.adaptation.sigma_1_s == 0.0
    assert law.log["weight_norm"][-1] > sigma.log["weight_norm"][-1]  # measured 20.25 vs 18.42
    assert _per_turn(law)[-1].mean() > _per_turn(sigma)[-1].mean()  # 20.57 vs 18.96
    assert _trend_per_30_s(law) > _trend_per_30_s(sigma)  # +2.85 % vs +0.31 % per 30 s
