"""The impedance model (eq. 16), its exact discretization, and its quasi-static contact with a wall.

Sign convention: F_e is the force the robot exerts on the wall (:mod:`.environment`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .environment import Wall

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ImpedanceModel:
    """Eq. (16) with diagonal M_m, B_m, K_m (isotropic, as in Sect. 4), solved for the impedance
    trajectory x_d:

    ``M_m (ẍ_c - ẍ_d) + B_m (ẋ_c - ẋ_d) + K_m (x_c - x_d) = F_e``

    Attributes:
        mass_kg: M_m [kg] (paper: 1).
        damping_n_s_m: B_m [N s/m] (paper: 40).
        stiffness_n_m: K_m [N/m] (paper: 900).
    """

    mass_kg: float = 1.0
    damping_n_s_m: float = 40.0
    stiffness_n_m: float = 900.0

    def acceleration(self, x_d: FloatArray, dx_d: FloatArray, x_c: FloatArray, dx_c: FloatArray,
                     ddx_c: FloatArray, f_e_n: FloatArray) -> FloatArray:
        """ẍ_d [m/s²] from eq. (16)."""
        # eq. 16
        return ddx_c + (self.damping_n_s_m * (dx_c - dx_d) + self.stiffness_n_m * (x_c - x_d) - f_e_n) \
            / self.mass_kg

    def discretize(self, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """Exact zero-order-hold discretization of eq. (16) over ``dt_s`` [s].

        With the offset ``ε = x_c - x_d`` per axis, eq. (16) reads ``M_m ε̈ + B_m ε̇ + K_m ε = F_e``: linear,
        time-invariant, driven by the measured force held over the period. So
        ``[ε, ε̇]_{k+1} = Φ [ε, ε̇]_k + Γ F_e,k`` with ``Φ = exp(A dt)``, ``Γ = ∫ exp(A s) ds b`` (from
        the exponential of the augmented matrix), exact for any x_c(t): no integration error at all.
        Returns Φ (2×2) and Γ (2,).
        """
        aug = np.zeros((3, 3))
        aug[0, 1] = 1.0
        aug[1, 0] = -self.stiffness_n_m / self.mass_kg
        aug[1, 1] = -self.damping_n_s_m / self.mass_kg
        aug[1, 2] = 1.0 / self.mass_kg
        exp = matrix_exponential(aug * dt_s)
        return exp[:2, :2], exp[:2, 2]


#: The [13/13] Padé approximant of exp (Higham 2005, "The scaling and squaring method for the matrix exponential
#: revisited", SIAM J. Matrix Anal. Appl. 26(4): its coefficients b_0..b_13 and θ_13, the 1-norm up to which
#: it is exp to double precision without scaling).
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
           10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def matrix_exponential(a: FloatArray) -> FloatArray:
    """exp(``a``) of a small square matrix: the [13/13] Padé approximant where ‖a‖₁ ≤ θ₁₃ (the paper's model
    over its period: 0.94), else SciPy's ``expm`` (scaling and squaring; a much stiffer model or a longer
    period). The approximant is exp to double precision there, as ``expm``'s is (both within 1e-15 of each
    other on the paper's model, ``tests/test_impedance.py``), without SciPy's import (0.4 s of a run's
    start-up)."""
    if not float(np.abs(a).sum(axis=0).max()) <= _THETA13:  # NaN too: SciPy says what is wrong with it
        from scipy.linalg import expm

        return np.asarray(expm(a), dtype=float)
    b = _PADE13
    ident = np.eye(len(a))
    a2 = a @ a
    a4 = a2 @ a2
    a6 = a4 @ a2
    u = a @ (a6 @ (b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * ident)
    v = a6 @ (b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * ident
    return np.asarray(np.linalg.solve(v - u, v + u), dtype=float)


def contact_equilibrium(x_c: FloatArray, dx_c: FloatArray, model: ImpedanceModel, wall: Wall
                        ) -> tuple[FloatArray, FloatArray]:
    """Quasi-static solution of eq. (16) against the wall: where x_c is beyond the wall, along the
    normal ``K_m (x_c - x_d) = K_e (x_d - x_e)``, i.e. ``x_d = (K_m x_c + K_e x_e)/(K_m + K_e)``, and
    the velocity scales by ``K_m/(K_m + K_e)`` along n; elsewhere x_d = x_c. Returns (x_d, ẋ_d).

    Sect. 4's numbers: x_c = 1.3 m gives x_d = (900·1.3 + 800·1)/1700 = 1.1588 m and
    F_e = 800·0.1588 = 127.06 N.
    """
    depth = wall.penetration_m(x_c)
    if depth <= 0.0:
        return x_c.copy(), dx_c.copy()
    n = wall.normal_array
    # K_m / (K_m + K_e), and 1 for a wall of no stiffness (it pushes nothing back)
    ratio = series_stiffness(model, wall) / wall.stiffness_n_m if wall.stiffness_n_m > 0 else 1.0
    x_d = x_c - (1.0 - ratio) * depth * n
    dx_d = dx_c - (1.0 - ratio) * float(n @ dx_c) * n
    return x_d, dx_d


def quasi_static_force(x_c: FloatArray, model: ImpedanceModel, wall: Wall) -> FloatArray:
    """Magnitude [N] of the quasi-static contact force for reference positions ``x_c`` (N, 3):
    ``K_m K_e / (K_m + K_e) · max(n · x_c - p, 0)`` (Sect. 4: 127.06 N at 0.3 m penetration)."""
    depth = np.maximum(np.asarray(x_c) @ wall.normal_array - wall.position_m, 0.0)
    return series_stiffness(model, wall) * depth


def series_stiffness(model: ImpedanceModel, wall: Wall) -> float:
    """K_m K_e / (K_m + K_e) [N/m], the impedance spring and the wall in series (0 if both are 0)."""
    total = model.stiffness_n_m + wall.stiffness_n_m
    return model.stiffness_n_m * wall.stiffness_n_m / total if total > 0 else 0.0
