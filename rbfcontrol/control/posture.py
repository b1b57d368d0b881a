"""The posture task of a redundant arm (n > 3 joints): what the joints the 3-D task leaves free do.

``τ₀ = K_p (q_rest − q) − K_d q̇ + G(q)`` [N m], a joint-space PD towards a rest posture with the null
space's share of gravity compensated, applied through the dynamically consistent null-space projector:
``τ = Jᵀ F_x + Nᵀ τ₀`` with ``Nᵀ = I − Jᵀ J̄ᵀ`` (:mod:`rbfcontrol.model.operational`). Nᵀ τ₀ changes no
end-effector acceleration (``J D⁻¹ Nᵀ = 0``) and ``J̄ᵀ Nᵀ = 0``: the task-space dynamics, and so what the
networks must learn (Λ_x, μ_x, p_x = J̄ᵀ G), are those of eq. (22) whatever τ₀ is. Beyond the paper,
which has 3 joints (then ``Nᵀ = 0`` and this term vanishes).

The gains are constant matrices shaped by the joint-space inertia at rest, D_r = D(q_rest):

- ``K_d = k_d D_r`` (k_d [1/s]): every null-space mode is damped at the same rate, a heavy shoulder and a
  grams-light wrist alike (a diagonal damping would make a light joint's sampled loop unstable at 1 kHz);
- ``K_p = k_p W`` (k_p [1/s²]) with the metric W, D_r plus a floor on each joint of a tenth of the mean
  joint inertia (capped at 100 times the joint's own, :func:`posture_metric`): the PD is then the gradient
  of the potential ½ (q − q_rest)ᵀ K_p (q − q_rest) (constant, so the damped null space settles), and the
  floor keeps a light wrist from being almost free in it (with W = D_r alone the wrist would roll towards
  its singularity to spare the heavy joints).

The quasi-static equilibrium is ``Nᵀ W (q_rest − q) = 0``, i.e. ``W (q_rest − q)`` in the range of Jᵀ: the
minimum of that potential on the self-motion manifold, which the planner's inverse kinematics finds too
(:func:`rbfcontrol.sim.feasibility.inverse_kinematics`) and the posture error is measured against
(:func:`rbfcontrol.sim.planning.posture_errors`).

τ₀ and the projector need D(q_rest), G(q) and J̄: the loop takes them from the arm's model, for every
controller alike; it is the only model knowledge the learning controller gets, only on a redundant arm,
and none of it reaches the task space. The rest posture is a choice (a scenario key): by default the run's
start configuration; ``gravity_compensation = false`` leaves G out (the null space then sags by about
K_p⁻¹ G).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from ..model.operational import OperationalSpace, model_kernels

FloatArray = npt.NDArray[np.float64]
#: Share [-] of the mean joint inertia added to every joint of D(q_rest) in the stiffness metric W ...
INERTIA_FLOOR = 0.1
#: ... but at most this many times the joint's own inertia [-]: a joint of grams (a rod-model wrist) then
#: rings at most at √(FLOOR_CAP k_p) ≈ 200 rad/s with the default k_p, well within a 1 kHz loop.
FLOOR_CAP = 100.0
#: Defaults of the posture PD: k_p [1/s²] and k_d [1/s] (critically damped at 20 rad/s near rest).
DEFAULT_STIFFNESS_1_S2 = 400.0
DEFAULT_DAMPING_1_S = 40.0


def posture_metric(inertia_kg_m2: FloatArray) -> FloatArray:
    """``W = D_r + diag(min(INERTIA_FLOOR · tr(D_r)/n, FLOOR_CAP · D_r,jj))`` [kg m²] from the joint-space
    inertia at rest D_r (n×n)."""
    inertia = np.asarray(inertia_kg_m2, dtype=float)
    diagonal = np.diag(inertia)
    floor = np.minimum(INERTIA_FLOOR * float(np.mean(diagonal)), FLOOR_CAP * diagonal)
    return inertia + np.diag(floor)


@dataclass(frozen=True)
class PostureTask:
    """``τ₀ = K_p (q_rest − q) − K_d q̇ + G`` through Nᵀ (module docstring).

    Attributes:
        rest_rad: rest posture q_rest (n,) [rad].
        inertia_kg_m2: D(q_rest) (n×n) [kg m²], which shapes the gains.
        stiffness_1_s2: k_p [1/s²]: K_p = k_p W [N m/rad].
        damping_1_s: k_d [1/s]: K_d = k_d D(q_rest) [N m s/rad].
        gravity_compensation: add G(q) to τ₀ (the null space's share of gravity).
    """

    rest_rad: FloatArray
    inertia_kg_m2: FloatArray
    stiffness_1_s2: float = DEFAULT_STIFFNESS_1_S2
    damping_1_s: float = DEFAULT_DAMPING_1_S
    gravity_compensation: bool = True
    k_p: FloatArray = field(init=False, repr=False)
    k_d: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        rest = np.asarray(self.rest_rad, dtype=float)
        inertia = np.asarray(self.inertia_kg_m2, dtype=float)
        if rest.ndim != 1 or not np.all(np.isfinite(rest)):
            raise InputError(f"must be a finite vector of joint angles, got {self.rest_rad!r}", key="posture.rest")
        if inertia.shape != (rest.size, rest.size) or not np.all(np.linalg.eigvalsh(inertia) > 0):
            raise InputError(f"must be a {rest.size}×{rest.size} positive definite inertia [kg m²]",
                             key="posture.inertia")
        for key, value in (("stiffness", self.stiffness_1_s2), ("damping", self.damping_1_s)):
            if not (np.isfinite(value) and value >= 0):
                raise InputError(f"must be a finite number >= 0, got {value!r}", key=f"posture.{key}")
        object.__setattr__(self, "rest_rad", rest)
        object.__setattr__(self, "inertia_kg_m2", inertia)
        object.__setattr__(self, "k_p", self.stiffness_1_s2 * posture_metric(inertia))
        object.__setattr__(self, "k_d", self.damping_1_s * inertia)

    def torque(self, q_rad: FloatArray, dq_rad_s: FloatArray, ops: OperationalSpace) -> FloatArray:
        """τ₀ [N m] (n,) at the joint state (q [rad], q̇ [rad/s]), with G from ``ops``."""
        tau0 = self.k_p @ (self.rest_rad - q_rad) - self.k_d @ dq_rad_s
        return tau0 + ops.gravity if self.gravity_compensation else tau0

    def joint_torque(self, jac: FloatArray, tau_task: FloatArray, q_rad: FloatArray, dq_rad_s: FloatArray,
                     ops: OperationalSpace) -> FloatArray:
        """``τ_task + Nᵀ τ₀`` [N m] (n,), with ``Nᵀ = I − Jᵀ J̄ᵀ`` from J (3×n) and ``ops``' J̄ (n×3)."""
        out = np.empty_like(tau_task)
        model_kernels().null_space_torque(jac, ops.jbar, tau_task, self.torque(q_rad, dq_rad_s, ops), out)
        return out


def null_space_part(jac: FloatArray, dq_rad: FloatArray) -> FloatArray:
    """``(I − J⁺ J) δq`` [rad]: the part of a joint displacement that does not move the end effector
    (J⁺ = Jᵀ (J Jᵀ)⁻¹)."""
    return np.asarray(dq_rad - jac.T @ np.linalg.solve(jac @ jac.T, jac @ dq_rad))
