"""Workspace (operational-space) dynamics of a 3-D position task, for an arm of n >= 3 joints.

With the joint-space model ``D q̈ + C q̇ + G = τ`` (eq. 1) and the 3×n position Jacobian J of the end
effector (``ẋ = J q̇``, eq. 2; ``ẍ = J q̈ + J̇ q̇``, eq. 3), Khatib's operational-space formulation gives

- ``Λ_x = (J D⁻¹ Jᵀ)⁻¹`` (3×3, [kg]): the inertia the end effector shows along x;
- ``J̄ = D⁻¹ Jᵀ Λ_x`` (n×3): the dynamically consistent generalised inverse of J (``J J̄ = I``);
- ``μ_x = J̄ᵀ C J̄ − Λ_x J̇ J̄`` (3×3, [kg/s]);
- ``p_x = J̄ᵀ G`` (3, [N]);

and, for a task force F_x, ``τ = Jᵀ F_x + Nᵀ τ₀`` with ``Nᵀ = I − Jᵀ J̄ᵀ``: any joint torque τ₀ passed
through Nᵀ changes no end-effector acceleration (``J D⁻¹ Nᵀ = 0``), so a posture task can use the extra
joints of a redundant arm without the end effector feeling it.

Sources: O. Khatib, "A unified approach for motion and force control of robot manipulators: the
operational space formulation", IEEE J. Robotics and Automation 3(1), 1987, eqs. 27-33 and 46-51;
O. Khatib, "Inertial properties in robotic manipulation: an object-level framework", IJRR 14(1), 1995.

For n = 3 (J square and invertible) ``J̄ = J⁻¹``, ``Nᵀ = 0``, and these are the paper's eqs. (6)-(8),
eq. (7) in its corrected form ``C_x = J⁻ᵀ (C − D J⁻¹ J̇) J⁻¹``: ``Λ_x = D_x``, ``μ_x = C_x``, ``p_x = G_x``.
One code path serves both.

**What the workspace form leaves out when the null space moves** (n > 3): projecting eq. (1) with J̄ᵀ gives
``Λ_x ẍ + h_x + p_x = J̄ᵀ τ`` with ``h_x = J̄ᵀ C q̇ − Λ_x J̇ q̇``. Written as ``μ_x ẋ`` (eqs. 5 and 22),
``h_x = μ_x ẋ`` holds only when ``q̇ = J̄ ẋ``, i.e. when the joint velocity has no null-space part
``q̇_N = (I − J̄ J) q̇``; the difference is ``J̄ᵀ C q̇_N − Λ_x J̇ q̇_N``, a Coriolis force the null-space motion
exerts on the task. The controller keeps q̇_N small with the damped posture task (``control/posture.py``)
and treats the rest as a disturbance for its K r and robust terms (eq. 21), as for any modelling error.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import SingularityError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OperationalSpace:
    """Λ_x [kg] (3×3), μ_x [kg/s] (3×3), p_x [N] (3,) and J̄ [rad/m] (n×3) at one state, with the joint-space
    D [kg m²] (n×n) and G [N m] (n,) they came from."""

    lam: FloatArray
    mu: FloatArray
    p: FloatArray
    jbar: FloatArray
    mass: FloatArray
    gravity: FloatArray


def check_conditioning(jac: FloatArray, cond_bound: float, max_condition: float) -> None:
    """Raise :class:`SingularityError` when the 2-norm condition number of ``jac`` (3×n: the ratio of its
    largest to its smallest singular value) exceeds ``max_condition``.

    ``cond_bound`` is an upper bound of that number (the kernel's, from J Jᵀ), so the SVD is computed only
    when the cheap bound does not already prove it within the bound."""
    if cond_bound <= max_condition:
        return
    singular = np.linalg.svd(jac, compute_uv=False)
    cond = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    if not cond <= max_condition:
        raise SingularityError(
            f"Jacobian near-singular: condition number {cond:.3g} > {max_condition:g}", condition_number=cond)


@functools.cache
def model_kernels() -> Any:
    """The compiled kernels (:mod:`rbfcontrol.model.kernels`): they load with their first use, not with the
    package, and a call in the 1 kHz loop pays a cache lookup, not an import statement."""
    from . import kernels

    return kernels


def check_jacobian(jac: FloatArray, max_condition: float) -> None:
    """The singularity guard alone: :class:`SingularityError` when cond(J) > ``max_condition``."""
    check_conditioning(jac, model_kernels().condition_bound(jac), max_condition)


def operational_space_matrices(mass: FloatArray, coriolis: FloatArray, gravity: FloatArray, jac: FloatArray,
                               jac_dot: FloatArray, max_condition: float) -> OperationalSpace:
    """The module docstring's Λ_x, μ_x, p_x and J̄ from D, C (n×n), G (n,), J, J̇ (3×n).

    Raises:
        SingularityError: cond(J) > ``max_condition``, or J D⁻¹ Jᵀ is singular.
    """
    n = mass.shape[0]
    lam, mu, p, jbar = np.empty((3, 3)), np.empty((3, 3)), np.empty(3), np.empty((n, 3))
    cond_bound = model_kernels().operational_space(mass, coriolis, gravity, jac, jac_dot, lam, mu, p, jbar)
    check_conditioning(jac, cond_bound, max_condition)
    if not np.isfinite(cond_bound):  # J well conditioned, yet J D⁻¹ Jᵀ singular: D is not positive definite
        raise SingularityError("J D⁻¹ Jᵀ is singular (the joint-space inertia D is not positive definite)",
                               condition_number=float("inf"))
    return OperationalSpace(lam, mu, p, jbar, mass, gravity)
