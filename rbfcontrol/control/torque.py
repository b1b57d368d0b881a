"""Joint-torque controllers: ``step(measurement) -> τ``, callable from any loop, the simulator's or a robot's.

:class:`TaskSpaceTorque` is the paper's controller in that form: a task-space force law (a
:class:`~rbfcontrol.control.controllers.Controller`: ``pd``, ``exact``, ``rbf``) behind the impedance model,
with the joint torque it asks for. Each :meth:`TaskSpaceTorque.step`, at t_k = k dt:

1. x from the forward kinematics, ẋ = J q̇ (eq. 2), at the measured q, q̇;
2. the impedance model (eq. 16): x_d, ẋ_d, ẍ_d from x_c(t_k) and the measured F_e;
3. the force law, eq. (21) → F_x, and ``τ = Jᵀ F_x`` (eq. 4), plus on a redundant arm the posture task through
   the null space, ``τ = Jᵀ F_x + Nᵀ τ₀`` (:mod:`.posture`);
4. the impedance state and the force law's own state (the adaptive weights, eq. 23) advance by dt: the next
   step is period k + 1.

Nothing here knows the simulator: :class:`rbfcontrol.sim.loop.ClosedLoop` steps one of these against its plant,
and ``examples/07_joint_torque_controller.py`` steps one against a plant on the wall clock at 1 kHz.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.operational import OperationalSpace, check_jacobian
from ..model.robot import Robot
from .controllers import Controller, Measurement, RBFAdaptiveController
from .impedance import ImpedanceModel
from .posture import PostureTask

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class JointMeasurement:
    """What a joint-torque controller reads at a sampling instant.

    Attributes:
        t_s: time [s].
        q_rad, dq_rad_s: joint angles [rad] and rates [rad/s] (n,).
        f_e_n: the measured contact force F_e [N] (3,), robot on environment.
        jacobian: the tip's J (3×n) at q, when the caller has it already (the simulator computes it for the
            wall), else None: the controller computes it. ``x_m`` [m] (3,) is the tip position beside it.
    """

    t_s: float
    q_rad: FloatArray
    dq_rad_s: FloatArray
    f_e_n: FloatArray
    jacobian: FloatArray | None = None
    x_m: FloatArray | None = None


class JointTorqueController(Protocol):
    """A controller of joint torques: ``step`` reads one measurement and returns τ [N m] (n,) to hold over the
    period, its own states advanced by it."""

    def step(self, meas: JointMeasurement) -> FloatArray: ...


class SampledPath(Protocol):
    """The reference x_c [m], ẋ_c [m/s], ẍ_c [m/s²] at t_k = k dt, (steps + 1, 3) each
    (:class:`rbfcontrol.sim.loop.SampledReference`)."""

    @property
    def x_m(self) -> FloatArray: ...
    @property
    def dx_m_s(self) -> FloatArray: ...
    @property
    def ddx_m_s2(self) -> FloatArray: ...


class TaskSpaceTorque:
    """A task-space force law as a joint-torque controller (module docstring).

    Args:
        robot: the controller's model of the arm (J, x; and for ``exact`` or the posture task, D_x, C_x, G_x).
        law: the force law of eq. (21).
        impedance: the impedance model of eq. (16), discretized exactly over ``dt_s``.
        reference: x_c sampled at every control instant.
        dt_s: the control period [s].
        x_d0_m, dx_d0_m_s: the impedance trajectory at t = 0 [m], [m/s] (3,).
        posture: the posture task of a redundant arm (n > 3), or None.

    After a step, ``x``, ``dx``, ``x_d``, ``f_x`` and ``tau`` hold its values, ``true`` the model's
    (D_x, C_x, G_x) where it computed them, and ``weight_norm`` the norm of an adaptive law's weights before
    they advanced (NaN for a law that learns nothing): the simulator logs them.
    """

    def __init__(self, robot: Robot, law: Controller, impedance: ImpedanceModel, reference: SampledPath,
                 dt_s: float, x_d0_m: FloatArray, dx_d0_m_s: FloatArray, *, posture: PostureTask | None = None
                 ) -> None:
        from ..model.kernels import joint_torque, task_velocity
        from . import kernels  # the kernels load with the first controller, not with the package

        self._outputs, self._advance = kernels.impedance_outputs, kernels.impedance_advance
        self._task_velocity, self._joint_torque = task_velocity, joint_torque
        self.robot, self.law, self.dt = robot, law, dt_s
        self.posture = posture if robot.n > 3 else None  # n = 3: Nᵀ = 0, no null space
        self.needs_model = law.needs_true_matrices or self.posture is not None
        self._config = None if robot.config_is_angles else robot.config  # angles -> Pinocchio's configuration
        self._tip = robot.data.oMf[robot.ee_id].translation  # a view, which computeFrameJacobian updates
        self.ref_x, self.ref_v, self.ref_a = reference.x_m, reference.dx_m_s, reference.ddx_m_s2
        # eq. (16) exactly discretized in the offset ε = x_c − x_d (ImpedanceModel.discretize)
        self.phi, self.gam = impedance.discretize(dt_s)
        self.eps = np.vstack((self.ref_x[0] - x_d0_m, self.ref_v[0] - dx_d0_m_s))  # (2, 3): ε and ε̇ per axis
        self._eps_next = np.empty((2, 3))  # the next period's, swapped with eps when it advances
        self.inv_m, self.b_m, self.k_m = 1.0 / impedance.mass_kg, impedance.damping_n_s_m, impedance.stiffness_n_m
        self.k = 0  #: the period the next step is
        self.x, self.dx = np.zeros(3), np.zeros(3)
        self.x_d, self.dx_d, self.ddx_d = np.array(x_d0_m, dtype=float), np.zeros(3), np.zeros(3)
        self.f_x, self.tau = np.zeros(3), np.zeros(robot.n)
        self.true: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self.weight_norm = float("nan")

    def step(self, meas: JointMeasurement) -> FloatArray:
        """Period ``self.k`` (module docstring): τ [N m] (n,) to hold until the next step. Raises
        :class:`~rbfcontrol.errors.SingularityError` where cond(J) exceeds the robot's ``max_condition``."""
        q, dq, f_e, robot = meas.q_rad, meas.dq_rad_s, meas.f_e_n, self.robot
        jac, x = meas.jacobian, meas.x_m
        if jac is None or x is None:  # one call: the kinematics, the frame's placement and its J
            jac = pin.computeFrameJacobian(robot.model, robot.data, q if self._config is None else self._config(q),
                                           robot.ee_id, _LWA)[:3]
            x = self._tip.copy()
        dx = np.empty(3)
        self._task_velocity(jac, dq, dx)  # eq. (2)
        k = self.k
        x_d, dx_d, ddx_d = np.empty(3), np.empty(3), np.empty(3)
        # eq. (16): M (ẍ_c - ẍ_d) = F_e - B (ẋ_c - ẋ_d) - K (x_c - x_d)
        self._outputs(self.ref_x[k], self.ref_v[k], self.ref_a[k], self.eps, f_e, self.inv_m, self.b_m, self.k_m,
                      x_d, dx_d, ddx_d)
        ops: OperationalSpace | None = None
        true = None
        if self.needs_model:
            ops = robot.operational_space_unchecked(q, dq, jac)
            true = (ops.lam, ops.mu, ops.p)
        else:
            check_jacobian(jac, robot.max_condition)  # the singularity guard alone
        law = self.law
        f_x = law.force(Measurement(t_s=meas.t_s, q_rad=q, dq_rad_s=dq, x_m=x, dx_m_s=dx, f_e_n=f_e,
                                    true_matrices=true), x_d, dx_d, ddx_d)
        tau = np.empty(robot.n)
        self._joint_torque(jac, f_x, tau)  # eq. (4)
        if self.posture is not None and ops is not None:
            tau = self.posture.joint_torque(jac, tau, q, dq, ops)
        self.x, self.dx, self.x_d, self.dx_d, self.ddx_d, self.f_x, self.tau, self.true = \
            x, dx, x_d, dx_d, ddx_d, f_x, tau, true
        if isinstance(law, RBFAdaptiveController):
            self.weight_norm = law.weight_norm()
        # the period's end: ε, ε̇ and the law's states (the weights, eq. 23) advance by dt under the held F_e
        self._advance(self.phi, self.gam, self.eps, f_e, self._eps_next)
        self.eps, self._eps_next = self._eps_next, self.eps
        law.advance(self.dt)
        self.k = k + 1
        return tau
