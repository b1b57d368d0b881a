"""Whether a control period can be stable, checked before a run: a period that cannot is refused, naming
``simulation.dt`` and the largest period that passes both criteria below.

(a) **The sampled impedance model against the wall.** In contact, the model of eq. (16) is driven by the
    force measured at the start of each period, F_e,k = K_e (n·x_k − p), and the arm tracks x_d (x ≈ x_d
    = x_c − ε). With the exact zero-order-hold discretization ``ε_{k+1} = Φ ε_k + Γ F_e,k``
    (:meth:`rbfcontrol.control.impedance.ImpedanceModel.discretize`) the offset along the normal obeys
    ``ε_{k+1} = (Φ − K_e Γ e₁ᵀ) ε_k + (terms in x_c)``: it is stable when the spectral radius of
    ``Φ − K_e Γ e₁ᵀ`` is below 1. For long periods Φ → 0 and the radius tends to K_e / K_m, so a wall
    softer than the impedance spring never makes this loop unstable, a stiffer one does above some dt.
(b) **The task-space velocity loop.** The control law's damping term −K r (eq. 21) acts on the end
    effector's inertia D_x; held over a period it changes r by about −K dt / Λ r, with Λ the inertia along
    the direction of r: r_{k+1} ≈ (1 − K dt / Λ) r_k. Along the direction of Λ_min, the smallest eigenvalue
    of D_x = (J D⁻¹ Jᵀ)⁻¹ at the path's samples, that factor leaves the unit circle at ``K dt / Λ_min = 2``:
    no period at or above ``2 Λ_min / K`` can be stable, and it is refused. Between 1 and 2 the factor is
    negative (r changes sign every period): the loop can still converge, but the margin left for the
    rest of the controller (the adaptation, the Λ e term, a changing D_x) is small, and the run gets a
    :class:`~rbfcontrol.errors.ControlPeriodWarning`. (A UR5 from its DH table, whose rod-model wrist
    weighs grams, has Λ_min ≈ 0.10 kg: with K = 200 N s/m, 1.97 at 1 ms, it is warned and diverges, and
    runs at 0.5 ms; the paper's 3R arm has Λ_min ≈ 0.25 kg: K = 200 N s/m at 1 ms gives 0.81, and the gain
    search's best K = 293 N s/m (README) 1.18, warned, runs.)

:func:`check_control_period` checks both on the arm's planned path, before the run.
"""

from __future__ import annotations

import warnings

import numpy as np
import numpy.typing as npt

from ..control.impedance import ImpedanceModel
from ..errors import ControlPeriodWarning, ScenarioError
from ..model.robot import Robot
from .scenario import Scenario

FloatArray = npt.NDArray[np.float64]
#: Periods [s] scanned for the impedance-wall loop's first unstable period (log-spaced, then bisected).
_SCAN = np.geomspace(1e-6, 10.0, 120)
_BISECTIONS = 40
#: At most this many configurations of the planned path (evenly spaced) for Λ_min: D_x changes slowly along
#: a path sampled every 10 ms, and a 60 s path of 6000 samples would cost a tenth of a second more.
MAX_PATH_SAMPLES = 500
#: K dt / Λ_min at and above which the velocity loop's factor 1 − K dt / Λ_min leaves the unit circle.
VELOCITY_LOOP_LIMIT = 2.0
#: K dt / Λ_min above which the factor is negative (the loop overshoots every period): a warning.
VELOCITY_LOOP_MONOTONE = 1.0


def impedance_wall_radius(impedance: ImpedanceModel, wall_stiffness_n_m: float, dt_s: float) -> float:
    """Spectral radius [-] of the sampled impedance model in contact with a wall of ``wall_stiffness_n_m``
    [N/m] at the period ``dt_s`` [s] (criterion (a) of the module docstring)."""
    phi, gam = impedance.discretize(dt_s)
    closed = phi - wall_stiffness_n_m * np.outer(gam, [1.0, 0.0])
    return float(np.max(np.abs(np.linalg.eigvals(closed))))


def largest_impedance_period(impedance: ImpedanceModel, wall_stiffness_n_m: float) -> float:
    """The period [s] below which every period keeps criterion (a), ``inf`` if all of them do (up to 10 s)."""
    def stable(dt: float) -> bool:
        return impedance_wall_radius(impedance, wall_stiffness_n_m, dt) < 1.0

    previous = 0.0
    for dt in _SCAN:
        if not stable(float(dt)):
            low, high = previous, float(dt)
            for _ in range(_BISECTIONS):
                mid = 0.5 * (low + high)
                low, high = (mid, high) if stable(mid) else (low, mid)
            return low
        previous = float(dt)
    return float("inf")


def smallest_task_inertia(robot: Robot, q_path_rad: FloatArray) -> float:
    """Λ_min [kg]: the smallest eigenvalue of D_x = (J D⁻¹ Jᵀ)⁻¹ over the configurations ``q_path_rad`` (m, n)
    (at most :data:`MAX_PATH_SAMPLES` of them, evenly spaced, the first and the last included)."""
    q_path = np.asarray(q_path_rad, dtype=float)
    rows = np.unique(np.linspace(0, len(q_path) - 1, min(len(q_path), MAX_PATH_SAMPLES)).round().astype(int))
    if not len(rows):
        return float("inf")
    jac = np.array([robot.jacobian_unchecked(q) for q in q_path[rows]])  # (m, 3, n) [m/rad]
    mass = np.array([robot.mass_matrix_unchecked(q) for q in q_path[rows]])  # (m, n, n) [kg m²]
    mobility = jac @ np.linalg.solve(mass, jac.transpose(0, 2, 1))  # J D⁻¹ Jᵀ [1/kg], all at once
    # [1/kg] its largest eigenvalue over the path is 1 / Λ_min
    largest_mobility = max(0.0, float(np.linalg.eigvalsh(0.5 * (mobility + mobility.transpose(0, 2, 1)))[:, -1].max()))
    return 1.0 / largest_mobility if largest_mobility > 0 else float("inf")


def check_control_period(scenario: Scenario, robot: Robot, q_path_rad: FloatArray, *,
                         lam_min_kg: float | None = None) -> None:
    """Refuse ``simulation.dt`` if it breaks criterion (a) or (b) (module docstring) on the planned path
    ``q_path_rad`` (m, n) [rad], naming the largest period that keeps both; warn if (b) is close.
    ``lam_min_kg``: Λ_min of that path when known (:func:`smallest_task_inertia`; runs sharing a path)."""
    dt, wall, imp, k = scenario.dt_s, scenario.wall, scenario.impedance, scenario.gains.k_n_s_m
    lam_min = smallest_task_inertia(robot, q_path_rad) if lam_min_kg is None else lam_min_kg
    reasons: list[str] = []
    in_contact = wall is not None and wall.stiffness_n_m > 0.0
    if in_contact and wall is not None:
        radius = impedance_wall_radius(imp, wall.stiffness_n_m, dt)
        if radius >= 1.0:
            reasons.append(f"the sampled impedance model (M_m = {imp.mass_kg:g} kg, B_m = {imp.damping_n_s_m:g} "
                           f"N s/m, K_m = {imp.stiffness_n_m:g} N/m) against the wall (K_e = {wall.stiffness_n_m:g} "
                           f"N/m) has spectral radius {radius:.3g} >= 1")
    ratio = k * dt / lam_min
    loop = (f"K = {k:g} N s/m with Λ_min = {lam_min:.3g} kg (the smallest eigenvalue of the workspace inertia D_x "
            f"on the planned path of {robot.name!r}) gives {ratio:.3g}")
    if ratio >= VELOCITY_LOOP_LIMIT:
        reasons.append(f"the task-space velocity loop needs K dt / Λ_min < {VELOCITY_LOOP_LIMIT:g}, and {loop}")
    if reasons:
        largest = VELOCITY_LOOP_LIMIT * lam_min / k
        if in_contact and wall is not None:
            largest = min(largest, largest_impedance_period(imp, wall.stiffness_n_m))
        raise ScenarioError(f"{dt:g} s cannot be stable: {'; and '.join(reasons)}; the largest stable period is "
                            f"{largest * 1e3:.3g} ms (use dt < {largest:.3g} s)", source=scenario.source,
                            key="simulation.dt")
    if ratio > VELOCITY_LOOP_MONOTONE:
        monotone = VELOCITY_LOOP_MONOTONE * lam_min / k
        warnings.warn(f"{scenario.source}: simulation.dt: {dt:g} s is close to unstable: {loop} (stable below "
                      f"{VELOCITY_LOOP_LIMIT:g}), so the velocity loop overshoots every period and may diverge; "
                      f"dt < {monotone:.3g} s keeps it monotone", ControlPeriodWarning, stacklevel=3)
