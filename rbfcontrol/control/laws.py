"""Adaptive laws beyond eq. (23): each is the paper's tracking law plus a term of its own that learns from
the prediction error of the workspace model, so that the networks converge to the true D_x, C_x, G_x
instead of only to a force along the path (``controller.law``).

The prediction error of period [t_k, t_k+1] is, from eq. (22) (``D_x ẍ + C_x ẋ + G_x = F_x − F_e``),

``ε = D̂_x ẍ + Ĉ_x ẋ + Ĝ_x − (F_x − F_e) = W Ψ − y``   (W: the weights as 3 rows, Ψ the regressor),

evaluated with measured quantities only, never the plant's ẍ: the finite difference
``ẍ ≈ (ẋ_k+1 − ẋ_k)/dt``, which is the mean acceleration over the period, paired with the mid-period state
(q, q̇, ẋ averaged over t_k and t_k+1), the force held over the period F_x,k and the mean measured F_e of
its two ends (a pairing with the state at t_k, one half period off, tripled the error in a prototype).

- ``tracking``: eq. (23) alone (:class:`rbfcontrol.control.controllers.RBFAdaptiveController`).
- ``composite``: plus the normalised gradient of ½‖ε‖², ``Ẇ = −γ_p ε Ψᵀ / (1 + ΨᵀΨ)`` (γ_p [1/s], the
  regressor's entries in SI units: m/s², m/s, 1).
- ``rls``: plus recursive least squares on ε, every ``every`` periods: with the covariance P (p×p, shared
  by the three rows, whose regressor is the same),
  ``g = P Ψ / (λ + Ψᵀ P Ψ)``, ``W ← W − ρ ε gᵀ``, ``P ← (P − g Ψᵀ P)/λ``, with the forgetting factor λ ∈ (0, 1]
  (1: none), ρ ∈ [0, 1] the share of the correction applied (``rls_gain``), and P bounded: when its mean
  diagonal exceeds ``max_covariance`` it is scaled back to it (no wind-up when the data stop exciting).

With their own gains at zero (γ_p = 0, ρ = 0) both are eq. (23) exactly. Beyond the paper: its eq. (23)
only needs D̂_x ẍ_r + Ĉ_x ẋ_r + Ĝ_x to be right along the path it sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from .networks import RBFNetworks

FloatArray = npt.NDArray[np.float64]
LAWS = ("tracking", "composite", "rls")


@dataclass(frozen=True)
class PredictionGains:
    """The gains of the laws' own terms (module docstring).

    Attributes:
        composite_1_s: γ_p [1/s] of ``composite``.
        rls_gain: ρ [-] of ``rls``, in [0, 1].
        forgetting: λ [-] of ``rls``, in (0, 1], per update.
        every: periods [-] between two ``rls`` updates (memory updates may run slower than the loop).
        initial_covariance: P(0) = p₀ I [-] of ``rls``.
        max_covariance: bound [-] on the mean diagonal of P.
    """

    composite_1_s: float = 0.0
    rls_gain: float = 0.0
    forgetting: float = 1.0
    every: int = 10
    initial_covariance: float = 10.0
    max_covariance: float = 1.0e4

    def __post_init__(self) -> None:
        checks = {"composite": self.composite_1_s >= 0, "rls_gain": 0 <= self.rls_gain <= 1,
                  "forgetting": 0 < self.forgetting <= 1, "rls_every": self.every >= 1,
                  "initial_covariance": self.initial_covariance > 0,
                  "max_covariance": self.max_covariance >= self.initial_covariance}
        for key, ok in checks.items():
            if not ok:
                raise InputError(f"out of range in {self!r}", key=f"controller.{key}")


@dataclass(frozen=True)
class PeriodSample:
    """What one control period shows the law: mid-period q [rad], q̇ [rad/s], ẋ [m/s], the mean
    acceleration ẍ [m/s²] and the force the arm's model must explain, y = F_x − F_e [N]."""

    q_rad: FloatArray
    dq_rad_s: FloatArray
    dx_m_s: FloatArray
    ddx_m_s2: FloatArray
    force_n: FloatArray

    @classmethod
    def between(cls, q0: FloatArray, dq0: FloatArray, dx0: FloatArray, fe0: FloatArray, q1: FloatArray,
                dq1: FloatArray, dx1: FloatArray, fe1: FloatArray, f_x: FloatArray, dt_s: float) -> PeriodSample:
        """The sample of the period from the measurements at its two ends and the held F_x (compiled:
        law_kernels.period_sample, which the compiled step calls too)."""
        from .law_kernels import period_sample

        n = q0.shape[0]
        sample = cls(np.empty(n), np.empty(n), np.empty(3), np.empty(3), np.empty(3))
        period_sample(q0, dq0, dx0, fe0, q1, dq1, dx1, fe1, f_x, dt_s, sample.q_rad, sample.dq_rad_s, sample.dx_m_s,
                      sample.ddx_m_s2, sample.force_n)
        return sample


class Law:
    """A law's own term, on top of eq. (23): ``observe`` updates the networks' weights from one period."""

    name = "tracking"

    def __init__(self, networks: RBFNetworks, gains: PredictionGains) -> None:
        self.networks, self.gains = networks, gains

    def due(self) -> bool:
        """Count the period that just ended, and say whether the law learns from it: the controller builds
        the period's sample and calls :meth:`observe` only then (eq. 23 alone: never)."""
        return False

    def observe(self, sample: PeriodSample, dt_s: float) -> None:
        """Learn from one period (nothing: eq. 23 alone)."""


class _PredictionLaw(Law):
    """A law with a term on the prediction error ε of each period (its compiled kernels and buffers)."""

    def __init__(self, networks: RBFNetworks, gains: PredictionGains) -> None:
        from .law_kernels import composite_update, prediction_error, rls_update  # loaded with the first such law

        super().__init__(networks, gains)
        self._prediction_error, self._composite_update = prediction_error, composite_update
        self._rls_update = rls_update
        self._c_form = 0 if networks.c_form == "z" else 1
        self._phi_q, self._phi_c = np.empty(networks.d.layer.size), np.empty(networks.c_size)
        self._psi, self._err = np.empty(networks.flat.size // 3), np.empty(3)
        self._scratch = np.empty(max(2 * networks.n, networks.c.layer.size))

    def _error(self, sample: PeriodSample) -> tuple[FloatArray, FloatArray]:
        """(regressor Ψ (p,), prediction error ε (3,) [N]) of a period (compiled: law_kernels.prediction_error; the
        arrays are the law's own buffers, overwritten by the next call)."""
        net = self.networks
        self._prediction_error(sample.q_rad, sample.dq_rad_s, sample.dx_m_s, sample.ddx_m_s2, sample.force_n,
                               net.d.layer.centres, net.d.layer.neg_half_inv_b2, net.c.layer.centres,
                               net.c.layer.neg_half_inv_b2, self._c_form, net.d.weights, net.c.weights,
                               net.g.weights, self._phi_q, self._phi_c, self._psi, self._err, self._scratch)
        return self._psi, self._err


class CompositeLaw(_PredictionLaw):
    """``composite``: eq. (23) plus ``Ẇ = −γ_p ε Ψᵀ / (1 + ΨᵀΨ)`` (module docstring)."""

    name = "composite"

    def due(self) -> bool:
        return self.gains.composite_1_s != 0

    def observe(self, sample: PeriodSample, dt_s: float) -> None:
        if self.gains.composite_1_s == 0:
            return
        psi, err = self._error(sample)
        net = self.networks
        self._composite_update(net.d.weights, net.c.weights, net.g.weights, psi, err, dt_s * self.gains.composite_1_s)


class RLSLaw(_PredictionLaw):
    """``rls``: eq. (23) plus recursive least squares with forgetting and a bounded covariance (module
    docstring), one update every ``every`` periods."""

    name = "rls"

    def __init__(self, networks: RBFNetworks, gains: PredictionGains) -> None:
        super().__init__(networks, gains)
        self.size = networks.rows().shape[1]
        #: P (p×p), which the compiled step updates in place too
        self.covariance = gains.initial_covariance * np.eye(self.size)
        self._count = 0
        self._p_psi, self._gain = np.empty(self.size), np.empty(self.size)

    def due(self) -> bool:
        self._count += 1
        return self.gains.rls_gain != 0 and self._count % self.gains.every == 0

    def observe(self, sample: PeriodSample, dt_s: float) -> None:
        """One least-squares update from the period's sample (the controller calls it every ``every``
        periods, when :meth:`due` says so)."""
        psi, err = self._error(sample)
        g, net = self.gains, self.networks
        self._rls_update(net.d.weights, net.c.weights, net.g.weights, self.covariance, psi, err, g.rls_gain,
                         g.forgetting, g.max_covariance, self._p_psi, self._gain)


def make_law(name: str, networks: RBFNetworks, gains: PredictionGains) -> Law:
    """The law ``name`` (one of :data:`LAWS`) on ``networks``."""
    laws = {"tracking": Law, "composite": CompositeLaw, "rls": RLSLaw}
    if name not in laws:
        raise InputError(f"must be one of {', '.join(LAWS)}, got {name!r}", key="controller.law")
    return laws[name](networks, gains)
