"""Learning that converges (control/laws.py, control/networks.py, control/learned_model.py, sim/heldout.py):

- each new law is eq. (23) plus its own term: with that term's gain at zero it gives eq. (23)'s run bit for bit;
- the prediction error's pairing (finite-difference ẍ at the mid-period state, the held F_x) matches
  Pinocchio's workspace dynamics to a fraction of a per mille, and no law sees the plant's ẍ;
- recursive least squares equals batch least squares on the same samples (a second implementation);
- the Ĉ_x form linear in q̇ equals Σ_i q̇_i C_i(q) by hand, and the kernel's F_x and rates agree with the
  networks' own matrices;
- the learned model file round-trips, refuses another arm or shape, and a warm start from it starts from it;
- the multisine reference against its derivatives by finite differences, and its reach is checked;
- ``excite`` learns D_x and G_x on held-out states to the issue's targets (2 %, 1 %), and the shipped
  model file equals a rerun of ``excite``;
- ``paper-learned`` (warm-started from that file) tracks over its first 2 s within 1.2× the exact model and
  at most half of the same networks and law from zero weights.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from last_bits import nudged

from rbfcontrol.control.controllers import AdaptationGains, Gains, Measurement, RBFAdaptiveController
from rbfcontrol.control.laws import CompositeLaw, PeriodSample, PredictionGains, RLSLaw, make_law
from rbfcontrol.control.learned_model import LearnedModel
from rbfcontrol.control.networks import RBFNetworks, regressor
from rbfcontrol.control.rbf import GaussianLayer
from rbfcontrol.errors import ModelFileError, ScenarioError, UnreachableTrajectoryError
from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.extends import SCENARIO_DIR
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.sim.trajectories import MultiSine

SHORT_S = 1.0  # [s] of the short runs
EXCITE_DX_TARGET, EXCITE_GX_TARGET = 0.02, 0.01  # [-] held-out medians after 60 s (the issue's targets)
WARM_WINDOW_S = 2.0  # [s] the first seconds of paper-learned compared
WARM_VS_EXACT, WARM_VS_ZERO = 1.2, 0.5  # [-] the issue's bounds on paper-learned's RMS tracking error
PAIRING_RTOL = 1e-3  # [-] model mismatch of the mid-period pairing, relative to the inertial force
FD_STEP_S = 1e-6  # [s]
#: [-] the shipped model against a rerun, as a share of its largest weight (65.8): 60 s of least squares amplify
#: a last-bit difference to at most 1.84e-9 of it (1.21e-7 in a weight; ``python tests/last_bits.py``, inputs
#: scaled by 1 ± 1e-15 and 1 ± 4e-15; an AMD EPYC against the file's Intel Xeon: 1.75e-9): ten times that.
MODEL_FILE_TOL = 2e-8


# --- laws ---------------------------------------------------------------------------------------------
def _paper_tuned(tmp_path: Path, extra: str) -> Scenario:
    path = tmp_path / "variant.toml"
    path.write_text(f'extends = "paper-tuned"\n\n[controller]\n{extra}\n')
    return Scenario.load(path).with_overrides(duration_s=SHORT_S)


@pytest.mark.parametrize("extra", ['law = "composite"\ncomposite = 0.0', 'law = "rls"\nrls_gain = 0.0'])
def test_a_new_law_with_its_own_gain_at_zero_is_eq_23_bit_for_bit(tmp_path: Path, extra: str) -> None:
    # both on the compiled engine, the law's own term skipped (and on the reference path: both on it)
    for fused in (True, False):
        plain = build(Scenario.load("paper-tuned").with_overrides(duration_s=SHORT_S)).loop(fused=fused).run()
        variant = build(_paper_tuned(tmp_path, extra)).loop(fused=fused).run()
        for key in ("x", "F_x", "tau"):
            np.testing.assert_array_equal(variant.log[key], plain.log[key], err_msg=key)
        for key in ("Dx_hat", "Gx_hat", "Dx", "Gx"):
            np.testing.assert_array_equal(variant.matrices[key], plain.matrices[key], err_msg=key)
    variant = simulate(_paper_tuned(tmp_path, extra))
    plain = simulate(Scenario.load("paper-tuned").with_overrides(duration_s=SHORT_S))
    for key in ("x", "F_x", "tau", "err_Dx", "err_Gx"):
        np.testing.assert_array_equal(variant.log[key], plain.log[key], err_msg=key)


@pytest.mark.parametrize("extra", ['law = "composite"\ncomposite = 50.0', 'law = "rls"\nrls_gain = 1.0'])
def test_a_new_law_with_its_gain_on_moves_the_weights_beyond_eq_23(tmp_path: Path, extra: str) -> None:
    plain = simulate(Scenario.load("paper-tuned").with_overrides(duration_s=SHORT_S))
    variant = simulate(_paper_tuned(tmp_path, extra))
    assert not np.allclose(variant.model.networks.flat, plain.model.networks.flat)  # type: ignore[union-attr]


def test_the_mid_period_pairing_matches_pinocchios_workspace_dynamics() -> None:
    """y = F_x − F_e against Λ_x ẍ + μ_x ẋ + p_x at the mid-period state, with ẍ by finite differences."""
    result = simulate(Scenario.load("excite").with_overrides(duration_s=SHORT_S), "exact")
    robot, log, dt = result.robot, result.log, result.scenario.dt_s
    xdot = np.array([robot.jacobian(q) @ dq for q, dq in zip(log["q"], log["dq"], strict=True)])
    mismatch, inertial = [], []
    for k in range(0, len(log["t"]) - 1, 10):
        s = PeriodSample.between(log["q"][k], log["dq"][k], xdot[k], log["F_e_measured"][k], log["q"][k + 1],
                                 log["dq"][k + 1], xdot[k + 1], log["F_e_measured"][k + 1], log["F_x"][k], dt)
        lam, mu, p = robot.workspace_dynamics(s.q_rad, s.dq_rad_s)
        mismatch.append(lam @ s.ddx_m_s2 + mu @ s.dx_m_s + p - s.force_n)
        inertial.append(lam @ s.ddx_m_s2)
    assert np.sqrt(np.mean(np.square(mismatch))) < PAIRING_RTOL * np.sqrt(np.mean(np.square(inertial)))


def _networks(rng: np.random.Generator, c_form: str = "linear_dq", n: int = 3) -> RBFNetworks:
    layer_q = GaussianLayer(rng.uniform(-1, 1, (6, n)), 0.8)
    layer_c = GaussianLayer(rng.uniform(-1, 1, (4, n if c_form == "linear_dq" else 2 * n)), 0.9)
    return RBFNetworks(layer_q, layer_c, rng.normal(size=9 * 6 + 9 * (4 * (n if c_form == "linear_dq" else 1)) + 18),
                       c_form=c_form)


def _sample(rng: np.random.Generator) -> PeriodSample:
    return PeriodSample(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, 3),
                        rng.uniform(-3, 3, 3), rng.uniform(-20, 20, 3))


def test_recursive_least_squares_equals_batch_least_squares_on_the_same_samples(rng: np.random.Generator) -> None:
    """With no forgetting, P(0) = p₀ I from zero weights, RLS is the ridge solution with ridge 1/p₀."""
    networks = _networks(rng)
    networks.flat[:] = 0.0
    gains = PredictionGains(rls_gain=1.0, every=1, initial_covariance=100.0, max_covariance=1e9)
    law = RLSLaw(networks, gains)
    samples = [_sample(rng) for _ in range(400)]
    for sample in samples:
        law.observe(sample, 0.001)
    phi_q, phi_c = networks.activations(np.array([s.q_rad for s in samples]), np.array([s.dq_rad_s for s in samples]))
    psi = regressor(phi_q, phi_c, np.array([s.dx_m_s for s in samples]), np.array([s.ddx_m_s2 for s in samples]))
    targets = np.array([s.force_n for s in samples])
    batch = np.linalg.solve(psi.T @ psi + np.eye(psi.shape[1]) / 100.0, psi.T @ targets).T
    np.testing.assert_allclose(networks.rows(), batch, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("c_form", ["z", "linear_dq"])
@pytest.mark.parametrize("joints", [3, 2, 6])
def test_the_compiled_composite_step_is_the_normalised_gradient_of_the_networks_own_error(
        rng: np.random.Generator, c_form: str, joints: int) -> None:
    """ε from the networks' matrices (D̂_x ẍ + Ĉ_x ẋ + Ĝ_x − y) and the step of eq. (23)'s composite term by
    NumPy's regressor, against the compiled kernels the law runs, on arms of 3 and other numbers of joints."""
    networks = _networks(rng, c_form, joints)
    before = networks.rows()
    sample = PeriodSample(rng.uniform(-1, 1, joints), rng.uniform(-1, 1, joints), rng.uniform(-0.5, 0.5, 3),
                          rng.uniform(-3, 3, 3), rng.uniform(-20, 20, 3))
    d_hat, c_hat, g_hat = networks.matrices(sample.q_rad, sample.dq_rad_s)
    err = d_hat @ sample.ddx_m_s2 + c_hat @ sample.dx_m_s + g_hat - sample.force_n
    phi_q, phi_c = networks.activations(sample.q_rad, sample.dq_rad_s)
    psi = regressor(phi_q, phi_c, sample.dx_m_s, sample.ddx_m_s2)[0]
    CompositeLaw(networks, PredictionGains(composite_1_s=50.0)).observe(sample, 0.001)
    want = before - (0.001 * 50.0 / (1.0 + psi @ psi)) * np.outer(err, psi)
    np.testing.assert_allclose(networks.rows(), want, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("bound", [1e9, 0.05])
def test_one_rls_update_is_the_textbook_formula_with_forgetting(rng: np.random.Generator, bound: float) -> None:
    """The compiled update against NumPy's ``g = P ψ / (λ + ψᵀ P ψ)``, ``W − ρ ε gᵀ``, ``(P − g ψᵀ P)/λ``, from a random
    symmetric positive-definite P, with the bound on P's mean diagonal off and on."""
    networks = _networks(rng)
    gains = PredictionGains(rls_gain=0.7, forgetting=0.95, every=1, initial_covariance=0.01, max_covariance=bound)
    law = RLSLaw(networks, gains)
    root = rng.normal(size=(law.size, law.size)) / law.size
    law.covariance[:] = root @ root.T + 0.1 * np.eye(law.size)
    cov, rows, sample = law.covariance.copy(), networks.rows(), _sample(rng)
    phi_q, phi_c = networks.activations(sample.q_rad, sample.dq_rad_s)
    psi = regressor(phi_q, phi_c, sample.dx_m_s, sample.ddx_m_s2)[0]
    err = rows @ psi - sample.force_n
    gain = cov @ psi / (0.95 + psi @ cov @ psi)
    want_cov = (cov - np.outer(gain, psi @ cov)) / 0.95
    mean_diagonal = np.trace(want_cov) / law.size
    assert (mean_diagonal > bound) == (bound < 1.0)  # the bound binds in the second case only
    want_cov *= min(1.0, bound / mean_diagonal)
    law.observe(sample, 0.001)
    np.testing.assert_allclose(networks.rows(), rows - 0.7 * np.outer(err, gain), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(law.covariance, want_cov, rtol=0.0, atol=1e-13 * np.abs(want_cov).max())
    assert np.array_equal(law.covariance, law.covariance.T)


def test_the_period_sample_is_the_mean_of_its_two_ends(rng: np.random.Generator) -> None:
    ends = [rng.normal(size=size) for size in (4, 4, 3, 3, 4, 4, 3, 3, 3)]
    q0, dq0, dx0, fe0, q1, dq1, dx1, fe1, f_x = ends
    s = PeriodSample.between(q0, dq0, dx0, fe0, q1, dq1, dx1, fe1, f_x, 0.002)
    for got, want in ((s.q_rad, (q0 + q1) / 2), (s.dq_rad_s, (dq0 + dq1) / 2), (s.dx_m_s, (dx0 + dx1) / 2),
                      (s.ddx_m_s2, (dx1 - dx0) / 0.002), (s.force_n, f_x - (fe0 + fe1) / 2)):
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)


def test_rls_covariance_is_bounded_without_excitation(rng: np.random.Generator) -> None:
    networks = _networks(rng)
    gains = PredictionGains(rls_gain=1.0, forgetting=0.9, every=1, initial_covariance=1.0, max_covariance=50.0)
    law = RLSLaw(networks, gains)
    still = _sample(rng)
    for _ in range(500):  # the same sample over and over: forgetting alone would wind P up without bound
        law.observe(still, 0.001)
    assert np.trace(law.covariance) / law.size <= 50.0 * (1 + 1e-12)


def test_linear_in_dq_form_of_cx_is_the_sum_over_joint_rates(rng: np.random.Generator) -> None:
    networks = _networks(rng)
    q, dq = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    xi = np.exp(-np.sum((networks.c.layer.centres - q) ** 2, axis=1) / (2 * networks.c.layer.widths**2))
    w = networks.c.weights.reshape(3, 3, 3, networks.c.layer.size)  # [k, j, i, l]
    by_hand = np.einsum("kjil,i,l->kj", w, dq, xi)
    np.testing.assert_allclose(networks.matrices(q, dq)[1], by_hand, rtol=1e-12)


@pytest.mark.parametrize("c_form", ["z", "linear_dq"])
def test_the_kernels_learned_matrices_are_the_networks_own(rng: np.random.Generator, c_form: str) -> None:
    networks = _networks(rng, c_form)
    ctrl = RBFAdaptiveController(Gains(), AdaptationGains(), networks)
    q, dq = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    meas = Measurement(0.0, q, dq, rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), np.zeros(3))
    ctrl.force(meas, *(rng.uniform(-1, 1, 3) for _ in range(3)))
    for got, want in zip(ctrl.learned_matrices(), networks.matrices(q, dq), strict=True):  # type: ignore[arg-type]
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14)


def test_a_law_never_sees_the_plants_acceleration() -> None:
    """The laws' inputs are the controller's measurements (q, q̇, x, ẋ, F_e) and its own F_x: no ẍ field."""
    assert {f.name for f in dataclasses.fields(Measurement)} == {"t_s", "q_rad", "dq_rad_s", "x_m", "dx_m_s", "f_e_n",
                                                                 "true_matrices"}


# --- the model file -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short_rbf_run() -> Result:
    return simulate(Scenario.load("excite").with_overrides(duration_s=SHORT_S))


def test_model_file_round_trips_and_evaluates_like_the_controller(short_rbf_run: Result, tmp_path: Path,
                                                                  rng: np.random.Generator) -> None:
    model = short_rbf_run.model
    assert model is not None
    path = model.save(tmp_path / "model.npz")
    loaded = LearnedModel.load(path)
    assert (loaded.robot, loaded.n, loaded.ee_frame, loaded.networks.c_form) == ("paper_3r", 3, "ee", "linear_dq")
    with np.load(path, allow_pickle=False) as data:
        assert {"centres_q", "widths_q", "centres_z", "widths_z", "W_D", "W_C", "W_G", "meta"} <= set(data.files)
        assert data["W_Cq"].shape == (3, 3, 3, model.networks.c.layer.size)
    for _ in range(5):
        q, dq = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
        for got, want in zip(loaded.matrices(q, dq), model.matrices(q, dq), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-15)


def test_a_warm_start_from_a_model_file_starts_from_its_weights(short_rbf_run: Result, tmp_path: Path) -> None:
    short_rbf_run.model.save(tmp_path / "model.npz")  # type: ignore[union-attr]
    scenario = tmp_path / "warm.toml"
    scenario.write_text('extends = "excite"\n\n[controller.rbf]\ninitial = "file"\nweights = "model.npz"\n')
    parts = build(Scenario.load(scenario).with_overrides(duration_s=SHORT_S))
    np.testing.assert_array_equal(parts.controller.networks.flat,  # type: ignore[attr-defined]
                                  short_rbf_run.model.networks.flat)  # type: ignore[union-attr]


@pytest.mark.parametrize(("content", "message"), [
    (None, "file not found"),
    (b"not a zip at all", "is not an npz file"),
    ("arm", "is a model of 'other_arm'"),
    ("shape", "do not fit layers"),
])
def test_a_bad_weights_file_is_refused_in_one_clear_line(short_rbf_run: Result, tmp_path: Path,
                                                        content: bytes | str | None, message: str) -> None:
    path = tmp_path / "model.npz"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content == "arm":
        other = dataclasses.replace(short_rbf_run.model, robot="other_arm")  # type: ignore[type-var]
        other.save(path)
    elif content == "shape":
        arrays = short_rbf_run.model.arrays()  # type: ignore[union-attr]
        arrays["W_D"] = arrays["W_D"][:, :, :-1]
        np.savez(path, **arrays)
    scenario = tmp_path / "warm.toml"
    scenario.write_text('extends = "excite"\n\n[controller.rbf]\ninitial = "file"\nweights = "model.npz"\n')
    if content is None:
        with pytest.raises(ScenarioError, match=r"controller\.rbf\.weights: file not found"):
            Scenario.load(scenario)
        return
    with pytest.raises(ModelFileError, match=message):
        build(Scenario.load(scenario).with_overrides(duration_s=SHORT_S))


# --- the multisine ------------------------------------------------------------------------------------------
def test_multisine_velocity_and_acceleration_are_its_derivatives(rng: np.random.Generator) -> None:
    ref = MultiSine((1.0, 1.0, 0.2), 0.7, (1, 2, 5), tuple(map(tuple, rng.uniform(0, 0.1, (3, 3)))),
                    tuple(map(tuple, rng.uniform(0, 6, (3, 3)))))
    for t in rng.uniform(0, 20, 10):
        _, vel, acc = ref.evaluate(float(t))
        fd_v = (ref.evaluate(t + FD_STEP_S)[0] - ref.evaluate(t - FD_STEP_S)[0]) / (2 * FD_STEP_S)
        fd_a = (ref.evaluate(t + FD_STEP_S)[1] - ref.evaluate(t - FD_STEP_S)[1]) / (2 * FD_STEP_S)
        np.testing.assert_allclose(vel, fd_v, atol=1e-8)
        np.testing.assert_allclose(acc, fd_a, atol=1e-7)


def test_a_multisine_that_leaves_the_reach_is_refused_with_the_time(tmp_path: Path) -> None:
    path = tmp_path / "far.toml"
    path.write_text((SCENARIO_DIR / "excite.toml").read_text().replace("center = [0.87607, 1.0, 0.05]",
                                                                        "center = [1.4, 1.0, 0.05]"))
    with pytest.raises(UnreachableTrajectoryError, match=r"at t = 0\.82 s the path point"):
        simulate(Scenario.load(path).with_overrides(duration_s=SHORT_S))


@pytest.mark.parametrize(("extra", "key", "message"), [
    ('law = "rls"\nforgetting = -0.5', "controller.forgetting", "must be > 0"),
    ('law = "rls"\nforgetting = nan', "controller.forgetting", "finite"),
    ('law = "rls"\nrls_every = 0', "controller.rls_every", "whole number from 1"),
    ('law = "rls"\nrls_every = 100000', "controller.rls_every", "whole number from 1 to 10000"),
    ('law = "rls"\ninitial_covariance = -1.0', "controller.initial_covariance", "must be > 0"),
    ('law = "composite"\ncomposite = -3.0', "controller.composite", "must be >= 0"),
    ('law = "tracking"\nrls_gain = 0.5', "controller.rls_gain", "belongs to law = 'rls'"),
    ('law = "lms"', "controller.law", "must be one of"),
])
def test_a_bad_law_gain_is_refused_naming_its_key(tmp_path: Path, extra: str, key: str, message: str) -> None:
    with pytest.raises(ScenarioError, match=rf"{key}.*{message}"):
        _paper_tuned(tmp_path, extra)


def test_a_law_name_is_one_of_the_laws() -> None:
    with pytest.raises(ValueError, match=r"controller\.law"):
        make_law("lms", _networks(np.random.default_rng(0)), PredictionGains())


# --- excite, 60 s -------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def excite_run() -> Result:
    return simulate(Scenario.load("excite"))


def test_excite_covers_the_region_the_issue_asks(excite_run: Result) -> None:
    extent = np.ptp(excite_run.log["x"], axis=0)
    assert extent[0] >= 0.3 and extent[1] >= 0.3 and extent[2] >= 0.2, extent


def test_excite_learns_dx_and_gx_on_held_out_states(excite_run: Result) -> None:
    m = excite_run.metrics
    assert m["heldout_states"] == 1000
    assert m["heldout_rel_err_Dx"] <= EXCITE_DX_TARGET and m["heldout_rel_err_Gx"] <= EXCITE_GX_TARGET, m


def _assert_shipped_model(rerun: LearnedModel | None) -> None:
    shipped = LearnedModel.load(SCENARIO_DIR / "excite-model.npz")
    assert rerun is not None
    np.testing.assert_allclose(shipped.networks.flat, rerun.networks.flat, rtol=0.0,
                               atol=MODEL_FILE_TOL * np.abs(shipped.networks.flat).max())
    # the centres come from the planned path's box, a few operations deep: round-off only
    np.testing.assert_allclose(shipped.networks.d.layer.centres, rerun.networks.d.layer.centres, rtol=1e-12,
                               atol=1e-12)


def test_the_shipped_excite_model_equals_a_rerun(excite_run: Result) -> None:
    _assert_shipped_model(excite_run.model)


def test_a_rerun_whose_inputs_moved_by_their_last_bits_still_equals_the_shipped_model(excite_run: Result) -> None:
    """Another CPU, made here: excite's inputs scaled by 1 + 1e-15 (tests/last_bits.py). The weights move, and stay
    within the shipped model's tolerance."""
    moved = simulate(nudged(Scenario.load("excite"))).model
    assert moved is not None and excite_run.model is not None
    assert not np.array_equal(moved.networks.flat, excite_run.model.networks.flat)
    _assert_shipped_model(moved)


# --- paper-learned, the first 2 s ----------------------------------------------------------------------------
def _rms_first(result: Result) -> float:
    err = np.linalg.norm(result.log["x_d"] - result.log["x"], axis=1)[result.log["t"] < WARM_WINDOW_S]
    return float(np.sqrt(np.mean(err**2)))


def test_paper_learned_tracks_near_the_exact_model_and_far_better_than_from_zero() -> None:
    learned = Scenario.load("paper-learned").with_overrides(duration_s=WARM_WINDOW_S)
    warm_nets = build(learned).controller.networks  # type: ignore[attr-defined]
    zero_nets = RBFNetworks(warm_nets.d.layer, warm_nets.c.layer, c_form=warm_nets.c_form)
    from_zero = RBFAdaptiveController(learned.gains, learned.adaptation, zero_nets,
                                      make_law(learned.law, zero_nets, learned.prediction))
    warm = _rms_first(simulate(learned))
    zero = _rms_first(simulate(learned, from_zero))
    exact = _rms_first(simulate(learned, "exact"))
    assert warm <= WARM_VS_EXACT * exact and warm <= WARM_VS_ZERO * zero, (warm, zero, exact)
