"""The true plant: joint-space dynamics with the wall's reaction, integrated under zero-order hold.

``D(q) q̈ + C(q, q̇) q̇ + G(q) = τ - Jᵀ F_e`` (eq. 22 in joint space), q̈ from Pinocchio's ABA, the wall force
recomputed from the actual tip position at every integration stage (it is physics, not a sensor). Also
here: the force sensor as the controller reads it (noise, dropout) and a payload attached mid-run.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..control.environment import Wall
from ..model.robot import Robot
from .engine.declaration import INTEGRATORS as COMPILED_INTEGRATORS
from .engine.declaration import Engine
from .engine.native_plant import NativeStep, gap, model_fingerprint
from .friction import Friction

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: ABA's convention: its spatial algebra in the world frame, on the paper's arm 15 % faster than Pinocchio's default
#: LOCAL in the compiled plant (plant_step.cpp), which takes the same (the same states to the bit)
_ABA_CONVENTION = pin.Convention.WORLD
#: Bound on ω h for the plant step h against the wall, ω = √(K_e / m_n) with m_n the smallest mass the
#: tip shows along the wall normal on the path. RK4 is stable to ω h ≈ 2.8; at 0.5 its error per step on
#: the contact oscillation is ~1e-4, which keeps the contact force smooth.
MAX_OMEGA_STEP = 0.5
INTEGRATORS = ("rk4", "euler")


@dataclass(frozen=True)
class SensorFaults:
    """The force sensor as the controller and impedance model read it (the plant feels the true F_e).

    Attributes:
        noise_std_n: σ [N] of zero-mean white Gaussian noise per axis, per sample (0 = none).
        dropout_s: (start, end) [s] window of sensor failure, or None.
        dropout_mode: ``zero`` (reads 0 N) or ``hold`` (repeats its last good value).
    """

    noise_std_n: float = 0.0
    dropout_s: tuple[float, float] | None = None
    dropout_mode: str = "zero"


@dataclass(frozen=True)
class Payload:
    """A point mass [kg] attached at the tip at ``time_s`` [s], ``offset_m`` (3,) [m] in the ee frame.
    It changes the plant; the adaptive and PD controllers are not told (the exact controller, the upper
    bound, uses the plant's model and so sees it)."""

    mass_kg: float = 0.0
    time_s: float = 0.0
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


class PlantLike(Protocol):
    """What the loop needs of a plant (:class:`rbfcontrol.sim.plant.Plant`, or a stand-in)."""

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]: ...


def rk4_step(accel: Callable[[FloatArray, FloatArray, FloatArray], FloatArray], q: FloatArray, dq: FloatArray,
             tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
    """One classic RK4 step of ``q̈ = accel(q, q̇, τ)`` over ``h`` [s] with τ held (new arrays; the compiled plant,
    ``plant_step.cpp``, does the same operations in the same order)."""
    half = 0.5 * h
    a1 = accel(q, dq, tau)
    v2 = dq + half * a1
    a2 = accel(q + half * dq, v2, tau)
    v3 = dq + half * a2
    a3 = accel(q + half * v2, v3, tau)
    v4 = dq + h * a3
    a4 = accel(q + h * v3, v4, tau)
    s = h / 6.0
    return q + s * (dq + 2.0 * v2 + 2.0 * v3 + v4), dq + s * (a1 + 2.0 * a2 + 2.0 * a3 + a4)


class Plant:
    """Joint-space plant with the wall reaction, integrated by RK4 or semi-implicit Euler (ABA).

    Any object with ``step(q, dq, tau, h) -> (q, dq)`` can stand in for it in :func:`simulate`
    (the benchmarks put Robotics Toolbox's dynamics there). A step is one call to the compiled plant
    (:mod:`rbfcontrol.sim.engine.native_plant`: the same Pinocchio algorithms in C++, the same states to the last
    bit) where it was built and supports the arm, unless ``native`` is False; otherwise it is this class's own
    :meth:`accel` and :meth:`step`, in NumPy on Pinocchio's Python API: the reference the compiled plant is tested
    against. A change of the arm's model in place (a payload, a new gravity) rebuilds the compiled plant's copy."""

    def __init__(self, robot: Robot, wall: Wall | None, integrator: str = "rk4", *, native: bool = True,
                 friction: Friction | None = None) -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self.model, self.data, self.fid = robot.model, robot.model.createData(), robot.ee_id
        self.config = None if robot.config_is_angles else robot.config  # angles -> Pinocchio's configuration
        self.wall = wall if wall is not None and wall.stiffness_n_m > 0 else None
        self.rk4, self.integrator = integrator == "rk4", integrator
        self.friction = friction if friction is not None and not friction.none else None  #: the joints' τ_f(q̇)
        # the tip's position: a view of data.oMf[ee].translation, which computeFrameJacobian updates in place
        self._tip = self.data.oMf[self.fid].translation
        # the compiled step is this class's accel and step (a subclass that overrides them keeps its own), on a copy
        # of the model as it is now (robot.model_revision says when it changes in place: a payload, a gravity)
        own = type(self).accel is Plant.accel and type(self).step is Plant.step
        self.robot, self._revision = robot, robot.model_revision
        #: why the steps are not the compiled plant's (:mod:`rbfcontrol.sim.engine.declaration`), None while they are
        self.engine_gap: Engine | None = None
        if not native:
            self.engine_gap = Engine.fallback("option", "Plant(native=False)")
        elif integrator not in COMPILED_INTEGRATORS:
            self.engine_gap = Engine.fallback("integrator", f"{integrator!r} (the compiled plant: "
                                                            f"{', '.join(COMPILED_INTEGRATORS)})")
        elif not own:
            self.engine_gap = Engine.fallback("plant", f"{type(self).__name__} overrides Plant's step or accel")
        elif self.wall is not None and self.wall.damping_n_s_m > 0:
            self.engine_gap = Engine.fallback("wall", f"{self.wall.damping_n_s_m:g} N s/m (the compiled plant's wall "
                                                      "is eq. 25's spring)")
        else:
            self.engine_gap = gap(robot)
        self._native = NativeStep.of(robot, self.wall, integrator, self.friction) if self.engine_gap is None else None

    @property
    def native(self) -> bool:
        """Whether a step is the compiled plant's (after an in-place change of the model, the compiled plant's copy
        is rebuilt from the changed model first)."""
        if self._native is not None and self.robot.model_revision != self._revision:
            self._rebuild()
        return self._native is not None

    def verify_native(self) -> bool:
        """:attr:`native`, after comparing the model's numbers with the compiled plant's copy (a change made to
        ``robot.model`` directly, which ``model_revision`` does not count, rebuilds the copy too); a loop calls it
        before it runs."""
        if self._native is not None and model_fingerprint(self.model) != self._native.fingerprint:
            self._rebuild()
        return self.native

    def _rebuild(self) -> None:
        self._revision = self.robot.model_revision
        self._native = NativeStep.of(self.robot, self.wall, self.integrator, self.friction)
        if self._native is None:
            self.engine_gap = Engine.fallback("model", "the changed model cannot be copied into the compiled plant")

    @property
    def compiled_step(self) -> NativeStep | None:
        """The compiled plant, which a compiled loop calls itself
        (:meth:`rbfcontrol.sim.engine.fused_period.FusedPeriod.periods`), or None."""
        return self._native if self.native else None

    def accel(self, q: FloatArray, dq: FloatArray, tau: FloatArray) -> FloatArray:
        """q̈ [rad/s²] = ABA(q, q̇, τ − τ_f(q̇) − Jᵀ F_e), F_e = K_e δ n (+ B_e δ̇ n) where the tip is δ > 0 inside
        the wall, τ_f the
        joints' friction (:mod:`rbfcontrol.sim.friction`; q in joint angles [rad], mapped to Pinocchio's
        configuration for continuous joints): the joint-space dynamics ``D q̈ + C q̇ + G + τ_f = τ − Jᵀ F_e``."""
        model, data = self.model, self.data
        if self.friction is not None:
            tau = tau - self.friction.torque(dq)
        if self.config is not None:
            q = self.config(q)
        if self.wall is not None:  # one call: the kinematics, the frame's placement (data.oMf) and its J
            # eq. 22 reaction
            jac = pin.computeFrameJacobian(model, data, q, self.fid, _LWA)
            push = self.wall.push_n(self._tip, jac[:3] @ dq if self.wall.damping_n_s_m else None)  # K_e δ (eq. 25)
            if push > 0.0:  # Jᵀ (K_e δ n) = K_e δ (nᵀ J)ᵀ, summed as the compiled plant sums it
                n = self.wall.normal
                tau = tau - push * (n[0] * jac[0] + n[1] * jac[1] + n[2] * jac[2])
        return pin.aba(model, data, q, dq, tau, _ABA_CONVENTION)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """Advance (q, q̇) by ``h`` [s] with τ held: RK4, or semi-implicit Euler (q̇ += h q̈, then q += h q̇)."""
        if self._native is not None and self.native:
            return self._native.step(q, dq, tau, h)
        # eq. 22 step
        if not self.rk4:
            dq_new = dq + h * self.accel(q, dq, tau)
            return q + h * dq_new, dq_new
        return rk4_step(self.accel, q, dq, tau, h)


@dataclass(frozen=True)
class ContactStep:
    """What the wall asks of the plant step: ω = √(K_e / m_n) [rad/s] with m_n [kg] the smallest mass the tip
    shows along the wall normal on the path, and the largest step h_max = MAX_OMEGA_STEP / ω [s]."""

    tip_mass_kg: float
    omega_rad_s: float
    h_max_s: float

    def substeps(self, dt_s: float) -> int:
        """The fewest plant steps per control period ``dt_s`` [s] with h <= h_max."""
        return max(1, math.ceil(dt_s / self.h_max_s - 1e-9))


def contact_step(robot: Robot, wall: Wall | None, q_path: FloatArray) -> ContactStep | None:
    """The step the wall's stiffness needs along the joint path ``q_path`` (N, n), or None without a wall.
    The tip's mass along the normal n is ``1 / (nᵀ J D⁻¹ Jᵀ n)``, sampled at up to 200 points."""
    if wall is None or wall.stiffness_n_m <= 0:
        return None
    n = wall.normal_array
    masses = []
    for q in q_path[:: max(1, len(q_path) // 200)]:
        jac = robot.jacobian_unchecked(q)
        mass = pin.crba(robot.model, robot.data, robot.config(q))
        masses.append(1.0 / float(n @ jac @ np.linalg.solve(mass, jac.T @ n)))
    m_n = min(masses)
    omega = math.sqrt(wall.stiffness_n_m / m_n)
    return ContactStep(tip_mass_kg=m_n, omega_rad_s=omega, h_max_s=MAX_OMEGA_STEP / omega)


class ForceSensor:
    """The measured F_e: the true force with noise and dropout (:class:`SensorFaults`); the noise is drawn
    from ``default_rng(seed)``, so a run is repeatable."""

    def __init__(self, faults: SensorFaults, seed: int = 0) -> None:
        self.faults = faults
        self.rng = np.random.default_rng(seed)
        self.last = np.zeros(3)
        self.active = self.faults.noise_std_n > 0 or self.faults.dropout_s is not None

    def read(self, t_s: float, f_true: FloatArray) -> FloatArray:
        if not self.active:
            return f_true
        f = self.faults
        if f.dropout_s is not None and f.dropout_s[0] <= t_s < f.dropout_s[1]:
            return self.last.copy() if f.dropout_mode == "hold" else np.zeros(3)
        value = f_true + self.rng.normal(0.0, f.noise_std_n, 3) if f.noise_std_n > 0 else f_true
        self.last = value
        return value


def add_payload(robot: Robot, mass_kg: float, offset_m: FloatArray) -> None:
    """Attach a point mass [kg] at ``offset_m`` [m] in the end-effector frame to the body that carries it
    (the plant's model is changed in place: from now on D, C, G and ABA include it, and a compiled plant, which
    holds a copy of the model, hands its steps back to Pinocchio's Python API)."""
    frame = robot.model.frames[robot.ee_id]
    lever = frame.placement.act(np.asarray(offset_m, dtype=float))
    joint = frame.parentJoint
    robot.model.inertias[joint] = robot.model.inertias[joint] + pin.Inertia(mass_kg, lever, np.zeros((3, 3)))
    robot.model_revision += 1
