"""The true plant: a Pinocchio model with joint-space and workspace dynamics (paper eqs. 1-8).

Joint space (eq. 1): ``D(q) q̈ + C(q, q̇) q̇ + G(q) = τ`` with D from CRBA, C from
``computeCoriolisMatrix`` (Christoffel-consistent, so ``Ḋ - 2C`` is skew) and G from
``computeGeneralizedGravity``. Workspace (eqs. 2-8), with x the position of the ``ee`` frame in the
world and J its 3×n linear Jacobian in world-aligned axes:

- ``ẋ = J q̇`` (2), ``ẍ = J q̈ + J̇ q̇`` (3), ``τ = Jᵀ F_x`` (4);
- ``D_x = J⁻ᵀ D J⁻¹`` (6);
- ``C_x = J⁻ᵀ (C - D J⁻¹ J̇) J⁻¹`` (7, *corrected*: the paper prints ``D J⁻ᵀ J̇``, with which neither
  ``D_x ẍ + C_x ẋ = J⁻ᵀ (D q̈ + C q̇)`` nor the skew symmetry of ``Ḋ_x - 2 C_x`` holds; NOTES.md);
- ``G_x = J⁻ᵀ G`` (8).

The workspace matrices need a square J (3 joints) away from singularities: above
``max_condition`` (condition number of J) :class:`SingularityError` is raised instead of huge numbers.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from .. import files
from ..errors import NotSquareError, PhysicallyImplausibleInertia, SingularityError, UnknownNameError, URDFError
from ..validate import finite_array
from .dh import DHTable
from .kernels import workspace_matrices_3x3
from .urdf import dh_to_urdf
from .urdf_check import check_urdf

FloatArray = npt.NDArray[np.float64]
#: Default bound on the condition number [-] of the 3×3 position Jacobian beyond which the workspace
#: matrices are refused. At 1e3 a 1 N error in F_x maps to up to 1000× amplified joint torques.
MAX_CONDITION = 1.0e3
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class Robot:
    """A fixed-base arm of revolute joints (Pinocchio), seen at its end-effector frame.

    Args:
        urdf_xml: URDF text, already checked by :func:`rbfcontrol.model.urdf_check.check_urdf`.
        ee_frame: name of the end-effector frame (a URDF link or joint).
        max_condition: bound on cond(J) [-] for the workspace matrices.
    """

    def __init__(self, urdf_xml: str, ee_frame: str = "ee", *, max_condition: float = MAX_CONDITION,
                 source: str = "<URDF>") -> None:
        files.check_text(urdf_xml, source=source, error=URDFError, max_bytes=files.MAX_URDF_BYTES)
        check_urdf(urdf_xml, source=source)
        with _native_stderr() as parser_said:
            try:
                self.model: pin.Model = pin.buildModelFromXML(urdf_xml)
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
        names = [f.name for f in self.model.frames]
        if ee_frame not in names:  # getFrameId would return len(frames), then segfault downstream
            raise UnknownNameError("frame", ee_frame, [n for n in names if n != "universe"], source=source)
        self.urdf_xml = urdf_xml
        self.name: str = self.model.name
        self.ee_frame = ee_frame
        # a link and a joint may share the name (getFrameId then raises): the link's (body) frame is meant
        same = [i for i, f in enumerate(self.model.frames) if f.name == ee_frame]
        self.ee_id: int = next((i for i in same if self.model.frames[i].type == pin.FrameType.BODY), same[0])
        self.max_condition = float(max_condition)
        self.data: pin.Data = self.model.createData()
        self.n: int = self.model.nv
        self.q_lower_rad = np.array(self.model.lowerPositionLimit, dtype=float)
        self.q_upper_rad = np.array(self.model.upperPositionLimit, dtype=float)
        self.gravity_m_s2 = np.array(self.model.gravity.linear, dtype=float)
        self._check_mass_matrix(source)

    # construction
    @classmethod
    def from_urdf(cls, path_or_xml: str | Path, ee_frame: str = "ee", **kwargs: float) -> Robot:
        """From a URDF file path or URDF text."""
        text = str(path_or_xml).lstrip("\ufeff")  # a byte-order mark left by a reader that kept it
        if text.lstrip().startswith("<"):
            return cls(text, ee_frame, source="<URDF text>", **kwargs)
        xml = files.read_text(path_or_xml, error=URDFError, max_bytes=files.MAX_URDF_BYTES, what="URDF file")
        return cls(xml, ee_frame, source=files.describe(path_or_xml), **kwargs)

    @classmethod
    def from_dh(cls, table: DHTable, **kwargs: float) -> Robot:
        """From a DH table, through its generated URDF; gravity from the table."""
        with warnings.catch_warnings():  # the table has warned already when it was loaded
            warnings.simplefilter("ignore", PhysicallyImplausibleInertia)
            robot = cls(dh_to_urdf(table), "ee", source=f"DH table '{table.name}'", **kwargs)
        robot.set_gravity(table.gravity_m_s2)
        return robot

    def set_gravity(self, gravity_m_s2: npt.ArrayLike) -> None:
        """Set the gravity vector [m/s²] in the world frame."""
        g = finite_array("gravity", gravity_m_s2, (3,))
        self.model.gravity.linear = g
        self.gravity_m_s2 = g.copy()

    def _check_mass_matrix(self, source: str) -> None:
        q = pin.neutral(self.model)
        mass_matrix = pin.crba(self.model, self.data, q)
        eig = np.linalg.eigvalsh(mass_matrix)
        if self.n and eig[0] <= 1e-12 * max(1.0, float(eig[-1])):
            raise URDFError(
                f"joint-space mass matrix is singular at q = 0 (smallest eigenvalue {eig[0]:.3g}): "
                "some moving link has neither mass nor inertia", source=source)

    # checks of Python arguments (NaN passes silently through Pinocchio)
    def _q(self, q: npt.ArrayLike, name: str = "q") -> FloatArray:
        return finite_array(name, q, (self.n,))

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
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q, dq)
        pin.updateFramePlacement(self.model, self.data, self.ee_id)
        return np.array(pin.getFrameJacobianTimeVariation(self.model, self.data, self.ee_id, _LWA)[:3])

    def position_unchecked(self, q: FloatArray) -> FloatArray:
        pin.forwardKinematics(self.model, self.data, q)
        return np.array(pin.updateFramePlacement(self.model, self.data, self.ee_id).translation)

    def jacobian_unchecked(self, q: FloatArray) -> FloatArray:
        return np.array(pin.computeFrameJacobian(self.model, self.data, q, self.ee_id, _LWA)[:3])

    def condition_number(self, q: npt.ArrayLike) -> float:
        """Condition number [-] of J(q) (ratio of its largest to smallest singular value)."""
        return float(np.linalg.cond(self.jacobian(q)))

    # dynamics
    def joint_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(D, C, G)`` of eq. (1): inertia [kg m²] (n×n), Coriolis [kg m²/s] (n×n), gravity [N m] (n,)."""
        q, dq = self._q(q), self._q(dq, "dq")
        mass = np.array(pin.crba(self.model, self.data, q))  # full symmetric matrix in Python (pin >= 3)
        coriolis = np.array(pin.computeCoriolisMatrix(self.model, self.data, q, dq))
        gravity = np.array(pin.computeGeneralizedGravity(self.model, self.data, q))
        return mass, coriolis, gravity

    def forward_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike, tau: npt.ArrayLike) -> FloatArray:
        """Joint accelerations q̈ [rad/s²] from torques τ [N m] (ABA)."""
        q, dq, tau = self._q(q), self._q(dq, "dq"), self._q(tau, "tau")
        return np.array(pin.aba(self.model, self.data, q, dq, tau))

    def workspace_dynamics(self, q: npt.ArrayLike, dq: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(D_x, C_x, G_x)`` of eqs. (6)-(8), eq. (7) corrected: [kg] (3×3), [kg/s] (3×3), [N] (3,).

        Raises:
            NotSquareError: the arm does not have exactly 3 joints.
            SingularityError: cond(J) > ``max_condition``.
        """
        if self.n != 3:
            raise NotSquareError(
                f"workspace_dynamics needs a 3-joint arm (square 3×3 Jacobian); {self.name!r} has "
                f"{self.n} joints. Redundant arms get it in a later release.")
        q, dq = self._q(q), self._q(dq, "dq")
        return self.workspace_dynamics_unchecked(q, dq, self.jacobian_unchecked(q))

    def workspace_dynamics_unchecked(self, q: FloatArray, dq: FloatArray, jac: FloatArray
                                     ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`workspace_dynamics` for checked arrays and a J (3×3) already computed at ``q`` (the 1 kHz
        loop has it from its measurement)."""
        model, data = self.model, self.data
        mass = pin.crba(model, data, q)
        coriolis = pin.computeCoriolisMatrix(model, data, q, dq)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        jac_dot = pin.getFrameJacobianTimeVariation(model, data, self.ee_id, _LWA)[:3]
        return workspace_matrices(mass, coriolis, gravity, jac, jac_dot, self.max_condition)


def check_conditioning(jac: FloatArray, cond_frobenius: float, max_condition: float) -> None:
    """Raise :class:`SingularityError` when the 2-norm condition number of ``jac`` exceeds the bound.

    ``cond_frobenius`` = ‖J‖_F ‖J⁻¹‖_F bounds the 2-norm one from above (κ₂ ≤ κ_F ≤ 3 κ₂), so the SVD
    is computed only when the cheap bound does not already prove κ₂ ≤ bound."""
    if cond_frobenius <= max_condition:
        return
    singular = np.linalg.svd(jac, compute_uv=False)
    cond = float(singular[0] / singular[-1]) if singular[-1] > 0 else float("inf")
    if not cond <= max_condition:
        raise SingularityError(
            f"Jacobian near-singular: condition number {cond:.3g} > {max_condition:g}", condition_number=cond)


def workspace_matrices(mass: FloatArray, coriolis: FloatArray, gravity: FloatArray, jac: FloatArray,
                       jac_dot: FloatArray, max_condition: float = MAX_CONDITION
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Eqs. (6)-(8) (eq. 7 corrected) from joint-space D, C, G and J, J̇ (3×3 each).

    Computed by a compiled kernel (:func:`rbfcontrol.model.kernels.workspace_matrices_3x3`, cofactor inverse);
    raises :class:`SingularityError` when cond(J) > ``max_condition``.
    """
    dx, cx, gx = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
    cond_f = workspace_matrices_3x3(mass, coriolis, gravity, jac, jac_dot, dx, cx, gx)
    check_conditioning(jac, cond_f, max_condition)
    return dx, cx, gx


@contextlib.contextmanager
def _native_stderr() -> Iterator[list[str]]:
    """Keep what compiled code writes on file descriptor 2 meanwhile out of the user's terminal (urdfdom
    prints an "Error: ..." line for each element it cannot parse): the text is in the yielded list after."""
    said: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with tempfile.TemporaryFile() as capture:
            os.dup2(capture.fileno(), 2)
            try:
                yield said
            finally:
                os.dup2(saved, 2)
                capture.seek(0)
                said.append(capture.read(4096).decode("utf-8", errors="replace"))
    finally:
        os.close(saved)
