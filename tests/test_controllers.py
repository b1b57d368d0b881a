"""The controllers against a plain NumPy transcription of the paper's eqs. (18)-(21) and (23).

The transcription below is written from the paper, not from the package: one line per equation, no
shared code with :mod:`rbfcontrol.control.controllers` or the compiled kernel. Weights, states and gains are
random (seeded); the package's force and its weights after one adaptation step must equal it to
round-off.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from rbfcontrol.control.controllers import (
    AdaptationGains,
    ExactController,
    Gains,
    Measurement,
    PDController,
    RBFAdaptiveController,
)
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.control.rbf import GaussianLayer

TOL = 1e-12  # [-] relative and absolute [N, weights]: the same arithmetic in another order
N_TRIALS = 20  # random states per test
NODES_Q, NODES_Z = 5, 7  # nodes of the q layer (D̂_x, Ĝ_x) and of the z = [q; q̇] layer (Ĉ_x)
DT_S = 0.001  # [s] control period


@dataclass
class ByHand:
    """The paper's quantities for one state, computed by the transcription."""

    f_x: np.ndarray
    d_hat: np.ndarray
    c_hat: np.ndarray
    g_hat: np.ndarray
    rate_q: np.ndarray  # Q̂̇ (3, 3, l_q)
    rate_a: np.ndarray  # Â̇ (3, 3, l_z)
    rate_b: np.ndarray  # B̂̇ (3, l_q)


def gaussian(u: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """ξ(u) with ξ_l = exp(-‖u - c_l‖² / (2 b_l²))."""
    return np.exp(-np.sum((u[None, :] - centres) ** 2, axis=1) / (2.0 * widths**2))


def eqs_18_to_23(meas: Measurement, x_d: np.ndarray, dx_d: np.ndarray, ddx_d: np.ndarray, gains: Gains,
                 adapt: AdaptationGains, layer_q: GaussianLayer, layer_z: GaussianLayer,
                 wq: np.ndarray, wa: np.ndarray, wb: np.ndarray) -> ByHand:
    """Eqs. (18)-(21) and the rates of eq. (23), transcribed from the paper."""
    lam, k, k_s, phi = gains.lambda_1_s, gains.k_n_s_m, gains.k_s_n, gains.boundary_layer_m_s
    e = x_d - meas.x_m  # (18)
    e_dot = dx_d - meas.dx_m_s
    dx_r = dx_d + lam * e  # (19)
    r = e_dot + lam * e  # (20)
    ddx_r = ddx_d + lam * e_dot
    xi_q = gaussian(meas.q_rad, layer_q.centres, layer_q.widths)
    xi_z = gaussian(np.concatenate((meas.q_rad, meas.dq_rad_s)), layer_z.centres, layer_z.widths)
    d_hat = np.einsum("kjl,l->kj", wq, xi_q)  # [{Q̂}ᵀ • {E(q)}]  (13)
    c_hat = np.einsum("kjl,l->kj", wa, xi_z)  # [{Â}ᵀ • {Z(z)}]  (14)
    g_hat = np.einsum("kl,l->k", wb, xi_q)  # [{B̂}ᵀ • {H(q)}]  (15)
    robust = k_s * (np.clip(r / phi, -1.0, 1.0) if phi > 0 else np.sign(r))
    f_x = d_hat @ ddx_r + c_hat @ dx_r + g_hat + meas.f_e_n + k * r + robust  # (21)
    rate_q = adapt.gamma * np.einsum("l,j,k->kjl", xi_q, ddx_r, r)  # (23): Γ ξ(q) ẍ_r,j r_k
    rate_a = adapt.m * np.einsum("l,j,k->kjl", xi_z, dx_r, r)  # (23): M ξ(z) ẋ_r,j r_k (velocity)
    rate_b = adapt.n * np.einsum("l,k->kl", xi_q, r)  # (23): N η(q) r_k
    return ByHand(f_x, d_hat, c_hat, g_hat, rate_q, rate_a, rate_b)


def _random_setup(rng: np.random.Generator) -> tuple[GaussianLayer, GaussianLayer, np.ndarray]:
    layer_q = GaussianLayer(rng.uniform(-1.5, 1.5, (NODES_Q, 3)), rng.uniform(0.5, 3.0, NODES_Q))
    layer_z = GaussianLayer(rng.uniform(-1.5, 1.5, (NODES_Z, 6)), rng.uniform(0.5, 3.0, NODES_Z))
    flat = rng.normal(scale=2.0, size=9 * NODES_Q + 9 * NODES_Z + 3 * NODES_Q)
    return layer_q, layer_z, flat


def _random_state(rng: np.random.Generator) -> tuple[Measurement, np.ndarray, np.ndarray, np.ndarray]:
    meas = Measurement(t_s=float(rng.uniform(0, 10)), q_rad=rng.uniform(-1.5, 1.5, 3),
                       dq_rad_s=rng.uniform(-1.5, 1.5, 3), x_m=rng.uniform(0.5, 1.5, 3),
                       dx_m_s=rng.normal(scale=0.5, size=3), f_e_n=rng.uniform(0.0, 150.0, 3))
    x_d = meas.x_m + rng.normal(scale=0.01, size=3)  # [m] a tracking error of ~1 cm
    return meas, x_d, rng.normal(scale=0.5, size=3), rng.normal(scale=3.0, size=3)


def _random_gains(rng: np.random.Generator, boundary_m_s: float, sigma_1_s: float
                  ) -> tuple[Gains, AdaptationGains]:
    gains = Gains(lambda_1_s=float(rng.uniform(1, 20)), k_n_s_m=float(rng.uniform(10, 300)),
                  k_s_n=float(rng.uniform(0.1, 5)), boundary_layer_m_s=boundary_m_s)
    adapt = AdaptationGains(gamma=float(rng.uniform(0.1, 100)), m=float(rng.uniform(0.1, 100)),
                            n=float(rng.uniform(0.1, 5000)), sigma_1_s=sigma_1_s)
    return gains, adapt


def _close(actual: np.ndarray, desired: np.ndarray) -> None:
    np.testing.assert_allclose(actual, desired, rtol=TOL, atol=TOL)


VARIANTS = {
    "paper sgn(r)": (0.0, 0.0),
    "boundary layer sat(r/φ)": (0.02, 0.0),  # φ [m/s] of the order of r: both saturated and linear parts
    "sigma-modification": (0.0, 0.5),  # σ [1/s]
    "boundary layer and sigma": (0.05, 2.0),
}


@pytest.mark.parametrize("variant", VARIANTS)
def test_rbf_force_and_one_adaptation_step_equal_eqs_18_to_23_by_hand(variant: str,
                                                                      rng: np.random.Generator) -> None:
    boundary, sigma = VARIANTS[variant]
    for _ in range(N_TRIALS):
        layer_q, layer_z, flat = _random_setup(rng)
        gains, adapt = _random_gains(rng, boundary, sigma)
        ctrl = RBFAdaptiveController(gains, adapt, RBFNetworks(layer_q, layer_z, flat))
        nets = ctrl.networks
        wq, wa, wb = nets.d.weights.copy(), nets.c.weights.copy(), nets.g.weights.copy()
        meas, x_d, dx_d, ddx_d = _random_state(rng)
        hand = eqs_18_to_23(meas, x_d, dx_d, ddx_d, gains, adapt, layer_q, layer_z, wq, wa, wb)

        _close(ctrl.force(meas, x_d, dx_d, ddx_d), hand.f_x)
        learned = ctrl.learned_matrices()
        assert learned is not None
        _close(learned[0], hand.d_hat)
        _close(learned[1], hand.c_hat)
        _close(learned[2], hand.g_hat)

        ctrl.advance(DT_S)
        leak = 1.0 - sigma * DT_S  # W(1 - σ dt) + dt · rate; σ = 0: W + dt · rate
        _close(nets.d.weights, leak * wq + DT_S * hand.rate_q)
        _close(nets.c.weights, leak * wa + DT_S * hand.rate_a)
        _close(nets.g.weights, leak * wb + DT_S * hand.rate_b)


def test_boundary_layer_variant_saturates_beyond_and_is_linear_within(rng: np.random.Generator) -> None:
    """sat(r/φ) = r/φ for |r| < φ and sgn(r) beyond: with zero weights F_x = F_e + K r + k_s sat(r/φ)."""
    layer_q, layer_z, flat = _random_setup(rng)
    phi = 0.1  # [m/s]
    gains = Gains(lambda_1_s=5.0, k_n_s_m=50.0, k_s_n=2.0, boundary_layer_m_s=phi)
    ctrl = RBFAdaptiveController(gains, AdaptationGains(), RBFNetworks(layer_q, layer_z, np.zeros_like(flat)))
    meas, _, _, _ = _random_state(rng)
    r = np.array([0.5 * phi, -3.0 * phi, 0.0])  # inside, beyond, zero
    x_d = meas.x_m.copy()  # e = 0, so r = ẋ_d - ẋ
    f_x = ctrl.force(meas, x_d, meas.dx_m_s + r, np.zeros(3))
    _close(f_x, meas.f_e_n + 50.0 * r + 2.0 * np.array([0.5, -1.0, 0.0]))


def test_advance_without_a_new_force_leaves_the_weights_alone(rng: np.random.Generator) -> None:
    layer_q, layer_z, flat = _random_setup(rng)
    gains, adapt = _random_gains(rng, 0.0, 0.0)
    ctrl = RBFAdaptiveController(gains, adapt, RBFNetworks(layer_q, layer_z, flat))
    ctrl.advance(DT_S)  # no rates sampled yet
    np.testing.assert_array_equal(ctrl.networks.flat, flat)
    meas, x_d, dx_d, ddx_d = _random_state(rng)
    ctrl.force(meas, x_d, dx_d, ddx_d)
    ctrl.advance(DT_S)
    once = ctrl.networks.flat.copy()
    ctrl.advance(DT_S)  # the rates of one sample are used once
    np.testing.assert_array_equal(ctrl.networks.flat, once)


def test_weights_stay_put_when_the_tracking_is_perfect(rng: np.random.Generator) -> None:
    """r = 0 (x = x_d, ẋ = ẋ_d) makes every rate of eq. (23) zero and the robust term sgn(0) = 0."""
    layer_q, layer_z, flat = _random_setup(rng)
    gains, adapt = _random_gains(rng, 0.0, 0.0)
    ctrl = RBFAdaptiveController(gains, adapt, RBFNetworks(layer_q, layer_z, flat))
    meas, _, _, ddx_d = _random_state(rng)
    hand = eqs_18_to_23(meas, meas.x_m, meas.dx_m_s, ddx_d, gains, adapt, layer_q, layer_z,
                        ctrl.networks.d.weights, ctrl.networks.c.weights, ctrl.networks.g.weights)
    _close(ctrl.force(meas, meas.x_m.copy(), meas.dx_m_s.copy(), ddx_d), hand.f_x)
    ctrl.advance(DT_S)
    np.testing.assert_array_equal(ctrl.networks.flat, flat)


# --- the model-free and the exact-model controllers ------------------------------------------------
def _random_matrices(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = rng.normal(size=(3, 3))
    return a @ a.T + 3.0 * np.eye(3), rng.normal(size=(3, 3)), rng.normal(scale=20.0, size=3)


@pytest.mark.parametrize("boundary", [0.0, 0.05], ids=["sgn", "sat"])
def test_pd_and_exact_controllers_are_eq21_with_no_and_with_the_true_model(boundary: float,
                                                                         rng: np.random.Generator) -> None:
    for _ in range(N_TRIALS):
        gains, _ = _random_gains(rng, boundary, 0.0)
        meas, x_d, dx_d, ddx_d = _random_state(rng)
        meas.true_matrices = _random_matrices(rng)
        d_x, c_x, g_x = meas.true_matrices
        zero_w = (np.zeros((3, 3, 1)), np.zeros((3, 3, 1)), np.zeros((3, 1)))
        one = GaussianLayer(np.zeros((1, 3)), np.ones(1))
        hand = eqs_18_to_23(meas, x_d, dx_d, ddx_d, gains, AdaptationGains(), one,
                            GaussianLayer(np.zeros((1, 6)), np.ones(1)), *zero_w)  # no model terms
        lam = gains.lambda_1_s
        ddx_r = ddx_d + lam * (dx_d - meas.dx_m_s)
        dx_r = dx_d + lam * (x_d - meas.x_m)
        _close(PDController(gains).force(meas, x_d, dx_d, ddx_d), hand.f_x)
        _close(ExactController(gains).force(meas, x_d, dx_d, ddx_d),
               hand.f_x + d_x @ ddx_r + c_x @ dx_r + g_x)
        assert PDController(gains).learned_matrices() is None
