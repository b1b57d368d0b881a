"""The parametric baseline (issue 31, item 1): Slotine and Li's regressor against Pinocchio's D, C, G, the
Christoffel form it rests on checked by finite differences, the controller against nominal (its Γ_θ = 0 case)
and against the heavier plant it must adapt to, and its bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scenario_text import simulate_refusal

from rbfcontrol.app.cli import main
from rbfcontrol.control.parametric import ParametricController
from rbfcontrol.errors import InputError
from rbfcontrol.model.regressor import (
    base_parameters,
    dynamic_parameters,
    joint_matrices,
    project_physical,
    slotine_li_regressor,
)
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

ARMS = ["paper", "ur5-wall", "panda-wall"]
HEAVY = {"plant.mass_scale": 1.3, "controller.law": "tracking"}


@pytest.mark.parametrize("arm", ARMS)
def test_the_slotine_li_regressor_gives_d_ddq_r_plus_c_dq_r_plus_g(rng: np.random.Generator, arm: str) -> None:
    """Y_SL θ = D q̈_r + C(q, q̇) q̇_r + G, with Pinocchio's C, on random states and references: to 1e-10."""
    robot = make_robot(Scenario.load(arm))
    model, data = robot.model, robot.data
    theta = dynamic_parameters(model)
    assert theta.shape == (10 * robot.n,)
    for _ in range(5):
        q = robot.config(rng.uniform(-1.5, 1.5, robot.n))
        dq, dq_r, ddq_r = rng.normal(size=(3, robot.n))
        mine = slotine_li_regressor(model, data, q, dq, dq_r, ddq_r) @ theta
        ref = (pin.crba(model, data, q) @ ddq_r + pin.computeCoriolisMatrix(model, data, q, dq) @ dq_r
               + pin.computeGeneralizedGravity(model, data, q))
        np.testing.assert_allclose(mine, ref, rtol=0.0, atol=1e-10 * np.abs(ref).max())


@pytest.mark.parametrize("arm", ARMS)
def test_pinocchios_coriolis_matrix_makes_d_dot_minus_2c_skew(rng: np.random.Generator, arm: str) -> None:
    """The premise of the polarisation: Ḋ − 2C is skew-symmetric, Ḋ = dD/dt along q̇ by central differences."""
    robot = make_robot(Scenario.load(arm))
    model, data = robot.model, robot.data
    h = 1e-6
    for _ in range(3):
        q0, dq = rng.uniform(-1.5, 1.5, robot.n), rng.normal(size=robot.n)
        d_dot = (pin.crba(model, data, robot.config(q0 + h * dq)) - pin.crba(model, data, robot.config(q0 - h * dq))
                 ) / (2 * h)
        n = d_dot - 2 * pin.computeCoriolisMatrix(model, data, robot.config(q0), dq)
        assert np.abs(n + n.T).max() < 1e-6 * np.abs(d_dot).max()


@pytest.mark.parametrize("arm", ARMS)
def test_the_regressors_matrices_are_pinocchios_and_linear_in_theta(rng: np.random.Generator, arm: str) -> None:
    """D, C, G from the regressor alone (what θ̂ implies, physical or not) against crba, computeCoriolisMatrix and
    computeGeneralizedGravity at the arm's own θ, to 1e-10; twice θ gives twice each, zero gives zero."""
    robot = make_robot(Scenario.load(arm))
    model, data = robot.model, robot.data
    theta = dynamic_parameters(model)
    q = robot.config(rng.uniform(-1.5, 1.5, robot.n))
    dq = rng.normal(size=robot.n)
    mine = joint_matrices(model, data, q, dq, theta)
    for got, ref in zip(mine, (pin.crba(model, data, q), pin.computeCoriolisMatrix(model, data, q, dq),
                               pin.computeGeneralizedGravity(model, data, q)), strict=True):
        np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-10 * np.abs(ref).max())
    for got, ref in zip(joint_matrices(model, data, q, dq, 2.0 * theta), mine, strict=True):
        np.testing.assert_allclose(got, 2.0 * ref, rtol=1e-12, atol=1e-12)
    assert all(not np.any(m) for m in joint_matrices(model, data, q, dq, np.zeros_like(theta)))


def test_held_parameters_are_nominal_itself() -> None:
    """Γ_θ = 0 keeps θ̂ at the controllers' model: J⁻ᵀ Y_SL θ̂ is then nominal's D_x ẍ_r + C_x ẋ_r + G_x (another
    implementation: the operational space's, where parametric's is the regressor's; both on the compiled engine),
    on a heavier plant, to round-off."""
    sc = apply_overrides(Scenario.load("paper-tuned"), HEAVY).with_overrides(duration_s=0.5)
    held = simulate(sc, ParametricController(sc.gains, make_robot(sc), 0.0))
    nominal = simulate(sc, "nominal")
    assert held.meta["engine"]["path"] == "compiled" and nominal.meta["engine"]["path"] == "compiled"
    np.testing.assert_allclose(held.log["x"], nominal.log["x"], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(held.log["tau"], nominal.log["tau"], rtol=0.0, atol=1e-9)


def test_adapting_the_parameters_takes_up_a_heavier_plant() -> None:
    """Links 30 % heavier than the model: nominal keeps its bias, parametric (Γ_θ = 10) adapts it away, and the
    total mass it ends with moves from the model's toward the plant's."""
    sc = apply_overrides(Scenario.load("paper-tuned"), {**HEAVY, "controller.kind": "parametric"}
                         ).with_overrides(duration_s=3.0)
    adapted, nominal = simulate(sc), simulate(sc, "nominal")
    assert adapted.controller == "parametric"
    last = {r.controller: r.metrics["rms_impedance_error_last_2s_m"] for r in (adapted, nominal)}
    assert last["parametric"] < 0.2 * last["nominal"], last
    model_mass = dynamic_parameters(make_robot(sc).model)[::10].sum()
    assert adapted.metrics["heldout_states"] > 100 and adapted.metrics["heldout_rel_err_Gx"] < 1.0
    assert np.isfinite(adapted.log["rel_err_Gx"]).all()
    controller = ParametricController(sc.gains, make_robot(sc), 10.0)
    simulate(sc, controller)
    assert controller.theta[::10].sum() > model_mass  # heavier, as the plant is


@pytest.mark.parametrize("arm", ARMS)
def test_the_base_parameters_give_the_same_torques_and_are_all_identifiable(rng: np.random.Generator,
                                                                            arm: str) -> None:
    """Y θ = Y₁ θ_b on states the QR never saw, to 1e-10; the rank is that of an SVD of an independent stack (a
    second algorithm); a θ_b put back as a full θ has the same torques; the excitation-free condition is finite."""
    robot = make_robot(Scenario.load(arm))
    base, theta = base_parameters(robot), dynamic_parameters(robot.model)
    assert base.columns.size + base.dependent.size == theta.size and np.isfinite(base.condition)
    theta_b, rows = base.reduce(theta), []
    for _ in range(30):
        y = np.asarray(pin.computeJointTorqueRegressor(robot.model, robot.data, robot.config(rng.uniform(-2, 2,
                       robot.n)), *rng.normal(size=(2, robot.n))), dtype=float)
        rows.append(y)
        tau = y @ theta
        np.testing.assert_allclose(y[:, base.columns] @ theta_b, tau, rtol=0.0, atol=1e-10 * np.abs(tau).max())
        np.testing.assert_allclose(y @ base.expand(theta_b), tau, rtol=0.0, atol=1e-10 * np.abs(tau).max())
    assert np.linalg.matrix_rank(np.vstack(rows)) == base.rank
    assert base.rank < theta.size  # the base body's mass, at least, moves no joint


def test_base_parameters_held_are_nominal_and_learn_the_arm_from_zero_on_excite() -> None:
    """With theta_base, Γ_θ = 0 from the model is nominal to round-off (the reduced regressor loses nothing), and
    rls from zero on excite reaches the full parameters' 0.1 % in 10 s with a P of rank × rank."""
    sc = apply_overrides(Scenario.load("paper-tuned"), HEAVY).with_overrides(duration_s=0.5)
    held = simulate(sc, ParametricController(sc.gains, make_robot(sc), 0.0, base=True))
    np.testing.assert_allclose(held.log["x"], simulate(sc, "nominal").log["x"], rtol=0.0, atol=1e-12)
    sc = apply_overrides(Scenario.load("excite"), {"controller.kind": "parametric", "controller.theta_initial": "zero",
                                                   "controller.gamma_theta": 0.0, "controller.theta_base": True,
                                                   "simulation.duration": 10.0})
    m = simulate(sc).metrics
    assert m["heldout_rel_err_Dx"] < 1e-3 and m["heldout_rel_err_Gx"] < 1e-3, m


def test_recursive_least_squares_from_zero_identifies_the_arm_on_excite() -> None:
    """excite's exciting multisine with its rls law, θ̂ from zero and no tracking term: after 10 s the held-out
    medians of θ̂'s D_x and G_x are within 0.1 % of the true matrices (the issue's target after 60 s)."""
    sc = apply_overrides(Scenario.load("excite"), {"controller.kind": "parametric", "controller.theta_initial": "zero",
                                                   "controller.gamma_theta": 0.0, "simulation.duration": 10.0})
    m = simulate(sc).metrics
    assert m["heldout_rel_err_Dx"] < 1e-3 and m["heldout_rel_err_Gx"] < 1e-3, m


def test_the_composite_law_alone_learns_a_heavier_plants_gravity() -> None:
    """Links 30 % heavier, Γ_θ = 0: with θ̂ held, G_x is 23 % off; the composite law's prediction-error gradient
    (γ_p = 10 1/s) takes it below 2 % in 5 s."""
    base = {**HEAVY, "controller.kind": "parametric", "controller.gamma_theta": 0.0}
    held, learned = (simulate(apply_overrides(Scenario.load("paper-tuned"), {**base, **law}).with_overrides(
        duration_s=5.0)).metrics["heldout_rel_err_Gx"] for law in ({}, {"controller.law": "composite",
                                                                       "controller.composite": 10.0}))
    assert held > 0.2 and learned < 0.02, (held, learned)


def test_friction_columns_track_paper_mismatch_at_or_below_rbf() -> None:
    """paper-mismatch (the plant heavier, with friction, quantized, one period late): with the viscous and
    Coulomb columns and Γ_θ = 100, parametric's error over the last 2 s is at most rbf's (the issue's target)."""
    sc = Scenario.load("paper-mismatch")
    rbf = simulate(sc).metrics["rms_impedance_error_last_2s_m"]
    assert sc.adaptation.theta_friction and sc.adaptation.gamma_theta == 100.0  # the scenario's own settings
    parametric = simulate(sc, "parametric")
    assert parametric.metrics["rms_impedance_error_last_2s_m"] <= rbf


@pytest.mark.parametrize(("table", "key", "message"), [
    ("gamma_theta = -1.0", "controller.gamma_theta", ">= 0"),
    ("gamma_theta = nan", "controller.gamma_theta", "finite"),
    ('theta_initial = "cad"', "controller.theta_initial", "must be one of"),
    ("theta_friction = 1", "controller.theta_friction", "true or false"),
    ("theta_friction_velocity = 0.0", "controller.theta_friction_velocity", "> 0"),
    ("theta_base = 1", "controller.theta_base", "true or false"),
])
def test_a_bad_parametric_key_is_refused_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str,
                                                   key: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'extends = "paper"\n\n[controller]\nkind = "parametric"\n{table}\n', encoding="utf-8")
    with pytest.raises(InputError, match=message) as err:
        Scenario.load(path)
    assert err.value.key == key
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and key in lines[0], lines


@pytest.mark.parametrize("arm", ["ur5-wall", "panda-wall"])
def test_on_a_redundant_arm_held_parameters_are_nominal_and_adapted_ones_beat_it(arm: str) -> None:
    """Through the model's J̄: Γ_θ = 0 is nominal's Λ_x ẍ_r + μ_x ẋ_r + p_x with the same posture task, to
    round-off; Γ_θ = 10 on links 30 % heavier ends at under a tenth of nominal's error."""
    sc = apply_overrides(Scenario.load(arm), {**HEAVY, "controller.kind": "parametric"})
    held = simulate(apply_overrides(sc, {"controller.gamma_theta": 0.0}).with_overrides(duration_s=0.5))
    np.testing.assert_allclose(held.log["x"], simulate(sc.with_overrides(duration_s=0.5), "nominal").log["x"],
                               rtol=0.0, atol=1e-12)
    long = sc.with_overrides(duration_s=4.0)
    adapted, nominal = simulate(long), simulate(long, "nominal")
    last = [r.metrics["rms_impedance_error_last_2s_m"] for r in (adapted, nominal)]
    assert last[0] < 0.1 * last[1], last
    # θ̂ adapts every parameter with one scalar gain: on the Panda its D̂ leaves the positive-definite set (the
    # issue's projection is not built), which the metrics count
    fraction = adapted.metrics["indefinite_fraction"]
    assert adapted.heldout is not None and 0.0 <= fraction <= 1.0
    assert adapted.metrics["heldout_states"] == round((1 - fraction) * len(adapted.heldout))


def test_the_parametric_pages_examples_run(tmp_path: Path) -> None:
    """docs/parametric.md: its Python prints an error [m] and six friction coefficients; its command runs."""
    import re
    import subprocess
    import sys

    text = (Path(__file__).resolve().parents[1] / "docs" / "parametric.md").read_text(encoding="utf-8")
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    numbers = re.findall(r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?", out)
    assert len(numbers) == 7 and 0.0 < float(numbers[0]) < 0.01, out
    (command,) = re.findall(r"```console\n(.*?)```", text, re.S)
    assert main([*command.split()[1:], "--duration", "0.05", "--no-figures", "--no-viewer", "--quiet",
                 "--out", str(tmp_path / "run")]) == 0


@pytest.mark.parametrize("arm", ARMS)
def test_the_projection_keeps_a_physical_arm_and_mends_an_impossible_one(rng: np.random.Generator, arm: str) -> None:
    """A published arm's θ comes back as it was; one with negative masses and inertias comes back with every
    body's pseudo-inertia positive definite, and so a positive definite D."""
    robot = make_robot(Scenario.load(arm))
    theta = dynamic_parameters(robot.model)
    np.testing.assert_array_equal(project_physical(theta), theta)
    wrong = theta + rng.normal(0.0, 0.5, theta.size) * np.abs(theta).max()
    mended = project_physical(wrong)
    for i in range(0, theta.size, 10):
        assert np.linalg.eigvalsh(pin.PseudoInertia.FromDynamicParameters(mended[i:i + 10]).toMatrix()).min() > 0
    q = robot.config(rng.uniform(-1.5, 1.5, robot.n))
    d = joint_matrices(robot.model, robot.data, q, np.zeros(robot.n), mended)[0]
    assert np.linalg.eigvalsh(d).min() > 0


def test_with_the_projection_the_pandas_estimate_stays_a_physical_arm() -> None:
    """panda-wall, links 30 % heavier, Γ_θ = 10: without the projection every held-out state's D̂ is indefinite
    after 4 s; with it none is (at some cost in tracking: docs/parametric.md)."""
    sc = apply_overrides(Scenario.load("panda-wall"), {**HEAVY, "controller.kind": "parametric"}
                         ).with_overrides(duration_s=4.0)
    free, kept = (simulate(apply_overrides(sc, {"controller.theta_projection": on}).with_overrides(duration_s=4.0))
                  .metrics for on in (False, True))
    assert free["indefinite_fraction"] > 0.5 and kept["indefinite_fraction"] == 0.0
    assert kept["heldout_rel_err_Gx"] < 0.5


def test_base_parameters_with_the_projection_are_refused_naming_the_key(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    """The projection needs each body's 10 parameters, which base parameters do not hold: refused before the run."""
    path = tmp_path / "both.toml"
    path.write_text('extends = "paper"\n\n[controller]\nkind = "parametric"\ntheta_base = true\n'
                    "theta_projection = true\n", encoding="utf-8")
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and "controller.theta_base" in lines[0], lines
