"""The reference implementation of the period's equations, in NumPy: each is the second implementation of an
equation whose compiled one is a kernel (docs/architecture.md's table names both), written to be read against
the paper, not to be fast. ``tests/test_equations.py`` compares every kernel with its reference here on random
inputs. The references that live with their concept are named in the table too: the wall's force
(:meth:`rbfcontrol.control.environment.Wall.force`, eq. 25), the impedance model's acceleration
(:meth:`rbfcontrol.control.impedance.ImpedanceModel.acceleration`, eq. 16), the networks' matrices
(:meth:`rbfcontrol.control.networks.RBFNetworks.matrices`, eqs. 13-15) and the Gaussians
(:class:`rbfcontrol.control.rbf.GaussianLayer`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def task_velocity(jac: FloatArray, dq_rad_s: FloatArray) -> FloatArray:
    """ẋ = J q̇ [m/s] (3,) from the tip's J (its first 3 rows) and q̇ [rad/s] (n,)."""
    return np.asarray(jac)[:3] @ dq_rad_s  # eq. 2


def joint_torque(jac: FloatArray, f_x_n: FloatArray) -> FloatArray:
    """τ = Jᵀ F_x [N m] (n,) from the tip's J (its first 3 rows) and the task force [N] (3,)."""
    return np.asarray(jac)[:3].T @ f_x_n  # eq. 4


@dataclass
class Tracking:
    """The tracking errors: e [m], r [m/s], ẋ_r [m/s], ẍ_r [m/s²] (3,) each."""

    e: FloatArray
    r: FloatArray
    dx_r: FloatArray
    ddx_r: FloatArray


def tracking_errors(x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray, x: FloatArray, dx: FloatArray,
                    lambda_1_s: float) -> Tracking:
    """Eqs. (18)-(20) and ẍ_r: e = x_d − x, ẋ_r = ẋ_d + Λ e, r = ė + Λ e, ẍ_r = ẍ_d + Λ ė."""
    e = x_d - x  # eq. 18-20
    de = dx_d - dx
    return Tracking(e=e, r=de + lambda_1_s * e, dx_r=dx_d + lambda_1_s * e, ddx_r=ddx_d + lambda_1_s * de)


def model_force(d: FloatArray, c: FloatArray, g: FloatArray, ddx_r: FloatArray, dx_r: FloatArray) -> FloatArray:
    """The model terms of eq. (21), ``D ẍ_r + C ẋ_r + G`` [N] (3,)."""
    return d @ ddx_r + c @ dx_r + g  # eq. 21 model


def robust_term(r: FloatArray, k_s_n: float, boundary_layer_m_s: float) -> FloatArray:
    """``k_s sgn(r)`` of eq. (21), or ``k_s sat(r/φ)`` with a boundary layer φ > 0 [m/s]."""
    if boundary_layer_m_s > 0:
        return k_s_n * np.clip(r / boundary_layer_m_s, -1.0, 1.0)
    return k_s_n * np.sign(r)


def control_law(model: FloatArray, f_e_n: FloatArray, r: FloatArray, k_n_s_m: float, k_s_n: float,
                boundary_layer_m_s: float) -> FloatArray:
    """``F_x = model + F_e + K r + k_s sgn(r)`` [N] (3,)."""
    return model + f_e_n + k_n_s_m * r + robust_term(r, k_s_n, boundary_layer_m_s)  # eq. 21


def impedance_advance(phi: FloatArray, gam: FloatArray, eps: FloatArray, f_e_n: FloatArray) -> FloatArray:
    """``[ε, ε̇]_{k+1} = Φ [ε, ε̇]_k + Γ F_e`` (2, 3): eq. (16) exactly discretized over the period
    (:meth:`rbfcontrol.control.impedance.ImpedanceModel.discretize` gives Φ, Γ)."""
    return phi @ eps + np.outer(gam, f_e_n)  # eq. 16 advance


def rbf_rates(phi_q: FloatArray, phi_c: FloatArray, r: FloatArray, dx_r: FloatArray, ddx_r: FloatArray,
              gamma: float, m: float, n: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The weights' rates of eq. (23): ``Q̂̇_kj = Γ ξ(q) ẍ_r,j r_k`` (3, 3, l_q), ``Â̇_kj = M ξ(z) ẋ_r,j r_k``
    (3, 3, l_c) and ``B̂̇_k = N η(q) r_k`` (3, l_q), from the activations φ_q (l_q,) and of Ĉ_x (l_c,)."""
    rate_d = gamma * np.einsum("k,j,l->kjl", r, ddx_r, phi_q)  # eq. 23 rates
    rate_c = m * np.einsum("k,j,l->kjl", r, dx_r, phi_c)
    rate_g = n * np.outer(r, phi_q)
    return rate_d, rate_c, rate_g


def adapt_weights(weights: FloatArray, rates: FloatArray, r: FloatArray, sigma_1_s: float, projection: float,
                  dead_zone_m_s: float, dt_s: float) -> FloatArray:
    """One network's weights after a period dt [s]: unchanged while ‖r‖ is below the dead zone [m/s], else
    ``(1 − σ dt) W + dt Ẇ`` and back onto the ball of radius ``projection`` (0: off)."""
    if dead_zone_m_s > 0 and float(np.linalg.norm(r)) < dead_zone_m_s:
        return weights.copy()
    out = (1.0 - sigma_1_s * dt_s) * weights + dt_s * rates  # eq. 23 step
    norm = float(np.linalg.norm(out))
    return out * (projection / norm) if 0 < projection < norm else out
