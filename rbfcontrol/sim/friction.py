"""Joint friction the plant feels and the controllers' model lacks: ``D q̈ + C q̇ + G + τ_f(q̇) = τ − Jᵀ F_e``.

Per joint i, τ_f,i (q̇_i) [N m] is ``friction_viscous`` b_i q̇_i plus, by ``friction_model``:

- ``coulomb_viscous``: f_c,i tanh(q̇_i / v_i), Coulomb's f_c,i [N m] smoothed over v_i [rad/s]
  (``friction_coulomb``, ``friction_velocity``: tanh reaches 0.76 f_c at q̇ = v, so the stiction of a real joint is
  approached as v → 0, at the cost of a stiff plant);
- ``sigmoid``: Gaz, Cognetti, Oliva, Robuffo Giordano and De Luca's model of the Panda's joints (IEEE RA-L 4(4),
  2019, eq. 5), φ1 / (1 + e^(−φ2 (q̇ + φ3))) − φ1 / (1 + e^(−φ2 φ3)), with φ1 [N m], φ2 [s/rad], φ3 [rad/s]
  (``friction_phi1`` ... ``friction_phi3``), zero at rest.

:meth:`Friction.torque` is the reference (NumPy); the compiled plant (``plant_step.cpp``: rbf_plant_new's
``friction``) evaluates the same expressions in C++ at every stage of its step, and ``tests/test_friction.py``
compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.robot import Robot

FloatArray = npt.NDArray[np.float64]
MODELS = ("coulomb_viscous", "sigmoid")
#: Bound on λ h for the plant step h, λ the fastest rate at which friction damps a joint (:func:`friction_step`), by
#: integrator. RK4's factor on a decay, R(−λh) = 1 − λh + (λh)²/2 − (λh)³/6 + (λh)⁴/24, stays in (0, 1) up to
#: λh ≈ 2.785: the decay is kept stable and monotone (it never flips sign), if slower than e^(−λh) past λh ≈ 1.
#: That slower decay only acts inside the friction's steep band (|q̇| ≲ friction_velocity, where the joint is all
#: but stuck), so 2.5 (10 % inside the bound) is taken: on paper-mismatch (λh = 2.49 at one plant step a period)
#: the RMS impedance errors of rbf and nominal agree with those at 8 steps to 0.3 % and 0.001 %
#: (tests/test_friction.py compares the trajectories). Euler's factor 1 − λh flips sign past 1. MuJoCo's
#: implicitfast (the MuJoCo plant) holds the friction torque of the step's start over the step, as Euler does: 1.
MAX_DAMPING_STEP = {"rk4": 2.5, "euler": 1.0, "implicitfast": 1.0}
#: the compiled plant's code of each model (0: no friction)
MODEL_CODES = {"coulomb_viscous": 1, "sigmoid": 2}
#: the parameters per joint, in the order of the compiled plant's rows
PARAMETERS = ("viscous", "coulomb", "velocity", "phi1", "phi2", "phi3")


@dataclass(frozen=True)
class Friction:
    """The ``[plant]`` table's friction (module docstring): each parameter one value for every joint or one per
    joint; b [N m s/rad], f_c [N m], v [rad/s], φ1 [N m], φ2 [s/rad], φ3 [rad/s]."""

    model: str = "coulomb_viscous"
    viscous: tuple[float, ...] = (0.0,)
    coulomb: tuple[float, ...] = (0.0,)
    velocity: tuple[float, ...] = (0.01,)
    phi1: tuple[float, ...] = (0.0,)
    phi2: tuple[float, ...] = (0.0,)
    phi3: tuple[float, ...] = (0.0,)

    @property
    def none(self) -> bool:
        """Whether no joint has friction."""
        own = (self.coulomb,) if self.model == "coulomb_viscous" else (self.phi1,)
        return not any(np.any(values) for values in (self.viscous, *own))

    def rows(self, n: int) -> FloatArray:
        """The parameters (6, n), a row each in the order of :data:`PARAMETERS` (one value repeated per joint)."""
        out = np.empty((len(PARAMETERS), n))
        for row, name in enumerate(PARAMETERS):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.size not in (1, n):
                raise ValueError(f"friction {name}: {values.size} values for {n} joints")
            out[row] = values
        return out

    def max_slope(self, n: int) -> FloatArray:
        """The steepest ∂τ_f/∂q̇ [N m s/rad] of each joint (n,): b + f_c / v (the tanh at rest), or b + φ1 φ2 / 4
        (the sigmoid at its centre)."""
        b, f_c, v, phi1, phi2, _ = self.rows(n)
        return b + (f_c / v if self.model == "coulomb_viscous" else phi1 * phi2 / 4.0)

    def torque(self, dq_rad_s: FloatArray) -> FloatArray:
        """τ_f(q̇) [N m] (n,) at the joint rates q̇ [rad/s] (n,)."""
        dq = np.asarray(dq_rad_s, dtype=float)
        b, f_c, v, phi1, phi2, phi3 = self.rows(dq.size)
        if self.model == "coulomb_viscous":
            return b * dq + f_c * np.tanh(dq / v)
        return b * dq + phi1 / (1.0 + np.exp(-phi2 * (dq + phi3))) - phi1 / (1.0 + np.exp(-phi2 * phi3))


def friction_step(robot: Robot, friction: Friction, q_path: FloatArray, integrator: str = "rk4") -> float | None:
    """The largest plant step [s] at which ``integrator`` follows the friction's damping on the joint path
    ``q_path`` (N, n): ``MAX_DAMPING_STEP[integrator] / λ`` with λ [1/s] the largest eigenvalue of D⁻¹ S,
    S = diag(:meth:`Friction.max_slope`), over up to 200 of the path's states; None without friction."""
    if friction.none:
        return None
    slope = friction.max_slope(robot.n)
    rate = 0.0
    for q in q_path[:: max(1, len(q_path) // 200)]:
        low = np.linalg.cholesky(pin.crba(robot.model, robot.data, robot.config(q)))
        inv = np.linalg.inv(low)
        rate = max(rate, float(np.linalg.eigvalsh(inv @ np.diag(slope) @ inv.T).max()))
    return MAX_DAMPING_STEP[integrator] / rate if rate > 0 else None
