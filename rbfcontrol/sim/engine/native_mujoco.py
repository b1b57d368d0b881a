"""The MuJoCo plant's step in one call to C++ (``mujoco_step.cpp``, built by :mod:`rbfcontrol.native` where the
mujoco wheel is installed): the package's RK4 on MuJoCo's forward dynamics with the joints' friction and the spring
wall, on the Python plant's own mjModel and mjData. Its functions have the signatures of the Pinocchio plant's
(``plant_step.cpp``), so the fused period runs whole stretches on it as on that one
(:meth:`rbfcontrol.sim.engine.fused_period.FusedPeriod.periods`). :class:`rbfcontrol.sim.mujoco_plant.MujocoPlant`
uses it for RK4 with the spring wall, and with MuJoCo's contact, whose solref it maps and whose force it reads
(``rbf_mujoco_contact``) as :mod:`rbfcontrol.sim.mujoco_contact` does; implicitfast stays in Python
(``tests/test_mujoco_plant.py`` compares the two).
"""

from __future__ import annotations

import ctypes
from functools import cache
from typing import Any

import numpy as np
import numpy.typing as npt

from ... import compiled, native
from ...control.environment import Wall
from ..friction import MODEL_CODES, Friction

FloatArray = npt.NDArray[np.float64]
_P = ctypes.c_void_p


@cache
def library() -> ctypes.CDLL | None:
    """The built library, or None (not built: no mujoco wheel, no compiler, ``jit`` mode)."""
    return native.open_library(compiled.native_library(native.MUJOCO), native.MUJOCO, "MuJoCo plant",
                               "MuJoCo steps from Python")


class MujocoNativeStep:
    """The C++ step of one MuJoCo plant (its ``model``, ``data`` and tip ``site``) against ``wall``, with the joints'
    ``friction``: the interface of :class:`rbfcontrol.sim.engine.native_plant.NativeStep` that the loop and the
    fused period use (``step``, ``kinematics``, ``addresses``, ``integrator``)."""

    integrator = 0  #: RK4, rbf_mujoco_step's only integrator

    def __init__(self, lib: ctypes.CDLL, model: Any, data: Any, site: int, wall: Wall | None,
                 friction: Friction | None, contact: tuple[int, int, float, float] | None = None) -> None:
        nv = int(model.nv)
        with_wall = wall is not None and wall.stiffness_n_m > 0
        normal = np.ascontiguousarray(wall.normal_array if wall is not None else np.zeros(3), dtype=float)
        with_friction = friction is not None and not friction.none
        rows = np.ascontiguousarray(friction.rows(nv) if friction is not None and with_friction else np.zeros((6, nv)))
        self._lib, self.nv, self._owners = lib, nv, (model, data)  # the Python objects outlive the handle
        sphere, box, impedance, regulariser = contact if contact is not None else (-1, -1, 0.0, 0.0)
        self._handle = lib.rbf_mujoco_new(model._address, data._address, site, normal.ctypes.data,
                                          wall.position_m if with_wall and wall is not None else 0.0,
                                          wall.stiffness_n_m if with_wall and wall is not None else 0.0,
                                          MODEL_CODES[friction.model] if friction is not None and with_friction else 0,
                                          rows.ctypes.data, int(contact is not None), sphere, box, impedance,
                                          regulariser, wall.damping_n_s_m if wall is not None else 0.0)
        if not self._handle:
            raise MemoryError("the compiled MuJoCo plant could not be made")
        self._step = lib.rbf_mujoco_step
        #: what a compiled kernel needs to call the step and the kinematics itself (sim/engine/native_call.py)
        self.addresses = (ctypes.cast(lib.rbf_mujoco_step, _P).value or 0,
                          ctypes.cast(lib.rbf_mujoco_kinematics, _P).value or 0, int(self._handle))
        #: with MuJoCo's contact (``contact``: the sphere's and the box's geoms, the impedance and R), the address of
        #: its force and the handle, which the fused period calls for F_e (rbf_mujoco_contact); else (0, 0)
        self.contact_addresses = ((ctypes.cast(lib.rbf_mujoco_contact, _P).value or 0, int(self._handle))
                                  if contact is not None else (0, 0))
        self._q, self._dq, self._tau = np.empty(nv), np.empty(nv), np.empty(nv)
        self._addresses = (self._q.ctypes.data, self._dq.ctypes.data, self._tau.ctypes.data)

    def step(self, q: FloatArray, dq: FloatArray, tau: FloatArray, h: float) -> tuple[FloatArray, FloatArray]:
        """(q, q̇) after one RK4 step of ``h`` [s] with τ held (new arrays)."""
        self._q[:], self._dq[:], self._tau[:] = q, dq, tau
        if self._step(self._handle, *self._addresses, h, 1, self.integrator) != 0:
            raise RuntimeError("the compiled MuJoCo plant step failed")
        return self._q.copy(), self._dq.copy()

    def kinematics(self, q: FloatArray, jac: FloatArray, tip: FloatArray) -> None:
        """The tip's J into ``jac`` (6×n, Fortran order) and its position [m] into ``tip`` at q [rad]."""
        assert jac.flags.f_contiguous and jac.shape == (6, self.nv) and tip.flags.c_contiguous and tip.size == 3
        self._q[:] = q
        self._lib.rbf_mujoco_kinematics(self._handle, self._q.ctypes.data, jac.ctypes.data, tip.ctypes.data)

    def contact_force(self, q: FloatArray, dq: FloatArray) -> FloatArray:
        """F_e [N] (3,) of MuJoCo's contact at (q, q̇) under the last applied torque (a new array)."""
        force = np.zeros(3)
        self._q[:], self._dq[:] = q, dq
        if self._lib.rbf_mujoco_contact(self._handle, self._q.ctypes.data, self._dq.ctypes.data,
                                        force.ctypes.data) != 0:
            raise RuntimeError("the compiled MuJoCo plant has no contact")
        return force

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.rbf_mujoco_free(handle)
