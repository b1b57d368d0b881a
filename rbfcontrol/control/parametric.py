"""Slotine and Li's parametric adaptive controller in the paper's impedance loop: the classic alternative to the
RBF networks, the arm's inertial parameters θ adapted on the dynamics' linear regressor.

In eq. (21) the model terms D̂_x ẍ_r + Ĉ_x ẋ_r + Ĝ_x become J⁻ᵀ Y_SL(q, q̇, q̇_r, q̈_r) θ̂ (3 joints, J square),
with the joint reference of the task-space one

    q̇_r = J⁻¹ ẋ_r,  q̈_r = J⁻¹ (ẍ_r − J̇ q̇_r),

and Y_SL Slotine and Li's regressor (:func:`rbfcontrol.model.regressor.slotine_li_regressor`). At θ̂ = θ this
is exactly Jᵀ(D_x ẍ_r + C_x ẋ_r + G_x) (eqs. 6-8), so the controller is ``nominal`` on the model θ̂ describes; the
r, K, k_s and force terms of eq. (21) are unchanged. The adaptation (Slotine and Li 1987), with s = q̇ − q̇_r =
−J⁻¹ r:

    θ̂̇ = −Γ_θ Y_SLᵀ s = Γ_θ (J⁻ᵀ Y_SL)ᵀ r,

the form of eq. (23) with the regressor J⁻ᵀ Y_SL in place of the networks' activations. Γ_θ is one scalar,
[(unit of θ_i)² / J] for each parameter θ_i (a mass in kg and an inertia in kg m² adapt with the same number in
their own units, as the paper's scalar Γ, M, N do); the rate is held over the period like eq. (23)'s. θ̂ starts
from the controllers' model (the arm as published, a CAD model's θ), or from zero.

The networks' laws beyond eq. (23) (``law``: :mod:`rbfcontrol.control.laws`) apply to θ̂ too: ``composite``
and ``rls`` learn from each period's prediction error ε = Ψ θ̂ − (F_x − F_e), Ψ = J⁻ᵀ Y(q, q̇, q̈) at the
period's sample (:meth:`ParametricController._learn`).

With ``friction``, the regressor gains a viscous and a Coulomb column per joint, q̇_i and tanh(q̇_i / v) (v
[rad/s] the controller's own smoothing), and θ̂ their coefficients b_i [N m s/rad] and f_c,i [N m]: the model of
the joints' friction that the bodies' parameters cannot hold (sim/friction.py's coulomb_viscous, with the
measured q̇).

With ``base``, θ̂'s bodies' part is the base parameters θ_b = θ₁ + K θ₂ and the regressor Y_SL's columns are
their r columns Y₁ (:func:`rbfcontrol.model.regressor.base_parameters`, on the controllers' model): only the
combinations the dynamics can tell apart adapt, and rls's P is r × r, not 10 bodies × 10 bodies.

**The guards**: a θ̂ no physical arm has (a negative mass, an inertia that breaks the triangle inequalities) gives
an indefinite D̂, and the adaptation drifts there along the combinations the data cannot tell apart. The
controller never inverts D̂ (J⁻¹ on 3 joints, the model's J̄ on more), so by default that is only counted: the
held-out states where D̂ is not positive definite are left out of the held-out errors and their share is
``indefinite_fraction``. With ``projection``, after each update each body's θ̂ goes back to the nearest
physically consistent one, its pseudo-inertia's eigenvalues clipped
(:func:`rbfcontrol.model.regressor.project_physical`), and the friction coefficients to ≥ 0. It is off by default:
that projection is nearest in the pseudo-inertia's Frobenius norm, not in the adaptation's own metric (Γ_θ⁻¹),
so it breaks the law's Lyapunov argument, and measured so: on paper-mismatch it stopped the arm at t = 8.6 s
(0.20 mm without), on panda-real it ended at 0.13 mm against 0.048 mm without.

On a redundant arm (n > 3) J⁻¹ becomes J̄ = D⁻¹ Jᵀ Λ_x, Khatib's dynamically consistent inverse, of the
controllers' model (the projector of the posture task, which drives the null space, reads the same D): at θ̂ =
θ, J̄ᵀ Y_SL θ̂ with q̇_r = J̄ ẋ_r and q̈_r = J̄ (ẍ_r − J̇ q̇_r) is Λ_x ẍ_r + μ_x ẋ_r + p_x, nominal's model terms,
and the adaptation is θ̂̇ = Γ_θ (J̄ᵀ Y_SL)ᵀ r. θ̂'s own D̂ would need to be positive definite for a J̄ of its
own; the model's needs no guard.

This is the reference implementation (NumPy and Pinocchio's Python API). The simulator's compiled engine runs the
same law in its fused period (:mod:`rbfcontrol.sim.engine.parametric_period`, on
:mod:`rbfcontrol.control.parametric_kernels` and Y_SL from a C++ copy of the model) on ``theta``, ``rate`` and
``covariance`` in place, every option but ``projection`` (``Result.meta["engine"]`` says which path a run took).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..errors import InputError, SingularityError
from ..model.operational import operational_space_matrices
from ..model.regressor import (
    PER_BODY,
    BaseParameters,
    base_parameters,
    dynamic_parameters,
    joint_matrices,
    project_physical,
    slotine_li_regressor,
)
from ..model.robot import Robot
from .controllers import Controller, Gains, Matrices, Measurement
from .laws import LAWS, PeriodSample, PredictionGains
from .parameter_file import LearnedParameters

FloatArray = npt.NDArray[np.float64]
INITIAL = ("model", "zero", "file")


class ParametricController(Controller):
    """Eq. (21) with the model terms J⁻ᵀ Y_SL θ̂ and θ̂ adapted by Slotine and Li's law (module docstring).

    Args:
        gains: Λ, K, k_s, φ of eqs. (19)-(21).
        model: the controllers' model (its kinematics, and θ̂'s start for ``initial = "model"``); a copy is kept.
        gamma_theta: Γ_θ (module docstring), >= 0; 0 holds θ̂ (``nominal`` on θ̂).
        initial: ``model`` (θ̂(0) the model's θ), ``zero``, or ``file`` (``start``'s θ, and its friction
            coefficients where both have friction columns).
        friction: friction columns beside the bodies' (module docstring), their θ̂ from 0.
        friction_velocity_rad_s: v [rad/s] of their Coulomb column tanh(q̇ / v).
        law: ``tracking``, ``composite`` or ``rls`` (module docstring), with ``prediction``'s gains.
        projection: after each update, θ̂ back onto the physically consistent set (module docstring).
        base: θ̂'s bodies' part is the base parameters (module docstring), not the 10 per body.
        start: θ̂(0) for ``initial = "file"`` (:class:`~rbfcontrol.control.parameter_file.LearnedParameters`,
            of this arm: checked).
    """

    name = "parametric"
    learns = True

    def __init__(self, gains: Gains, model: Robot, gamma_theta: float, initial: str = "model", *,
                 friction: bool = False, friction_velocity_rad_s: float = 0.01, law: str = "tracking",
                 prediction: PredictionGains | None = None, projection: bool = False,
                 base: bool = False, start: LearnedParameters | None = None) -> None:
        super().__init__(gains)
        if law not in LAWS:
            raise InputError(f"must be one of {', '.join(LAWS)}, got {law!r}", key="controller.law")
        if not (np.isfinite(gamma_theta) and gamma_theta >= 0.0):
            raise InputError(f"must be a number >= 0, got {gamma_theta}", key="controller.gamma_theta")
        if initial not in INITIAL:
            raise InputError(f"must be one of {', '.join(INITIAL)}, got {initial!r}", key="controller.theta_initial")
        if friction and not (np.isfinite(friction_velocity_rad_s) and friction_velocity_rad_s > 0.0):
            raise InputError(f"must be a number > 0, got {friction_velocity_rad_s}",
                             key="controller.theta_friction_velocity")
        if base and projection:
            raise InputError("the projection acts on each body's 10 parameters, which base parameters do not "
                             "hold: set one of theta_base and theta_projection", key="controller.theta_base")
        if (initial == "file") != (start is not None):
            raise InputError("theta_initial = 'file' and a start (controller.theta_file) go together",
                             key="controller.theta_file")
        self.robot = model.copy()
        self.gamma_theta = float(gamma_theta)
        if start is not None:
            start.check_fits(self.robot, source="controller.theta_file")
            bodies = start.theta.ravel().copy()
        else:
            bodies = dynamic_parameters(self.robot.model) if initial == "model" else \
                np.zeros(PER_BODY * (self.robot.model.njoints - 1))
        #: with ``base``, the identifiable combinations θ̂ adapts (their columns of Y_SL), else None
        self.base: BaseParameters | None = base_parameters(self.robot) if base else None
        if self.base is not None:
            bodies = self.base.reduce(bodies)
        self.bodies = bodies.size  #: θ's first entries are the bodies' (10 each, or the base ones); friction's follow
        self.friction_velocity_rad_s = float(friction_velocity_rad_s) if friction else None
        #: θ̂: the bodies' parameters, then with friction columns b_i [N m s/rad] and f_c,i [N m] per joint, from 0
        coefficients = np.zeros(2 * model.n if friction else 0)
        if friction and start is not None and start.friction is not None:
            coefficients = start.friction.T.ravel().copy()
        self.theta = np.concatenate((bodies, coefficients))
        self.rate = np.zeros_like(self.theta)  #: θ̂̇ of the last period, held over it
        self._regressor_x = np.zeros((3, self.theta.size))
        self._fresh = False
        self._state: tuple[FloatArray, FloatArray] | None = None  # (q, q̇) of the last force call
        self.law, self.prediction = law, prediction if prediction is not None else PredictionGains()
        #: rls: P (p×p) over θ̂
        self.covariance = self.prediction.initial_covariance * np.eye(self.theta.size)
        self._last: tuple[Measurement, FloatArray] | None = None  # the previous period's measurement and F_x
        self._periods = 0
        self.projection = projection

    def _inverse(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(J̄ (n×3), J̇ (3×n)) at the state: J⁻¹ on 3 joints, else Khatib's dynamically consistent inverse on the
        controllers' model (the one the posture task's projector uses: module docstring)."""
        robot = self.robot
        jac_dot = robot.jacobian_dot(q_rad, dq_rad_s)
        if robot.n == 3:
            return np.asarray(np.linalg.inv(robot.jacobian(q_rad)), dtype=np.float64), jac_dot
        return robot.operational_space(q_rad, dq_rad_s).jbar, jac_dot

    def model_terms(self, meas: Measurement, ddx_r: FloatArray, dx_r: FloatArray, out: FloatArray) -> None:
        """J̄ᵀ Y_SL θ̂ [N] (3,) into ``out``, keeping J̄ᵀ Y_SL for the adaptation."""
        q = self.robot.config(meas.q_rad)
        jbar, jac_dot = self._inverse(meas.q_rad, meas.dq_rad_s)
        dq_r = jbar @ dx_r  # q̇_r = J̄ ẋ_r
        ddq_r = jbar @ (ddx_r - jac_dot @ dq_r)  # q̈_r = J̄ (ẍ_r − J̇ q̇_r)
        self._regressor_x[:] = jbar.T @ self._joint_regressor(q, meas.dq_rad_s, dq_r, ddq_r)
        out[:] = self._regressor_x @ self.theta
        self._state = (np.array(meas.q_rad, dtype=float), np.array(meas.dq_rad_s, dtype=float))

    def _joint_regressor(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray, ddq_r: FloatArray) -> FloatArray:
        """Y_SL (n × p) with the friction columns (b_i q̇_i + f_c,i tanh(q̇_i / v)) where they are on."""
        y = slotine_li_regressor(self.robot.model, self.robot.data, q, dq, dq_r, ddq_r)
        if self.base is not None:
            y = y[:, self.base.columns]
        if self.friction_velocity_rad_s is None:
            return y
        dq = np.asarray(dq, dtype=float)
        return np.hstack((y, np.diag(dq), np.diag(np.tanh(dq / self.friction_velocity_rad_s))))

    def force(self, meas: Measurement, x_d: FloatArray, dx_d: FloatArray, ddx_d: FloatArray) -> FloatArray:
        self._periods += 1
        if self._last is not None and self._due():  # the period that just ended, before eq. (21), as rbf's laws
            self._learn(*self._last, meas)
        f_x = super().force(meas, x_d, dx_d, ddx_d)
        self.rate[:] = self.gamma_theta * (self._regressor_x.T @ self.last_r)  # θ̂̇ = Γ_θ (J⁻ᵀ Y_SL)ᵀ r
        self._fresh = True
        if self.law != "tracking":
            self._last = (Measurement(meas.t_s, np.array(meas.q_rad, dtype=float), np.array(meas.dq_rad_s,
                          dtype=float), np.array(meas.x_m, dtype=float), np.array(meas.dx_m_s, dtype=float),
                          np.array(meas.f_e_n, dtype=float)), f_x.copy())
        return f_x

    def _due(self) -> bool:
        g = self.prediction
        if self.law == "composite":
            return g.composite_1_s != 0
        return self.law == "rls" and g.rls_gain != 0 and self._periods % g.every == 0

    def _learn(self, last: Measurement, f_x: FloatArray, meas: Measurement) -> None:
        """The law's own term on the period [last, meas] (:mod:`rbfcontrol.control.laws`: its sample, mid-period
        state and mean ẍ, y = F_x − F_e): the prediction error ε = Ψ θ̂ − y with Ψ = J⁻ᵀ Y(q, q̇, q̈), q̈ =
        J⁻¹ (ẍ − J̇ q̇) at the sample, then composite's normalised gradient step or a least-squares update of all
        three rows at once (P's gain K = P Ψᵀ (λ I + Ψ P Ψᵀ)⁻¹, θ̂ ← θ̂ − ρ K ε, P ← (P − K Ψ P) / λ, P's mean
        diagonal bounded by ``max_covariance``)."""
        dt, g, robot = meas.t_s - last.t_s, self.prediction, self.robot
        s = PeriodSample.between(last.q_rad, last.dq_rad_s, last.dx_m_s, last.f_e_n, meas.q_rad, meas.dq_rad_s,
                                 meas.dx_m_s, meas.f_e_n, f_x, dt)
        jbar, jac_dot = self._inverse(s.q_rad, s.dq_rad_s)
        ddq = jbar @ (s.ddx_m_s2 - jac_dot @ s.dq_rad_s)  # the task's share of q̈ (all of it on 3 joints)
        psi = jbar.T @ self._joint_regressor(robot.config(s.q_rad), s.dq_rad_s, s.dq_rad_s, ddq)
        err = psi @ self.theta - s.force_n  # [N]
        if self.law == "composite":
            self.theta -= dt * g.composite_1_s * (psi.T @ err) / (1.0 + float(np.sum(psi**2)))
            self._project()
            return
        p_psi = self.covariance @ psi.T  # (p, 3)
        gain = np.linalg.solve(g.forgetting * np.eye(3) + psi @ p_psi, p_psi.T).T  # K = P Ψᵀ S⁻¹
        self.theta -= g.rls_gain * (gain @ err)
        cov = self.covariance  # updated in place: the compiled period holds this array
        cov -= gain @ p_psi.T
        cov[:] = 0.5 * (cov + cov.T) / g.forgetting
        mean = float(np.trace(cov)) / cov.shape[0]
        if mean > g.max_covariance:
            cov *= g.max_covariance / mean
        self._project()

    def advance(self, dt_s: float) -> None:
        if self._fresh:
            self.theta += dt_s * self.rate
            self._fresh = False
            self._project()

    def _project(self) -> None:
        """With ``projection``: each body's θ̂ back onto the physically consistent set
        (:func:`~rbfcontrol.model.regressor.project_physical`), the friction coefficients onto ≥ 0."""
        if not self.projection:
            return
        self.theta[: self.bodies] = project_physical(self.theta[: self.bodies])
        np.maximum(self.theta[self.bodies:], 0.0, out=self.theta[self.bodies:])

    def hold_state(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> None:
        """Take (q, q̇) as the last period's state (:meth:`learned_matrices`' state): the compiled period's, which
        steps θ̂ (``theta``, ``rate``, ``covariance`` in place) without calling :meth:`force`."""
        self._state = (np.array(q_rad, dtype=float), np.array(dq_rad_s, dtype=float))

    def learned_matrices(self) -> Matrices | None:
        """(D̂_x, Ĉ_x, Ĝ_x) at the last :meth:`force` call's state, from θ̂ through Pinocchio (None before)."""
        if self._state is None:
            return None
        d, c, g = self.estimate().matrices(*(a[None] for a in self._state))
        return d[0], c[0], g[0]

    def learned(self) -> LearnedParameters:
        """θ̂ now, as the run's ``model.npz`` holds it (:mod:`rbfcontrol.control.parameter_file`)."""
        n, robot = self.robot.n, self.robot
        friction = self.theta[self.bodies:].reshape(2, n).T.copy() if self.friction_velocity_rad_s is not None \
            else None
        return LearnedParameters(self.estimate().theta.reshape(-1, PER_BODY), friction, robot.name, n, robot.ee_frame,
                                 "bodies" if self.base is None else "base", self.friction_velocity_rad_s)

    def estimate(self) -> ParameterModel:
        """The model θ̂ describes, now (with base parameters, a full θ of the same dynamics)."""
        bodies = self.theta[: self.bodies]
        return ParameterModel(self.robot, bodies if self.base is None else self.base.expand(bodies))


class ParameterModel:
    """The workspace matrices of an arm whose bodies' parameters are θ (from the regressor, linear in θ:
    :func:`~rbfcontrol.model.regressor.joint_matrices`): what the parametric controller's θ̂ says D_x, C_x, G_x
    are. ``matrices`` has the
    networks' signature (:meth:`rbfcontrol.control.networks.RBFNetworks.matrices`), so the held-out protocol
    scores both alike."""

    def __init__(self, robot: Robot, theta: FloatArray) -> None:
        self.robot, self.theta = robot.copy(), np.array(theta, dtype=float)

    @classmethod
    def of(cls, learned: LearnedParameters, robot: Robot) -> ParameterModel:
        """The workspace matrices of a model file's θ (:mod:`rbfcontrol.control.parameter_file`) on ``robot``,
        which it must fit."""
        learned.check_fits(robot, source="ParameterModel.of")
        return cls(robot, learned.theta.ravel())

    def matrices(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """D_x [kg] (N, 3, 3), C_x [kg/s] (N, 3, 3), G_x [N] (N, 3) at the states (N, n) (eqs. 6-8); NaN at a
        state where θ's D is not positive definite (a θ no physical arm has: Khatib's J D⁻¹ Jᵀ is then
        singular or meaningless)."""
        q, dq = np.atleast_2d(q_rad), np.atleast_2d(dq_rad_s)
        out = (np.empty((len(q), 3, 3)), np.empty((len(q), 3, 3)), np.empty((len(q), 3)))
        robot = self.robot
        for i in range(len(q)):
            config = robot.config(q[i])
            mass, coriolis, gravity = joint_matrices(robot.model, robot.data, config, dq[i], self.theta)
            try:
                ops = operational_space_matrices(mass, coriolis, gravity, robot.jacobian_unchecked(q[i]),
                                                 robot.jacobian_dot(q[i], dq[i]), robot.max_condition)
            except SingularityError:  # θ's D is not positive definite there: no workspace inertia to speak of
                for array in out:
                    array[i] = np.nan
                continue
            out[0][i], out[1][i], out[2][i] = ops.lam, ops.mu, ops.p
        return out
