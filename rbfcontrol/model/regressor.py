"""The arm's dynamics linear in its inertial parameters: Slotine and Li's regressor from Pinocchio's.

Each body's 10 inertial parameters, π_i = ``model.inertias[i].toDynamicParameters()`` (mass m [kg], first moment
m c [kg m], rotational inertia about the joint frame's origin I_xx, I_xy, I_yy, I_xz, I_yz, I_zz [kg m²]), stack
into θ (10 × bodies). Pinocchio's ``computeJointTorqueRegressor(q, v, a)`` is the Y with

    τ = D(q) a + C(q, v) v + G(q) = Y(q, v, a) θ.

Slotine and Li's adaptive law needs instead, at a reference velocity q̇_r and acceleration q̈_r,

    D(q) q̈_r + C(q, q̇) q̇_r + G(q) = Y_SL(q, q̇, q̇_r, q̈_r) θ

with C in the Christoffel form, the one for which Ḋ − 2C is skew-symmetric (Pinocchio's
``computeCoriolisMatrix``). That C makes C(q, v) w = Σ_jk c_ijk v_k w_j with c_ijk symmetric in j and k, a
symmetric bilinear form b(v, w). So b(q̇, q̇_r) follows from the quadratic b(v, v) = Y(q, v, 0) θ − G(q) by
polarisation, b(v, w) = (b(v + w, v + w) − b(v − w, v − w)) / 4, and

    Y_SL = Y(q, 0, q̈_r) + (Y(q, q̇ + q̇_r, 0) − Y(q, q̇ − q̇_r, 0)) / 4

(the gravity columns of the last two cancel): three of Pinocchio's regressor calls. The rotor inertia
(``model.armature``) is not an inertial parameter of a body: Y θ leaves it out.

Not every column of Y moves τ: a base body's mass, say, never does, and some columns are sums of others on every
state. :func:`base_parameters` finds the identifiable combinations the way identification toolboxes (FIGAROH,
Gautier's method) do: a QR decomposition with column pivoting of regressors stacked on random states gives the
rank r and r independent columns Y₁; the others are Y₂ = Y₁ K, and Y θ = Y₁ θ_b with the base parameters
θ_b = θ₁ + K θ₂.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pinocchio as pin

if TYPE_CHECKING:
    from .robot import Robot

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]
PER_BODY = 10  #: inertial parameters of a body (toDynamicParameters' order)


def dynamic_parameters(model: pin.Model) -> FloatArray:
    """θ (10 × bodies,): each moving body's ``toDynamicParameters()``, in joint order."""
    return np.concatenate([np.asarray(model.inertias[j].toDynamicParameters(), dtype=float)
                           for j in range(1, model.njoints)])


def slotine_li_regressor(model: pin.Model, data: pin.Data, q: FloatArray, dq: FloatArray, dq_r: FloatArray,
                         ddq_r: FloatArray) -> FloatArray:
    """Y_SL (n × 10 bodies) with Y_SL θ = D(q) q̈_r + C(q, q̇) q̇_r + G(q), C in the Christoffel form (module
    docstring). q in Pinocchio's configuration space, the rates [rad/s], [rad/s²] (n,)."""
    zero = np.zeros(model.nv)
    out = np.array(pin.computeJointTorqueRegressor(model, data, q, zero, ddq_r), dtype=float)
    plus = np.array(pin.computeJointTorqueRegressor(model, data, q, dq + dq_r, zero), dtype=float)
    minus = pin.computeJointTorqueRegressor(model, data, q, dq - dq_r, zero)
    out += 0.25 * (plus - minus)
    return out


def joint_matrices(model: pin.Model, data: pin.Data, q: FloatArray, dq: FloatArray, theta: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """D [kg m²] (n×n), C [kg m²/s] (n×n, the Christoffel form), G [N m] (n,) of the arm whose parameters are θ,
    from the regressor alone, linear in θ: G = Y(q, 0, 0) θ, D e_i = Y(q, 0, e_i) θ − G, and C e_j = b(q̇, e_j) =
    (Y(q, q̇ + e_j, 0) − Y(q, q̇ − e_j, 0)) θ / 4 (module docstring). No θ is refused: one no physical arm has
    (a zero or negative mass, say) gives the D, C, G its numbers imply, where Pinocchio's ``Inertia`` could not
    hold it."""
    n = model.nv
    zero, eye = np.zeros(n), np.eye(n)
    gravity = np.array(pin.computeJointTorqueRegressor(model, data, q, zero, zero), dtype=float) @ theta
    mass, coriolis = np.empty((n, n)), np.empty((n, n))
    for i in range(n):
        mass[:, i] = pin.computeJointTorqueRegressor(model, data, q, zero, eye[i]) @ theta - gravity
        plus = np.array(pin.computeJointTorqueRegressor(model, data, q, dq + eye[i], zero), dtype=float) @ theta
        coriolis[:, i] = 0.25 * (plus - pin.computeJointTorqueRegressor(model, data, q, dq - eye[i], zero) @ theta)
    return mass, coriolis, gravity


def project_physical(theta: FloatArray, floor: float = 1e-9) -> FloatArray:
    """θ (10 × bodies) projected onto the physically consistent set, body by body: each body's pseudo-inertia
    J = [[½ tr(Ī) 1 − Ī, m c], [(m c)ᵀ, m]] (4×4; Ī the rotational inertia about the body frame's origin; Pinocchio's
    ``PseudoInertia``, Wensing, Kim and Slotine, IEEE RA-L 3(1), 2018) is positive semi-definite exactly when the
    body has a mass ≥ 0 and a rotational inertia that a distribution of mass can have (the triangle inequalities
    included). The projection clips J's eigenvalues below ``floor`` [kg m²] to it (the nearest such J in the
    Frobenius norm, and a strictly positive definite one). A consistent θ comes back unchanged to round-off."""
    out = np.array(theta, dtype=float)
    for i in range(0, out.size, PER_BODY):
        matrix = np.asarray(pin.PseudoInertia.FromDynamicParameters(out[i:i + PER_BODY]).toMatrix(), dtype=float)
        values, vectors = np.linalg.eigh(0.5 * (matrix + matrix.T))
        if values.min() >= floor:
            continue
        clipped = (vectors * np.maximum(values, floor)) @ vectors.T
        out[i:i + PER_BODY] = pin.PseudoInertia.FromMatrix(clipped).toDynamicParameters()
    return out


@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of θ (module docstring): Y θ = Y[:, columns] θ_b, θ_b = θ[columns] +
    combination @ θ[dependent]. ``rank`` = len(columns); ``condition`` is the stacked regressor's condition number
    on its base columns, each scaled to unit norm (cond of Y₁ D⁻¹, D its column norms: the units of θ, kg against
    kg m², drop out of it)."""

    columns: IntArray  #: (r,) θ's entries that hold the base parameters, ascending
    dependent: IntArray  #: (p − r,) the others, ascending
    combination: FloatArray  #: K (r, p − r)
    condition: float

    @property
    def rank(self) -> int:
        return int(self.columns.size)

    def reduce(self, theta: FloatArray) -> FloatArray:
        """θ_b (r,) of a full θ (p,)."""
        theta = np.asarray(theta, dtype=float)
        return np.asarray(theta[self.columns] + self.combination @ theta[self.dependent], dtype=np.float64)

    def expand(self, theta_b: FloatArray) -> FloatArray:
        """A full θ (p,) with the same dynamics as θ_b: θ_b in ``columns``, zero in ``dependent`` (not a physical
        arm's θ in general, but Y θ = Y₁ θ_b on every state)."""
        out = np.zeros(self.columns.size + self.dependent.size)
        out[self.columns] = theta_b
        return out


def stacked_condition(stack: FloatArray) -> float:
    """cond of a stacked regressor (rows, r) with each column scaled to unit norm (inf if a column is zero)."""
    norms = np.linalg.norm(stack, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    return float(np.linalg.cond(stack / norms))


def base_parameters(robot: Robot, *, samples: int = 100, seed: int = 0, tolerance: float = 1e-8,
                    stack: FloatArray | None = None) -> BaseParameters:
    """The base parameters of ``robot``'s bodies (module docstring), from Pinocchio's regressor Y(q, q̇, q̈)
    stacked on ``samples`` random states (q uniform within the joint limits, clipped to ±π rad, q̇ and q̈ standard
    normal, from ``seed``), or on ``stack`` (rows, p) when given (an excitation's own regressors). A column whose
    pivoted R diagonal is below ``tolerance`` × the largest is dependent; the choice of r columns among those the
    pivoting ranks first is returned in ascending order."""
    from scipy.linalg import qr

    if stack is None:
        rng = np.random.default_rng(seed)
        low, high = np.maximum(robot.q_lower_rad, -np.pi), np.minimum(robot.q_upper_rad, np.pi)
        rows = []
        for _ in range(samples):
            q = robot.config(rng.uniform(low, high))
            dq, ddq = rng.standard_normal((2, robot.n))
            rows.append(np.asarray(pin.computeJointTorqueRegressor(robot.model, robot.data, q, dq, ddq), dtype=float))
        stack = np.vstack(rows)
    stack = np.asarray(stack, dtype=float)
    _, r_factor, pivots = qr(stack, mode="economic", pivoting=True)
    diagonal = np.abs(np.diag(r_factor))
    rank = int(np.sum(diagonal > tolerance * diagonal[0])) if diagonal.size and diagonal[0] > 0 else 0
    columns, dependent = np.sort(pivots[:rank]), np.sort(pivots[rank:])
    independent = stack[:, columns]
    combination = np.linalg.lstsq(independent, stack[:, dependent], rcond=None)[0] if dependent.size else \
        np.zeros((rank, 0))
    return BaseParameters(columns.astype(np.intp), dependent.astype(np.intp), np.asarray(combination, dtype=float),
                          stacked_condition(independent))
