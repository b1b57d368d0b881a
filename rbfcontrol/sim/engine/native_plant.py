"""The plant's step in one call to C++ (``plant_step.cpp``, built by :mod:`rbfcontrol.native`): Pinocchio's
own ABA and frame Jacobian on a copy of the arm's model, with the wall's reaction, RK4's four stages and their
combination (or a semi-implicit Euler step), instead of about fifteen calls from Python.
:class:`rbfcontrol.sim.plant.Plant` uses it where the library was built and the arm's joints are revolute about
their x, y or z axes, and so do batches; the states are the Python plant's to the last bit
(``tests/test_native_plant.py``).
"""

from __future__ import annotations

import ctypes
from functools import cache

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ... import compiled, native
from ...control.environment import Wall
from ...model.robot import Robot
from ..friction import MODEL_CODES, Friction
from .declaration import INTEGRATORS, JOINTS, Engine

FloatArray = npt.NDArray[np.float64]
#: Pinocchio's joint models the C++ model supports (the engine's declaration), by the code rbf_plant_new takes
JOINT_KINDS = {name: code for code, name in enumerate(JOINTS)}
_P = ctypes.c_void_p


@cache
def _library() -> ctypes.CDLL | None:
    return native.open_library(compiled.native_library(native.PLANT), native.PLANT, "plant",
                               "the plant steps through Pinocchio's Python API")


def model_fingerprint(model: pin.Model) -> bytes:
    """The numbers of ``model`` that the compiled plant copies (gravity, armature, each body's inertia and each
    joint's placement): a model changed in place since a copy was made has another fingerprint."""
    parts = [np.asarray(model.gravity.vector, dtype=float), np.asarray(model.armature, dtype=float)]
    for j in range(1, model.njoints):
        body = model.inertias[j]
        parts += [np.array([body.mass]), np.asarray(body.lever, dtype=float), np.asarray(body.inertia).ravel(),
                  _placement(model.jointPlacements[j])]
    return np.concatenate(parts).tobytes()


def gap(robot: Robot) -> Engine | None:
    """Why the compiled plant cannot step ``robot``, or None when it can (the library built, every joint one of
    :data:`~rbfcontrol.sim.engine.declaration.JOINTS`)."""
    model = robot.model
    kinds = [model.joints[j].shortname() for j in range(1, model.njoints)]
    unsupported = sorted({kind for kind in kinds if kind not in JOINT_KINDS})
    if unsupported or not robot.config_is_angles:
        return Engine.fallback("joints", f"{', '.join(unsupported) or 'continuous joints'} (the compiled plant: "
                                         f"{', '.join(JOINTS)})")
    if _library() is None:
        why = ("$RBFCONTROL_KERNELS=jit" if compiled.mode() == "jit" else
               "not built here (no C++ compiler, or the build failed: its log is beside the kernels)")
        return Engine.fallback("library", f"the C++ plant is {why}")
    return None


def model_gap(robot: Robot, needs_model: bool, posture: bool) -> Engine | None:
    """Why a compiled period cannot read D, C, G and J̇ from a C++ copy of the controller's arm ``robot`` (exact,
    ``needs_model``; the posture task, ``posture``), or None where it can or need not."""
    missing = gap(robot) if needs_model else None
    if missing is None:
        return None
    return Engine.fallback("posture" if posture else "controller",
                           f"it reads D, C, G every period from the C++ model, which cannot be built: {missing.cause}")


def _placement(se3: pin.SE3) -> FloatArray:
    """12 numbers of a placement: the rotation row by row, then the translation."""
    return np.concatenate((np.asarray(se3.rotation, dtype=float).ravel(), np.asarray(se3.translation, dtype=float)))


#: The integrators of the C++ step (the engine's declaration), by the code rbf_plant_step takes
INTEGRATOR_CODES = {name: code for code, name in enumerate(INTEGRATORS)}


class NativeStep:
    """The C++ plant of one arm and wall; :meth:`step` is :meth:`rbfcontrol.sim.plant.Plant.step` with its
    integrator (RK4 or semi-implicit Euler)."""

    def __init__(self, lib: ctypes.CDLL, robot: Robot, wall: Wall | None, integrator: str = "rk4",
                 friction: Friction | None = None) -> None:
        self.integrator = INTEGRATOR_CODES[integrator]
        model = robot.model
        joints = range(1, model.njoints)
        parents = np.array([model.parents[j] for j in joints], dtype=np.intc)
        kinds = np.array([JOINT_KINDS[model.joints[j].shortname()] for j in joints], dtype=np.intc)
        placements = np.concatenate([_placement(model.jointPlacements[j]) for j in joints])
        inertias = []
        for j in joints:
            body = model.inertias[j]
            about_com = np.asarray(body.inertia, dtype=float)  # Symmetric3's order: xx, xy, yy, xz, yz, zz
            inertias.append([body.mass, *np.asarray(body.lever, dtype=float), about_com[0, 0], about_com[0, 1],
                             about_com[1, 1], about_com[0, 2], about_com[1, 2], about_com[2, 2]])
        frame = model.frames[robot.ee_id]
        normal = wall.normal_array if wall is not None else np.zeros(3)
        has_wall = wall is not None and wall.stiffness_n_m > 0
        # kept in locals until rbf_plant_new has copied them (an address does not keep its array alive)
        arrays = [parents, kinds, placements, np.asarray(inertias, dtype=float).ravel(),
                  np.asarray(model.armature, dtype=float), np.asarray(model.gravity.vector, dtype=float),
                  _placement(frame.placement), np.ascontiguousarray(normal, dtype=float)]
        with_friction = friction is not None and not friction.none
        rows = np.ascontiguousarray(friction.rows(model.nv) if friction is not None and with_friction
                                    else np.zeros((6, model.nv)))
        self._lib, self.nv = lib, model.nv
        self.parameters = 10 * len(parents)  #: θ's entries (10 a body), Y_SL's columns
        self.fingerprint = model_fingerprint(model)  #: of the model as copied: a later change shows
        *model_arrays, tip_placement, normal = arrays
        self._handle = lib.rbf_plant_new(len(parents), *(a.ctypes.data for a in model_arrays), int(frame.parentJoint),
                                         tip_placement.ctypes.data, normal.ctypes.data,
                                         wall.position_m if has_wall and wall is not None else 0.0,
                                         wall.stiffness_n_m if has_wall and wall is not None else 0.0,
                                         MODEL_CODES[friction.model] if friction is not None and with_friction else 0,
                                         rows.ctypes.data)
        if not self._handle:
            raise MemoryError("the compiled plant could not build its model")
        self._step = lib.rbf_plant_step
        #: what a compiled kernel needs to call the step and the kinematics itself (sim/engine/native_call.py)
        self.addresses = (ctypes.cast(lib.rbf_plant_step, _P).value or 0,
                          ctypes.cast(lib.rbf_plant_kinematics, _P).value or 0, int(self._handle))
        #: the address of its dynamics (D, C, G, J̇: rbf_plant_dynamics), for a kernel's model-based law
        self.dynamics_address = ctypes.cast(lib.rbf_plant_dynamics, _P).value or 0
        #: the addresses of its Slotine and Li regressor and of the D, C, G of a θ (rbf_plant_regressor,
        #: rbf_plant_parameter_matrices), for the parametric controller's kernel
        self.regressor_addresses = (ctypes.cast(lib.rbf_plant_regressor, _P).value or 0,
                                    ctypes.cast(lib.rbf_plant_parameter_matrices, _P).value or 0)
        # the step's arguments, at addresses taken once (an array's .ctypes.data costs ~3 µs, more than a copy)
        self._q, self._dq, self._tau = np.empty(model.nv), np.empty(model.nv), np.empty(model.nv)
        self._addresses = (self._q.ctypes.data, self._dq.ctypes.data, self._tau.ctypes.data)

    @classmethod
    def of(cls, robot: Robot, wall: Wall | None, integrator: str = "rk4", friction: Friction | None = None
           ) -> NativeStep | None:
        """The compiled step of ``robot`` against ``wall`` with the joints' ``friction``, or None where :func:`gap`
        names a reason."""
        lib = _library()
        return cls(lib, robot, wall, integrator, friction) if lib is not None and gap(robot) is None else None

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """(q, q̇) after one step of ``h`` [s] with τ held (new arrays)."""
        self._q[:], self._dq[:], self._tau[:] = q, dq, tau
        if self._step(self._handle, *self._addresses, h, 1, self.integrator) != 0:
            raise RuntimeError("the compiled plant step failed (a C++ exception in Pinocchio)")
        return self._q.copy(), self._dq.copy()

    def kinematics(self, q: FloatArray, jac: FloatArray, tip: FloatArray) -> None:
        """The tip's J into ``jac`` (6×n, Fortran order) and its position [m] into ``tip`` at q [rad]."""
        assert jac.flags.f_contiguous and jac.shape == (6, self.nv) and tip.flags.c_contiguous and tip.size == 3
        self._q[:] = q
        if self._lib.rbf_plant_kinematics(self._handle, self._q.ctypes.data, jac.ctypes.data, tip.ctypes.data):
            raise RuntimeError("the compiled plant's kinematics failed (a C++ exception in Pinocchio)")

    def dynamics(self, q: FloatArray, dq: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """D [kg m²] (n×n), C (n×n), G [N m] (n,) and the tip's J̇ (6×n) at (q [rad], q̇ [rad/s]), as
        :meth:`rbfcontrol.model.robot.Robot.operational_space_unchecked` takes them from Pinocchio (new arrays)."""
        n = self.nv
        q_c, dq_c = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(dq, dtype=float)
        mass, coriolis, gravity, jac_dot = np.empty((n, n)), np.empty((n, n)), np.empty(n), np.empty((6, n))
        if self._lib.rbf_plant_dynamics(self._handle, q_c.ctypes.data, dq_c.ctypes.data, 1, mass.ctypes.data,
                                        coriolis.ctypes.data, gravity.ctypes.data, jac_dot.ctypes.data):
            raise RuntimeError("the compiled plant's dynamics failed (a C++ exception in Pinocchio)")
        return mass, coriolis, gravity, jac_dot

    def regressor(self, q: FloatArray, dq: FloatArray, dq_r: FloatArray, ddq_r: FloatArray) -> FloatArray:
        """Slotine and Li's Y_SL (n × 10 bodies) at (q, q̇, q̇_r, q̈_r) by the C++ copy (rbf_plant_regressor), as
        :func:`rbfcontrol.model.regressor.slotine_li_regressor` computes it (a new array)."""
        rates = [np.ascontiguousarray(a, dtype=float) for a in (q, dq, dq_r, ddq_r)]
        out = np.empty((self.nv, self.parameters))
        if self._lib.rbf_plant_regressor(self._handle, *(a.ctypes.data for a in rates), out.ctypes.data):
            raise RuntimeError("the compiled plant's regressor failed (a C++ exception in Pinocchio)")
        return out

    def parameter_matrices(self, q: FloatArray, dq: FloatArray, theta: FloatArray
                           ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """D, C, G of the arm whose bodies' parameters are θ (rbf_plant_parameter_matrices), as
        :func:`rbfcontrol.model.regressor.joint_matrices` computes them (new arrays)."""
        args = [np.ascontiguousarray(a, dtype=float) for a in (q, dq, theta)]
        assert args[2].size == self.parameters
        n = self.nv
        mass, coriolis, gravity = np.empty((n, n)), np.empty((n, n)), np.empty(n)
        if self._lib.rbf_plant_parameter_matrices(self._handle, *(a.ctypes.data for a in args), mass.ctypes.data,
                                                  coriolis.ctypes.data, gravity.ctypes.data):
            raise RuntimeError("the compiled plant's parameter matrices failed (a C++ exception in Pinocchio)")
        return mass, coriolis, gravity

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.rbf_plant_free(handle)
