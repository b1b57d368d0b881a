"""The true plant: a Pinocchio model with joint-space and workspace dynamics (paper eqs. 1-8).

Joint space (eq. 1): ``D(q) q̈ + C(q, q̇) q̇ + G(q) = τ`` with D from CRBA, C from
``computeCoriolisMatrix`` (Christoffel-consistent, so ``Ḋ - 2C`` is skew) and G from
``computeGeneralizedGravity``. Workspace (eqs. 2-8), with x the position of the end-effector frame in
the world and J its 3×n linear Jacobian in world-aligned axes: ``ẋ = J q̇`` (2), ``ẍ = J q̈ + J̇ q̇`` (3),
``τ = Jᵀ F_x`` (4), and the workspace matrices ``D_x, C_x, G_x`` of the operational-space formulation
(:mod:`rbfcontrol.model.operational`), which for 3 joints are eqs. (6)-(8) with eq. (7) corrected
(``C_x = J⁻ᵀ (C - D J⁻¹ J̇) J⁻¹``; the printed ``D J⁻ᵀ J̇`` breaks both ``D_x ẍ + C_x ẋ = J⁻ᵀ (D q̈ + C q̇)``
and the skew symmetry of ``Ḋ_x - 2 C_x``).

Joint coordinates: one per degree of freedom (Pinocchio's nv), in [rad]. A ``continuous`` joint, which
Pinocchio represents by (cos θ, sin θ), is given and returned as its angle θ; :meth:`Robot.config` maps
the angles to Pinocchio's configuration (``pin.integrate`` from the neutral one), so nq ≠ nv never leaks
out. The workspace matrices need cond(J) within ``max_condition``: beyond it :class:`SingularityError`
is raised instead of huge numbers.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .. import files
from ..errors import PhysicallyImplausibleInertia, TooFewJointsError, UnknownNameError, URDFError
from ..validate import finite_array
from . import joint_limits
from .arm_tree import arm_chain, notes
from .dh import DHTable
from .loaders import example_robot_data_urdf, reduce
from .operational import OperationalSpace, operational_space_matrices
from .urdf_check import check_urdf, native_stderr

FloatArray = npt.NDArray[np.float64]
#: Default bound on the condition number [-] of the 3×n position Jacobian beyond which the workspace
#: matrices are refused. At 1e3 a 1 N error in F_x maps to up to 1000× amplified joint torques.
MAX_CONDITION = 1.0e3
MIN_JOINTS = 3  # a 3-D position task needs at least 3 joints
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Robot:
    """A fixed-base arm (a Pinocchio model), seen at its end-effector frame.

    Build it with :meth:`from_dh`, :meth:`from_urdf` or :meth:`from_example_robot_data`.

    Args:
        urdf_xml: URDF text, checked by :func:`rbfcontrol.model.urdf_check.check_urdf` here.
        ee_frame: name of the end-effector frame (a URDF link or joint); None: the last frame of the chain of
            revolute joints from the base (:mod:`rbfcontrol.model.arm_tree`; "ee" in a URDF with no revolute joint).
        locked_joints: joints held fixed (name: value [rad or m]) through Pinocchio's reduced model.
        lock_off_chain: also lock, at their neutral value, the joints off the chain from the base to ``ee_frame``
            (wheels, a head, a torso, a gripper, another arm: :mod:`rbfcontrol.model.arm_tree`).
        package_dirs: folders against which the URDF's ``package://`` mesh paths resolve (viewer only).
        max_condition: bound on cond(J) [-] for the workspace matrices.
        source: the URDF's origin, named in error messages.
    """

    def __init__(self, urdf_xml: str, ee_frame: str | None = None, *,
                 locked_joints: Mapping[str, float] | None = None, lock_off_chain: bool = True,
                 package_dirs: tuple[str, ...] = (), max_condition: float = MAX_CONDITION,
                 source: str = "<URDF>") -> None:
        files.check_text(urdf_xml, source=source, error=URDFError, max_bytes=files.MAX_URDF_BYTES)
        by_hand = dict(locked_joints or {})
        arm = arm_chain(urdf_xml, ee_frame, by_hand)
        self.ee_frame_chosen = arm is not None and arm.chosen
        ee_frame = ee_frame if ee_frame is not None else arm.ee_frame if arm is not None else "ee"
        #: the joints locked at their neutral value [rad or m] because they are off the arm's chain
        self.default_locked: dict[str, float] = dict(arm.locked) if arm is not None and lock_off_chain else {}
        locked = {**self.default_locked, **by_hand}
        moved = arm.moved_links if arm is not None and arm.chain and lock_off_chain else None  # else: every link moves
        check_urdf(urdf_xml, source=source, locked=locked, moved=moved)
        with native_stderr() as parser_said:
            try:
                full = pin.buildModelFromXML(urdf_xml)
            except (RuntimeError, ValueError) as err:
                failure: Exception | None = err
            else:
                failure = None
        said = [line.strip().removeprefix("Error:").strip() for line in parser_said[0].splitlines()
                if line.strip() and not line.strip().startswith("at line")]  # urdfdom's messages, not its source
        if failure is not None:  # its last messages say why it stopped
            raise URDFError(f"Pinocchio refused it ({'; '.join([str(failure), *said[-3:]])})", source=source) \
                from failure
        if said:  # urdfdom went on past an element it could not parse (e.g. a visual's empty <geometry>)
            warnings.warn(f"{source}: the URDF parser skipped what it could not read: {'; '.join(said[:2])}",
                          UserWarning, stacklevel=2)
        self.model, self.locked_ids, self.locked_q_full = reduce(full, locked, source=source)
        self.full_model = full
        names = [f.name for f in self.model.frames]
        if ee_frame not in names:  # getFrameId would return len(frames), then segfault downstream
            raise UnknownNameError("frame", ee_frame, [n for n in names if n != "universe"], source=source)
        self.urdf_xml = urdf_xml
        self.package_dirs = tuple(package_dirs)
        self.locked_joints = locked  # by hand and by default
        #: what the run says about the arm it chose (the tool frame, the joints locked by default)
        self.arm_notes: list[str] = notes(ee_frame, self.ee_frame_chosen, self.default_locked)
        self.name: str = self.model.name
        self.ee_frame = ee_frame
        # a link and a joint may share the name (getFrameId then raises): the link's (body) frame is meant
        same = [i for i, f in enumerate(self.model.frames) if f.name == ee_frame]
        self.ee_id: int = next((i for i in same if self.model.frames[i].type == pin.FrameType.BODY), same[0])
        self.max_condition = float(max_condition)
        self.data: pin.Data = self.model.createData()
        self.model_revision = 0  # counts the model's in-place changes (sim.plant.add_payload), for its copies
        self.n: int = self.model.nv
        self.joint_names: list[str] = list(self.model.names)[1:]
        self._neutral = pin.neutral(self.model)
        #: True when Pinocchio's configuration is the joint angles themselves (no continuous joint)
        self.config_is_angles = bool(self.model.nq == self.n and not np.any(self._neutral))
        self.q_lower_rad, self.q_upper_rad = joint_limits.angle_limits(self.model)
        #: per degree of freedom, what set its limits (a URDF joint; a DH table's key: :meth:`from_dh`)
        self.limit_sources: list[str] = joint_limits.urdf_limit_sources(self.model, source)
        self.gravity_m_s2 = np.array(self.model.gravity.linear, dtype=float)
        self._check_mass_matrix(source)

    # construction
    @classmethod
    def from_urdf(cls, path_or_xml: str | Path, ee_frame: str | None = None, *,
                  locked_joints: Mapping[str, float] | None = None, package_dirs: tuple[str, ...] = (),
                  max_condition: float = MAX_CONDITION) -> Robot:
        """From a URDF file path or URDF text (``package_dirs`` default to the file's folder)."""
        text = str(path_or_xml).lstrip("\ufeff")  # a byte-order mark left by a reader that kept it
        if text.lstrip().startswith("<"):
            return cls(text, ee_frame, locked_joints=locked_joints, package_dirs=package_dirs,
                       max_condition=max_condition, source="<URDF text>")
        path = Path(path_or_xml)
        return cls(_read(path), ee_frame, locked_joints=locked_joints,
                   package_dirs=package_dirs or (str(files.resolved(path).parent),), max_condition=max_condition,
                   source=files.describe(path))

    @classmethod
    def from_example_robot_data(cls, name: str, ee_frame: str | None = None, *,
                                locked_joints: Mapping[str, float] | None = None,
                                max_condition: float = MAX_CONDITION) -> Robot:
        """example-robot-data's robot ``name`` (its URDF, published inertias and meshes); one with a floating base
        (a free flyer: legs, a humanoid) on a fixed one, as every URDF: its root link at the world's origin."""
        found = example_robot_data_urdf(name)
        source = f"example-robot-data {name!r} ({found.path})"
        robot = cls(_read(found.path), ee_frame, locked_joints=locked_joints,
                    package_dirs=found.package_dirs, max_condition=max_condition, source=source)
        if found.free_flyer:
            robot.arm_notes.append("its floating base is held fixed: the root link at the world's origin")
        return robot

    @classmethod
    def from_dh(cls, table: DHTable, *, max_condition: float = MAX_CONDITION) -> Robot:
        """From a DH table, through its generated URDF (cached: :mod:`rbfcontrol.model.urdf_cache`); gravity
        from the table."""
        from .urdf_cache import cached_dh_urdf

        with warnings.catch_warnings():  # the table has warned already when it was loaded
            warnings.simplefilter("ignore", PhysicallyImplausibleInertia)
            robot = cls(cached_dh_urdf(table), "ee", source=f"DH table '{table.name}'", max_condition=max_condition)
        robot.set_gravity(table.gravity_m_s2)
        robot.limit_sources = joint_limits.dh_limit_sources(table)
        return robot

    def limit_violations(self, q_rad: FloatArray, tol_rad: float = 1e-9) -> list[str]:
        """One line per joint of ``q_rad`` outside its limits (:mod:`.joint_limits`, :attr:`limit_sources`)."""
        return joint_limits.limit_violations(q_rad, self.q_lower_rad, self.q_upper_rad,
                                             joint_limits.dof_joint_names(self.model), self.limit_sources, tol_rad)

    def require_task_joints(self) -> None:
        """Refuse an arm with fewer than 3 joints for the workspace (3-D position) task."""
        if self.n < MIN_JOINTS:
            raise TooFewJointsError(f"{self.name!r} has {self.n} moving joint(s); the workspace controllers' 3-D "
                                    f"position task needs at least {MIN_JOINTS}")

    def geometry(self, kind: str = "visual") -> pin.GeometryModel:
        """The URDF's visual (or ``collision``) geometry on this model (the locked joints' links placed at
        their values), meshes resolved against ``package_dirs``; for the viewer."""
        geometry_type = pin.GeometryType.COLLISION if kind == "collision" else pin.GeometryType.VISUAL
        try:
            geom = pin.buildGeomFromUrdfString(self.full_model, self.urdf_xml, geometry_type,
                                               package_dirs=list(self.package_dirs))
        except (RuntimeError, ValueError) as err:
            raise URDFError(f"its {kind} geometry cannot be loaded ({err})", source=self.name) from err
        if not self.locked_ids:
            return geom
        return pin.buildReducedModel(self.full_model, geom, self.locked_ids, self.locked_q_full)[1]

    def copy(self) -> Robot:
        """The same arm as an object of its own: its Pinocchio model copied, its own data, so that a change of one
        (a payload, a gravity) or a computation on one (on another thread: a batch's episodes) leaves the other as
        it was. The URDF is not read again."""
        other = copy.copy(self)
        other.model = self.model.copy()
        other.data = other.model.createData()
        other.gravity_m_s2 = self.gravity_m_s2.copy()
        other.model_revision = 0
        return other

    def set_gravity(self, gravity_m_s2: npt.ArrayLike) -> None:
        """Set the gravity vector [m/s²] in the world frame."""
        self.model.gravity.linear = g = finite_array("gravity", gravity_m_s2, (3,))
        self.gravity_m_s2 = g.copy()
        self.model_revision += 1  # a compiled plant holds a copy of the old gravity

    def _check_mass_matrix(self, source: str) -> None:
        mass_matrix = pin.crba(self.model, self.data, self._neutral)
        eig = np.linalg.eigvalsh(mass_matrix)
        if eig[0] <= 1e-12 * max(1.0, float(eig[-1])):
            raise URDFError(
                f"joint-space mass matrix is singular at q = 0 (smallest eigenvalue {eig[0]:.3g}): "
                "some moving link has neither mass nor inertia", source=source)

    # checks of Python arguments (NaN passes silently through Pinocchio)
    def _q(self, q: npt.ArrayLike, name: str = "q") -> FloatArray:
        return finite_array(name, q, (self.n,))

    def config(self, q_rad: FloatArray) -> FloatArray:
        """Pinocchio's configuration (nq,) for the joint angles ``q_rad`` (n,) [rad] (the angles themselves
        unless a joint is continuous)."""
        if self.config_is_angles:
            return q_rad
        return np.asarray(pin.integrate(self.model, self._neutral, q_rad))

    # kinematics
    def position(self, q: npt.ArrayLike) -> FloatArray:
        """World position [m] of the end-effector frame (3,)."""
        return self.position_unchecked(self._q(q))

    def jacobian(self, q: npt.ArrayLike) -> FloatArray:
        """Linear Jacobian of the end-effector position in world axes, J = ∂x/∂q (3×n) [m/rad]."""
        return self.jacobian_unchecked(self._q(q))

    def jacobian_dot(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> FloatArray:
        """Time derivative J̇(q, q̇) of :meth:`jacobian` (3×n) [m/(rad s)]."""
        q, dq = self._q(q), self._q(dq, "dq")
        pin.computeJointJacobiansTimeVariation(self.model, self.data, self.config(q), dq)
        pin.updateFramePlacement(self.model, self.data, self.ee_id)
        return np.array(pin.getFrameJacobianTimeVariation(self.model, self.data, self.ee_id, _LWA)[:3])

    def position_unchecked(self, q: FloatArray) -> FloatArray:
        pin.forwardKinematics(self.model, self.data, self.config(q))
        return np.array(pin.updateFramePlacement(self.model, self.data, self.ee_id).translation)

    def jacobian_unchecked(self, q: FloatArray) -> FloatArray:
        return np.array(pin.computeFrameJacobian(self.model, self.data, self.config(q), self.ee_id, _LWA)[:3])

    def position_and_jacobian_unchecked(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """x [m] (3,) and J [m/rad] (3×n) from one Pinocchio call (its kinematics also place the frame)."""
        jac = np.array(pin.computeFrameJacobian(self.model, self.data, self.config(q), self.ee_id, _LWA)[:3])
        return self.data.oMf[self.ee_id].translation.copy(), jac

    def condition_number(self, q: npt.ArrayLike) -> float:
        """Condition number [-] of J(q) (ratio of its largest to smallest singular value)."""
        return float(np.linalg.cond(self.jacobian(q)))

    # dynamics
    def mass_matrix_unchecked(self, q: FloatArray) -> FloatArray:
        """D(q) [kg m²] (n×n) for checked joint angles."""
        return np.array(pin.crba(self.model, self.data, self.config(q)))

    def joint_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(D, C, G)`` of eq. (1): inertia [kg m²] (n×n), Coriolis [kg m²/s] (n×n), gravity [N m] (n,)."""
        q, dq = self._q(q), self._q(dq, "dq")
        qc = self.config(q)
        mass = np.array(pin.crba(self.model, self.data, qc))  # full symmetric matrix in Python (pin >= 3)
        coriolis = np.array(pin.computeCoriolisMatrix(self.model, self.data, qc, dq))
        gravity = np.array(pin.computeGeneralizedGravity(self.model, self.data, qc))
        return mass, coriolis, gravity

    def forward_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike) -> FloatArray:
        """Joint accelerations q̈ [rad/s²] from torques τ [N m] (ABA)."""
        q, dq, tau = self._q(q), self._q(dq, "dq"), self._q(tau, "tau")
        return np.array(pin.aba(self.model, self.data, self.config(q), dq, tau))

    def workspace_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(D_x, C_x, G_x)``: [kg] (3×3), [kg/s] (3×3), [N] (3,); eqs. (6)-(8), eq. (7) corrected, for 3
        joints, and Khatib's Λ_x, μ_x, p_x for more (:mod:`rbfcontrol.model.operational`).

        Raises:
            TooFewJointsError: the arm has fewer than 3 joints.
            SingularityError: cond(J) > ``max_condition``.
        """
        ops = self.operational_space(q, dq)
        return ops.lam, ops.mu, ops.p

    def operational_space(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> OperationalSpace:
        """Λ_x, μ_x, p_x and the dynamically consistent inverse J̄ (n×3) at (q, q̇).

        Raises:
            TooFewJointsError: the arm has fewer than 3 joints (J D⁻¹ Jᵀ is then singular everywhere).
            SingularityError: cond(J) > ``max_condition``.
        """
        self.require_task_joints()
        q, dq = self._q(q), self._q(dq, "dq")
        return self.operational_space_unchecked(q, dq, self.jacobian_unchecked(q))

    def operational_space_unchecked(self, q: FloatArray, dq: FloatArray, jac: FloatArray) -> OperationalSpace:
        """:meth:`operational_space` for checked arrays and a J (3×n) already computed at ``q`` (the 1 kHz loop
        has it from its measurement)."""
        mass, coriolis, gravity, jac_dot = self.joint_dynamics_unchecked(q, dq)
        return operational_space_matrices(mass, coriolis, gravity, jac, jac_dot[:3], self.max_condition)

    def joint_dynamics_unchecked(self, q: FloatArray, dq: FloatArray
                                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """D [kg m²] (n×n, the full matrix), C (n×n), G [N m] (n,) and the tip's J̇ (6×n, LOCAL_WORLD_ALIGNED) at
        (q [rad], q̇ [rad/s]), from Pinocchio's crba, computeCoriolisMatrix, computeGeneralizedGravity and
        getFrameJacobianTimeVariation."""
        model, data = self.model, self.data
        qc = self.config(q)
        mass = np.array(pin.crba(model, data, qc))
        coriolis = pin.computeCoriolisMatrix(model, data, qc, dq)
        gravity = np.array(pin.computeGeneralizedGravity(model, data, qc))
        pin.computeJointJacobiansTimeVariation(model, data, qc, dq)
        return mass, coriolis, gravity, pin.getFrameJacobianTimeVariation(model, data, self.ee_id, _LWA)


def _read(path: Path) -> str:
    """The text of a URDF file (through the package's one way in for files)."""
    return files.read_text(path, error=URDFError, max_bytes=files.MAX_URDF_BYTES, what="URDF file")
