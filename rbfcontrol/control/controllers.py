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

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .laws import Law, PeriodSample, PredictionGains
from .networks import RBFNetworks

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
        true_matrices: Pinocchio's (D_x, C_x, G_x) at (q, q̇) when the simulator computed them (always for a
            controller whose ``needs_true_matrices`` is True, otherwise None).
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


class Controller:
    """Base class: eq. (21) without model terms, i.e. the ``pd`` controller ``F_e + K r + k_s sgn(r)``. Eqs.
    (18)-(21) run in the kernels of :mod:`rbfcontrol.control.kernels` (``tracking``, ``model_force``,
    ``control_law``), as in the fused period and in batches; their NumPy references are in
    :mod:`rbfcontrol.control.reference`."""

    name = "pd"
    learns = False
    #: the closed loop hands this controller Pinocchio's (D_x, C_x, G_x) in ``Measurement.true_matrices``
    #: every period (a cost in the 1 kHz loop: only controllers that read them ask)
    needs_true_matrices = False
    #: whether the model it reads is the plant's own arm (exact, the oracle) or the controllers' model
    oracle = False

    def __init__(self, gains: Gains) -> None:
        from . import kernels  # the kernels load with the first controller, not with the package

        self.gains = gains
        self.last_r = np.zeros(3)
        self._tracking, self._model_force, self._control_law = kernels.tracking, kernels.model_force, \
            kernels.control_law

    def model_terms(self, meas: Measurement, ddx_r: FloatArray, dx_r: FloatArray, out: FloatArray) -> None:
        """The model terms of eq. (21) into ``out`` [N] (3,): none for ``pd``."""
        out[:] = 0.0

    def force(self, meas: Measurement, x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray) -> FloatArray:
        """F_x [N] (3,) by eq. (21)."""
        g = self.gains
        e, r, dx_r, ddx_r, model, f_x = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
        self._tracking(x_d, dx_d, ddx_d, meas.x_m, meas.dx_m_s, g.lambda_1_s, e, r, dx_r, ddx_r)
        self.last_r = r  # r [m/s] of eq. (20) this period (an adaptive law of a subclass reads it)
        self.model_terms(meas, ddx_r, dx_r, model)
        self._control_law(model, meas.f_e_n, r, g.k_n_s_m, g.k_s_n, g.boundary_layer_m_s, f_x)
        return f_x

    def advance(self, dt_s: float) -> None:
        """Integrate internal states (adaptive weights) over one control period."""

    def learned_matrices(self) -> Matrices | None:
        """The learned (D̂_x, Ĉ_x, Ĝ_x) of the last :meth:`force` call, or None."""
        return None


class PDController(Controller):
    """``F_x = F_e + K r + k_s sgn(r)``: eq. (21) with no model terms."""


class ExactController(Controller):
    """Eq. (21) with Pinocchio's true D_x, C_x, G_x: the oracle, which reads the plant's own arm, with every
    ``[plant]`` change and a payload (the simulator supplies them)."""

    name = "exact"
    needs_true_matrices = True
    oracle = True

    def model_terms(self, meas: Measurement, ddx_r: FloatArray, dx_r: FloatArray, out: FloatArray) -> None:
        if meas.true_matrices is None:
            raise RuntimeError("the exact controller needs the true workspace matrices in the measurement "
                               "(needs_true_matrices = True)")
        self._model_force(*meas.true_matrices, ddx_r, dx_r, out)


class NominalController(ExactController):
    """Exact's law on the controllers' model, the arm as the scenario names it, without the plant's ``[plant]``
    changes or a payload: the model-based baseline an adaptive controller must beat."""

    name = "nominal"
    oracle = False


@dataclass(frozen=True)
class AdaptationGains:
    """Gains of the adaptive law (23), scalar per node (docs/paper.md: the paper's 3×3 Γ_k, M_k, N_k act as
    scalars), plus robust modifications beyond the paper.

    Attributes:
        gamma: Γ of the D̂_x weights (paper: 0.4) [kg s²/m²]: D̂_x weights are [kg], activations
            dimensionless, so Γ ẍ_r r must be [kg/s].
        m: M of the Ĉ_x weights (paper: 0.8) [kg/m²] (weights [kg/s], M ẋ_r r in [kg/s²]).
        n: N of the Ĝ_x weights (paper: 0.6) [N/m] (weights [N], N r in [N/s]).
        sigma_1_s: σ-modification leakage [1/s]: ``Ŵ̇ = law - σ Ŵ``; 0 is the paper's law.
        projection: bound on the Frobenius norm of each network's weights (D̂, Ĉ, Ĝ separately); after
            each update a network outside the ball is scaled back onto it. 0 = off.
        dead_zone_m_s: [m/s] no adaptation while ‖r‖ is below it (noise does not drive the weights). 0 = off.
        gamma_theta: Γ_θ of the ``parametric`` controller's law (:mod:`rbfcontrol.control.parametric`), one
            scalar on every inertial parameter; 0 holds θ̂.
        theta_initial: that controller's θ̂(0): ``model`` (the controllers' model's parameters) or ``zero``.
        theta_friction: that controller's friction columns (viscous and Coulomb, per joint) on or off.
        theta_friction_velocity_rad_s: [rad/s] v of their Coulomb column tanh(q̇ / v).
        theta_projection: that controller's θ̂ kept physically consistent after each update.
        theta_base: that controller's θ̂ holds the base parameters, not 10 per body.
        theta_file: the model file (a parametric run's model.npz) of ``theta_initial = "file"``, or None.
    """

    gamma: float = 0.4
    m: float = 0.8
    n: float = 0.6
    sigma_1_s: float = 0.0
    projection: float = 0.0
    dead_zone_m_s: float = 0.0
    gamma_theta: float = 10.0
    theta_initial: str = "model"
    theta_friction: bool = False
    theta_friction_velocity_rad_s: float = 0.01
    theta_projection: bool = False
    theta_base: bool = False
    theta_file: str | None = None


class RBFAdaptiveController(Controller):
    """The paper's controller: eq. (21) with RBF networks adapted by eq. (23):

    ``Q̂̇_kj = Γ ξ(q) ẍ_r,j r_k``,  ``Â̇_kj = M ξ(z) ẋ_r,j r_k``,  ``B̂̇_k = N η(q) r_k``

    (the C_x law uses ẋ_r, a velocity; with the Ĉ_x form linear in q̇ the activation ξ(z) is q̇_i ξ_l(q)).
    The rates are sampled with the control law and held over the period, so the weights advance by
    ``dt × rate`` (the discrete-time law a real controller at 1 kHz would run). Beyond the paper, as options
    (:class:`AdaptationGains`): σ-modification adds ``- σ Ŵ`` to each rate; a dead zone stops adaptation while
    ‖r‖ < r₀; projection keeps each network's weights in a ball; and a law with a prediction-error term of
    its own (``law``, :mod:`rbfcontrol.control.laws`) learns from each period's measurements before the
    control law is computed. The arithmetic of eqs. (18)-(23) runs in
    :func:`rbfcontrol.control.kernels.rbf_control_step`.
    """

    name = "rbf"
    learns = True

    def __init__(self, gains: Gains, adaptation: AdaptationGains, networks: RBFNetworks, law: Law | None = None
                 ) -> None:
        super().__init__(gains)
        from .kernels import adapt_weights, adapts, rbf_control_step

        self._step, self._adapts, self._adapt_weights = rbf_control_step, adapts, adapt_weights
        self.adaptation = adaptation
        self.networks = networks
        self.law = law if law is not None else Law(networks, PredictionGains())
        lq = networks.d.layer.size
        self._rates = np.zeros_like(networks.flat)
        self._rate_views = networks.split(self._rates)
        # each network's weights and rates as flat views (the weight step runs per network: its projection)
        self._weight_views = [w.reshape(-1) for w in networks.split(networks.flat)]
        self._flat_rate_views = [r.reshape(-1) for r in self._rate_views]
        self._phi_q, self._phi_z = np.empty(lq), np.empty(networks.c_size)
        self._z = np.empty(2 * networks.n)
        self._phi_cq = np.empty(networks.c.layer.size)
        self._c_form = 0 if networks.c_form == "z" else 1
        self._f_x = np.empty(3)
        self._r = np.empty(3)
        self._learned = (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
        self._fresh = False
        self._last: tuple[Measurement, FloatArray] | None = None  # the previous period's measurement and F_x

    def force(self, meas: Measurement, x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray) -> FloatArray:
        g, a, net = self.gains, self.adaptation, self.networks
        if self._last is not None and self.law.due():  # the period that just ended, if the law learns from it
            last, f_x = self._last
            dt = meas.t_s - last.t_s
            self.law.observe(PeriodSample.between(last.q_rad, last.dq_rad_s, last.dx_m_s, last.f_e_n, meas.q_rad,
                                                  meas.dq_rad_s, meas.dx_m_s, meas.f_e_n, f_x, dt), dt)
        rd, rc, rg = self._rate_views
        self._step(meas.q_rad, meas.dq_rad_s, meas.x_m, meas.dx_m_s, x_d, dx_d, ddx_d, meas.f_e_n,
                         g.lambda_1_s, g.k_n_s_m, g.k_s_n, g.boundary_layer_m_s,
                         net.d.layer.centres, net.d.layer.neg_half_inv_b2, net.c.layer.centres,
                         net.c.layer.neg_half_inv_b2, net.d.weights, net.c.weights, net.g.weights,
                         a.gamma, a.m, a.n, self._phi_q, self._phi_z, self._z, self._f_x, self._r,
                         self._learned[0], self._learned[1], self._learned[2], rd, rc, rg, self._c_form,
                         self._phi_cq)
        self._fresh = True
        f_x = self._f_x.copy()
        if self.law.name != "tracking":
            self._last = (Measurement(meas.t_s, meas.q_rad.copy(), meas.dq_rad_s.copy(), meas.x_m.copy(),
                                      meas.dx_m_s.copy(), meas.f_e_n.copy()), f_x)
        return f_x

    def advance(self, dt_s: float) -> None:
        if not self._fresh:
            return
        self._fresh = False
        a = self.adaptation
        if not self._adapts(self._r, a.dead_zone_m_s):
            return
        for weights, rates in zip(self._weight_views, self._flat_rate_views, strict=True):  # eq. (23) per network
            self._adapt_weights(weights, rates, a.sigma_1_s, a.projection, dt_s)

    def learned_matrices(self) -> Matrices | None:
        return self._learned

    def weight_norm(self) -> float:
        """Frobenius norm of all weights together (for drift monitoring)."""
        flat = self.networks.flat
        return math.sqrt(flat.dot(flat))  # (the 1 kHz loop logs it: math.sqrt and .dot cost half of np's)
