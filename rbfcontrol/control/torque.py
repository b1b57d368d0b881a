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

Where the law is one the compiled step implements (:func:`law_gap`: pd, exact, nominal and rbf with any of its
adaptive laws, eq. 23 alone, ``composite`` or ``rls``, and any of its options, the posture task; parametric with
those laws and every option but its projection, in the simulator's fused period alone, which calls the C++ model's
regressor: here its step is the reference's, ``compiled_step`` False), a step is one compiled call
(:func:`rbfcontrol.control.torque_step.task_step`) on the controller's buffer. For pd and rbf it allocates nothing,
given the measurement's J and x (a robot's driver gives both; without them one Pinocchio call computes them, and
allocates the J it returns); exact, nominal and the posture task read D, C, G and J̇ from
Pinocchio's Python API first, which allocates what it returns. Its outputs (``x``, ``x_d``, ``f_x``, ``tau``) are
views of that buffer, overwritten by the next step. A controller or an adaptive law class of one's own takes the
reference step, the same kernels called from Python; ``compiled=False`` asks for it.

Nothing here knows the simulator: :class:`rbfcontrol.sim.loop.ClosedLoop` steps one of these against its plant,
and ``examples/07_joint_torque_controller.py`` steps one against a plant on the wall clock at 1 kHz. The loop
steps any other :class:`JointTorqueController` too (a joint-space law: a PD with gravity compensation,
``tests/test_torque.py``), on the reference path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..model.operational import OperationalSpace, check_jacobian, operational_space_matrices
from ..model.robot import Robot
from . import step_layout as at
from .controllers import (
    Controller,
    ExactController,
    Measurement,
    NominalController,
    PDController,
    RBFAdaptiveController,
)
from .impedance import ImpedanceModel
from .laws import CompositeLaw, Law, RLSLaw
from .parametric import ParametricController
from .posture import PostureTask

FloatArray = npt.NDArray[np.float64]
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

#: What the compiled step implements (rbfcontrol.sim.engine.declaration lists it with the rest of the engine):
#: the force laws, with every adaptation option of rbf and the posture task, and an rbf law's adaptive laws
CONTROLLERS = ("pd", "exact", "nominal", "rbf", "parametric")
LAWS = ("tracking", "composite", "rls")
_LAW_CLASSES = (Law, CompositeLaw, RLSLaw)


def law_gap(law: Controller) -> tuple[str, str] | None:
    """Why the compiled step cannot run the force law ``law``, as (engine feature, detail), or None where it can."""
    if type(law) is ParametricController and law.projection:
        return "theta_projection", "the projection onto physical parameters runs on the reference path (NumPy)"
    if type(law) not in (PDController, ExactController, NominalController, RBFAdaptiveController,
                         ParametricController):
        return "controller_object", f"{type(law).__name__} runs its own Python"
    if isinstance(law, RBFAdaptiveController) and type(law.law) not in _LAW_CLASSES:
        return "law", f"{type(law.law).__name__} runs its own Python (the compiled engine: {', '.join(LAWS)})"
    return None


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
        compiled: take the compiled step where it implements the law (module docstring); False: the reference
            step always.

    ``compiled`` says which step it takes. After a step, ``x``, ``dx``, ``x_d``, ``f_x`` and ``tau`` hold its
    values, ``true`` the model's (D_x, C_x, G_x) where it computed them, and ``weight_norm`` the norm of an
    adaptive law's weights before they advanced (NaN for a law that learns nothing): the simulator logs them.
    """

    def __init__(self, robot: Robot, law: Controller, impedance: ImpedanceModel, reference: SampledPath,
                 dt_s: float, x_d0_m: FloatArray, dx_d0_m_s: FloatArray, *, posture: PostureTask | None = None,
                 compiled: bool = True) -> None:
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
        self.compiled = compiled and law_gap(law) is None
        #: whether :meth:`step` is the compiled call: parametric's needs the C++ model's regressor, which the
        #: simulator's fused period calls (its step here is the reference's)
        self.compiled_step = self.compiled and not isinstance(law, ParametricController)
        #: the compiled step's buffer (:mod:`.step_layout`), which the simulator's fused period shares; None on the
        #: reference step
        self.layout: at.StepBuffer | None = None
        if self.compiled:
            self._compiled_buffers(x_d0_m)

    def _compiled_buffers(self, x_d0_m: FloatArray) -> None:
        """Lay out the compiled step's buffer, and make the state and outputs views of it."""
        from .torque_step import task_step  # the kernels load with the first controller, not with the package

        law, n = self.law, self.robot.n
        self.layout = layout = at.lay_out_law(law, n, self.dt, (self.inv_m, self.b_m, self.k_m),
                                              self.robot.max_condition, self.posture)
        view = layout.view
        view("phi").reshape(2, 2)[:], view("gam")[:] = self.phi, self.gam
        self.phi, self.gam = view("phi").reshape(2, 2), view("gam")
        view("eps").reshape(2, 3)[:] = self.eps
        self.eps = view("eps").reshape(2, 3)
        self.x, self.dx, self.f_x, self.tau = view("x"), view("dx"), view("f_x"), view("tau")
        self.x_d, self.dx_d, self.ddx_d = view("x_d"), view("dx_d"), view("ddx_d")
        self.x_d[:] = x_d0_m
        if self.needs_model:  # the model's Λ_x, μ_x, p_x of each step, which the simulator logs
            self.true = (layout.matrix("lam", 3), layout.matrix("mu", 3), view("p"))
        self.ref = np.ascontiguousarray(np.hstack((self.ref_x, self.ref_v, self.ref_a)))  # (steps + 1, 9)
        if isinstance(law, RBFAdaptiveController):
            net = law.networks
            layer_q, layer_c = net.d.layer, net.c.layer
            learned = law.learned_matrices()
            assert learned is not None
            self.flat, self.rates = net.flat, np.zeros_like(net.flat)  #: the weights and their rates (eq. 23)
            cov = getattr(law.law, "covariance", np.zeros((0, 0)))  # the rls law's P, which both steps update
            layers = (layer_q.centres, layer_q.neg_half_inv_b2, layer_c.centres, layer_c.neg_half_inv_b2)
            c_form = 0 if net.c_form == "z" else 1
        elif isinstance(law, ParametricController):  # θ̂, its rate and rls's P, which the fused period updates in place
            self.flat, self.rates, cov = law.theta, law.rate, law.covariance
            learned = (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
            layers, c_form = (np.zeros((0, n)), np.zeros(0), np.zeros((0, 2 * n)), np.zeros(0)), 0
        else:  # no networks: empty arrays in their place
            self.flat, self.rates, cov = np.zeros(0), np.zeros(0), np.zeros((0, 0))
            learned = (np.zeros((3, 3)), np.zeros((3, 3)), np.zeros(3))
            layers, c_form = (np.zeros((0, n)), np.zeros(0), np.zeros((0, 2 * n)), np.zeros(0)), 0
        self._task_step = task_step
        self._step_args = (layout.buf, layout.ix)
        #: the step's arguments after q, q̇, J, x and F_e (the fused period passes them too)
        self.net_args = (self.ref, *layers, self.flat, self.rates, cov, *learned, c_form)

    def check_singularity(self, jac: FloatArray) -> None:
        """Where the compiled step's cheap singularity bound failed: the reference step's own check (raises
        :class:`~rbfcontrol.errors.SingularityError`, or passes), on the J (3×n or 6×n) and the model in the
        buffer."""
        lay, robot = self.layout, self.robot
        assert lay is not None
        if not self.needs_model:
            check_jacobian(jac[:3], robot.max_condition)
            return
        n = robot.n
        operational_space_matrices(lay.matrix("mass", n), lay.matrix("coriolis", n), lay.view("gravity"), jac[:3],
                                   lay.matrix("jac_dot", 6)[:3], robot.max_condition)

    def _model_into_buffer(self, q: FloatArray, dq: FloatArray) -> None:
        """D, C, G and the tip's J̇ at (q, q̇) from Pinocchio's Python API into the compiled step's buffer (exact, the
        posture task)."""
        lay, n = self.layout, self.robot.n
        assert lay is not None
        mass, coriolis, gravity, jac_dot = self.robot.joint_dynamics_unchecked(q, dq)
        lay.matrix("mass", n)[:], lay.matrix("coriolis", n)[:] = mass, coriolis
        lay.view("gravity")[:], lay.matrix("jac_dot", 6)[:] = gravity, jac_dot

    def _kinematics(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The tip's J (3×n) and x [m] at q: one call, the kinematics, the frame's placement and its J."""
        robot = self.robot
        jac = pin.computeFrameJacobian(robot.model, robot.data, q if self._config is None else self._config(q),
                                       robot.ee_id, _LWA)[:3]
        return jac, self._tip

    def step(self, meas: JointMeasurement) -> FloatArray:
        """Period ``self.k`` (module docstring): τ [N m] (n,) to hold until the next step (on the compiled step, a
        view of its buffer). Raises :class:`~rbfcontrol.errors.SingularityError` where cond(J) exceeds the robot's
        ``max_condition``."""
        if self.compiled_step:
            return self._compiled_step(meas)
        q, dq, f_e, robot = meas.q_rad, meas.dq_rad_s, meas.f_e_n, self.robot
        jac, x = meas.jacobian, meas.x_m
        if jac is None or x is None:
            jac, tip = self._kinematics(q)
            x = tip.copy()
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

    def _compiled_step(self, meas: JointMeasurement) -> FloatArray:
        """:meth:`step` in one compiled call (:func:`rbfcontrol.control.torque_step.task_step`)."""
        q, dq, jac, x = meas.q_rad, meas.dq_rad_s, meas.jacobian, meas.x_m
        if jac is None or x is None:
            jac, x = self._kinematics(q)
        k = self.k
        if k >= self.ref.shape[0]:  # the kernel does not check its indices
            raise IndexError(f"step {k}: the reference is sampled for {self.ref.shape[0]} steps")
        if self.needs_model:
            self._model_into_buffer(q, dq)
        buf, ix = self._step_args
        buf[at.P_MAX_COND] = self.robot.max_condition  # read at each step, as the reference step does
        buf[at.P_T] = meas.t_s
        if self._task_step(k, 0, buf, ix, q, dq, jac, x, meas.f_e_n, *self.net_args) == at.SINGULAR_BOUND:
            self.check_singularity(jac)  # the cheap bound failed: the reference's check decides
            self._task_step(k, 1, buf, ix, q, dq, jac, x, meas.f_e_n, *self.net_args)
        self.weight_norm = float(buf[at.P_WEIGHT_NORM]) if self.flat.size else float("nan")
        self.k = k + 1
        return self.tau
