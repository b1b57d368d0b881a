"""Workspace force controllers (eqs. 18-23): RBF adaptive, PD, exact model.

All share the tracking errors of Sect. 3.3 against the impedance trajectory x_d:

- ``e = x_d - x`` (18), ``ẋ_r = ẋ_d + Λ e`` (19), ``r = ẋ_r - ẋ = ė + Λ e`` (20), ``ẍ_r = ẍ_d + Λ ė``;

and the control law (21):

``F_x = D̂_x ẍ_r + Ĉ_x ẋ_r + Ĝ_x + F_e + K r + k_s sgn(r)``

where the model terms are the RBF networks (``rbf``), the true Pinocchio matrices (``exact``: the
upper bound any learning is measured against) or nothing (``pd``). The joint torque is ``τ = Jᵀ F_x``
(4). ``sgn`` may be replaced by the saturation ``sat(r/φ)`` of a boundary layer φ [m/s] (an option
beyond the paper, against chattering).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from .rbf import GaussianLayer, GLApproximator

FloatArray = npt.NDArray[np.float64]
Matrices = tuple[FloatArray, FloatArray, FloatArray]


@dataclass
class Measurement:
    """What the controller sees at a sampling instant.

    Attributes:
        t_s: time [s].
        q_rad, dq_rad_s: joint angles [rad] and rates [rad/s] (n,).
        x_m, dx_m_s: end-effector position [m] and velocity [m/s] (3,).
        f_e_n: measured contact force F_e [N] (3,), robot on environment.
        true_matrices: Pinocchio's (D_x, C_x, G_x) at (q, q̇) when the simulator computed them.
    """

    t_s: float
    q_rad: FloatArray
    dq_rad_s: FloatArray
    x_m: FloatArray
    dx_m_s: FloatArray
    f_e_n: FloatArray
    true_matrices: Matrices | None = None


@dataclass(frozen=True)
class Gains:
    """Gains of eqs. (19)-(21).

    Attributes:
        lambda_1_s: Λ [1/s] (scalar × identity).
        k_n_s_m: K [N s/m] (scalar × identity).
        k_s_n: robust gain k_s [N]; the paper requires k_s > ‖E‖, the network's modelling error.
        boundary_layer_m_s: φ [m/s]; 0 gives the paper's sgn(r), > 0 the saturation sat(r/φ).
    """

    lambda_1_s: float = 10.0
    k_n_s_m: float = 200.0
    k_s_n: float = 1.0
    boundary_layer_m_s: float = 0.0


@dataclass
class _Errors:
    e: FloatArray
    r: FloatArray
    dx_r: FloatArray
    ddx_r: FloatArray


def tracking_errors(meas: Measurement, x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray,
                    lambda_1_s: float) -> _Errors:
    """Eqs. (18)-(20) and ẍ_r."""
    e = x_d - meas.x_m
    de = dx_d - meas.dx_m_s
    dx_r = dx_d + lambda_1_s * e
    return _Errors(e=e, r=de + lambda_1_s * e, dx_r=dx_r, ddx_r=ddx_d + lambda_1_s * de)


def robust_term(r: FloatArray, gains: Gains) -> FloatArray:
    """``k_s sgn(r)`` (eq. 21) or ``k_s sat(r/φ)`` with a boundary layer φ > 0."""
    if gains.boundary_layer_m_s > 0:
        return gains.k_s_n * np.clip(r / gains.boundary_layer_m_s, -1.0, 1.0)
    return gains.k_s_n * np.sign(r)


class Controller:
    """Base class: eq. (21) without model terms, i.e. the ``pd`` controller ``F_e + K r + k_s sgn(r)``."""

    name = "pd"
    learns = False

    def __init__(self, gains: Gains) -> None:
        self.gains = gains

    def model_terms(self, meas: Measurement, err: _Errors) -> FloatArray:
        return np.zeros(3)

    def force(self, meas: Measurement, x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray) -> FloatArray:
        """F_x [N] (3,) by eq. (21)."""
        err = tracking_errors(meas, x_d, dx_d, ddx_d, self.gains.lambda_1_s)
        return self.model_terms(meas, err) + meas.f_e_n + self.gains.k_n_s_m * err.r + robust_term(err.r, self.gains)

    def advance(self, dt_s: float) -> None:
        """Integrate internal states (adaptive weights) over one control period."""

    def learned_matrices(self) -> Matrices | None:
        """The learned (D̂_x, Ĉ_x, Ĝ_x) of the last :meth:`force` call, or None."""
        return None


class PDController(Controller):
    """``F_x = F_e + K r + k_s sgn(r)``: eq. (21) with no model terms."""


class ExactController(Controller):
    """Eq. (21) with Pinocchio's true D_x, C_x, G_x (the simulator supplies them)."""

    name = "exact"

    def model_terms(self, meas: Measurement, err: _Errors) -> FloatArray:
        if meas.true_matrices is None:
            raise RuntimeError("the exact controller needs the true workspace matrices in the measurement")
        dx, cx, gx = meas.true_matrices
        return dx @ err.ddx_r + cx @ err.dx_r + gx


@dataclass(frozen=True)
class AdaptationGains:
    """Gains of the adaptive law (23), scalar per node (NOTES.md: the paper's 3×3 Γ_k, M_k, N_k act as
    scalars), plus robust modifications beyond the paper.

    Attributes:
        gamma: Γ of the D̂_x weights [m² / (N s³)... dimension depends on φ] (paper: 0.4).
        m: M of the Ĉ_x weights (paper: 0.8).
        n: N of the Ĝ_x weights (paper: 0.6).
        sigma_1_s: σ-modification leakage [1/s]: ``Ŵ̇ = law - σ Ŵ``; 0 is the paper's law.
    """

    gamma: float = 0.4
    m: float = 0.8
    n: float = 0.6
    sigma_1_s: float = 0.0


@dataclass
class RBFNetworks:
    """The three GL approximators: D̂_x and Ĝ_x on q (layer ``layer_q``), Ĉ_x on z = [q; q̇] (``layer_z``)."""

    d: GLApproximator
    c: GLApproximator
    g: GLApproximator

    @classmethod
    def zeros(cls, layer_q: GaussianLayer, layer_z: GaussianLayer) -> RBFNetworks:
        return cls(d=GLApproximator(layer_q, (3, 3)), c=GLApproximator(layer_z, (3, 3)),
                   g=GLApproximator(layer_q, (3,)))


@dataclass
class RBFAdaptiveController(Controller):
    """The paper's controller: eq. (21) with RBF networks adapted by eq. (23):

    ``Q̂̇_kj = Γ ξ(q) ẍ_r,j r_k``,  ``Â̇_kj = M ξ(z) ẋ_r,j r_k``,  ``B̂̇_k = N η(q) r_k``

    (NOTES.md: the C_x law uses ẋ_r, a velocity). The rates are sampled with the control law and held
    over the period, so the weights advance by ``dt × rate`` (the discrete-time law a real controller
    at 1 kHz would run).
    """

    gains: Gains
    adaptation: AdaptationGains
    networks: RBFNetworks
    name: str = "rbf"
    learns: bool = True
    _rates: tuple[FloatArray, FloatArray, FloatArray] | None = field(default=None, repr=False)
    _learned: Matrices | None = field(default=None, repr=False)

    def model_terms(self, meas: Measurement, err: _Errors) -> FloatArray:
        net = self.networks
        phi_q = net.d.layer(meas.q_rad)
        phi_z = net.c.layer(np.concatenate((meas.q_rad, meas.dq_rad_s)))
        phi_g = phi_q if net.g.layer is net.d.layer else net.g.layer(meas.q_rad)
        d_hat, c_hat, g_hat = net.d.value(phi_q), net.c.value(phi_z), net.g.value(phi_g)
        self._learned = (d_hat, c_hat, g_hat)
        a = self.adaptation
        r_ddx = np.outer(err.r, err.ddx_r)
        r_dx = np.outer(err.r, err.dx_r)
        self._rates = (a.gamma * r_ddx[:, :, None] * phi_q, a.m * r_dx[:, :, None] * phi_z,
                       a.n * err.r[:, None] * phi_g)
        return d_hat @ err.ddx_r + c_hat @ err.dx_r + g_hat

    def advance(self, dt_s: float) -> None:
        if self._rates is None:
            return
        sigma = self.adaptation.sigma_1_s
        for net, rate in zip((self.networks.d, self.networks.c, self.networks.g), self._rates, strict=True):
            if sigma > 0:
                net.weights *= 1.0 - sigma * dt_s
            net.weights += dt_s * rate

    def learned_matrices(self) -> Matrices | None:
        return self._learned

    def weight_norm(self) -> float:
        """Frobenius norm of all weights together (for drift monitoring)."""
        return float(np.sqrt(sum(np.sum(n.weights**2) for n in (self.networks.d, self.networks.c,
                                                                    self.networks.g))))
