"""Calls from a compiled kernel into the compiled plant (``plant_step.cpp``) through the addresses of its C
functions, passed to the kernel as integers at run time (numba's ctypes support bakes an address into the code,
which a library compiled ahead of time for another process cannot use). Imported only where numba compiles
(the library's builder, ``jit`` mode): the library itself holds the lowered calls."""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from ... import native

_F8P = ir.DoubleType().as_pointer()
_VOIDP = ir.IntType(8).as_pointer()
_LLVM = {"void": ir.VoidType(), "int": ir.IntType(32), "double": ir.DoubleType(), "void *": _VOIDP,
         "const int *": ir.IntType(32).as_pointer(), "const double *": _F8P, "double *": _F8P}


def function_type(name: str, library: str = native.PLANT) -> ir.FunctionType:
    """The LLVM type of the C function ``name`` of ``library``, from :data:`rbfcontrol.native.INTERFACE`."""
    result, args = native.INTERFACE[library][name]
    return ir.FunctionType(_LLVM[result], [_LLVM[kind] for _, kind in args])


def _data(context: Any, builder: Any, array_type: Any, value: Any) -> Any:
    return context.make_array(array_type)(context, builder, value=value).data


@intrinsic
def call_step(typingctx: Any, fn: Any, handle: Any, q: Any, dq: Any, tau: Any, h: Any, substeps: Any,
              integrator: Any) -> Any:
    """``rbf_plant_step(handle, q, dq, tau, h, substeps, integrator)`` at the address ``fn``: its status (0 =
    done)."""
    sig = types.int32(fn, handle, q, dq, tau, h, substeps, integrator)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_v, handle_v, q_v, dq_v, tau_v, h_v, substeps_v, integrator_v = args
        fnty = function_type("rbf_plant_step")
        a = signature.args
        return builder.call(builder.inttoptr(fn_v, fnty.as_pointer()),
                            [builder.inttoptr(handle_v, _VOIDP), _data(context, builder, a[2], q_v),
                             _data(context, builder, a[3], dq_v), _data(context, builder, a[4], tau_v), h_v,
                             builder.trunc(substeps_v, ir.IntType(32)), builder.trunc(integrator_v, ir.IntType(32))])

    return sig, codegen


@intrinsic
def call_kinematics(typingctx: Any, fn: Any, handle: Any, q: Any, jac: Any, tip: Any) -> Any:
    """``rbf_plant_kinematics(handle, q, jac, tip)`` at the address ``fn``: its status (0 = done)."""
    sig = types.int32(fn, handle, q, jac, tip)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_v, handle_v, q_v, jac_v, tip_v = args
        fnty = function_type("rbf_plant_kinematics")
        a = signature.args
        return builder.call(builder.inttoptr(fn_v, fnty.as_pointer()),
                            [builder.inttoptr(handle_v, _VOIDP), _data(context, builder, a[2], q_v),
                             _data(context, builder, a[3], jac_v), _data(context, builder, a[4], tip_v)])

    return sig, codegen


@intrinsic
def call_dynamics(typingctx: Any, fn: Any, handle: Any, q: Any, dq: Any, full: Any, mass: Any, coriolis: Any,
                  gravity: Any, jac_dot: Any) -> Any:
    """``rbf_plant_dynamics(handle, q, dq, full, mass, coriolis, gravity, jac_dot)`` at the address ``fn``: its status
    (0 = done); the matrices are written row by row (C-contiguous arrays), C and J̇ only where ``full`` is not 0."""
    sig = types.int32(fn, handle, q, dq, full, mass, coriolis, gravity, jac_dot)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_v, handle_v, q_v, dq_v, full_v, *arrays = args
        fnty = function_type("rbf_plant_dynamics")
        a = signature.args
        return builder.call(builder.inttoptr(fn_v, fnty.as_pointer()),
                            [builder.inttoptr(handle_v, _VOIDP), _data(context, builder, a[2], q_v),
                             _data(context, builder, a[3], dq_v), builder.trunc(full_v, ir.IntType(32)),
                             *(_data(context, builder, a[5 + i], v) for i, v in enumerate(arrays))])

    return sig, codegen


def _arrays_call(name: str, context: Any, builder: Any, signature: Any, args: Any) -> Any:
    """The call of ``name(handle, array, ...)`` at the address ``args[0]``: every argument after the handle an
    array's data."""
    fn_v, handle_v, *arrays = args
    fnty = function_type(name)
    a = signature.args
    return builder.call(builder.inttoptr(fn_v, fnty.as_pointer()),
                        [builder.inttoptr(handle_v, _VOIDP),
                         *(_data(context, builder, a[2 + i], v) for i, v in enumerate(arrays))])


@intrinsic
def call_regressor(typingctx: Any, fn: Any, handle: Any, q: Any, dq: Any, dq_r: Any, ddq_r: Any, y: Any) -> Any:
    """``rbf_plant_regressor(handle, q, dq, dq_r, ddq_r, y)`` at the address ``fn``: Slotine and Li's Y_SL into ``y``
    (n × 10 bodies, C-contiguous); its status (0 = done)."""
    sig = types.int32(fn, handle, q, dq, dq_r, ddq_r, y)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _arrays_call("rbf_plant_regressor", context, builder, signature, args)

    return sig, codegen


@intrinsic
def call_parameter_matrices(typingctx: Any, fn: Any, handle: Any, q: Any, dq: Any, theta: Any, mass: Any,
                            coriolis: Any, gravity: Any) -> Any:
    """``rbf_plant_parameter_matrices(handle, q, dq, theta, mass, coriolis, gravity)`` at the address ``fn``: D, C, G
    of the arm whose bodies' parameters are θ (n×n row by row); its status (0 = done)."""
    sig = types.int32(fn, handle, q, dq, theta, mass, coriolis, gravity)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return _arrays_call("rbf_plant_parameter_matrices", context, builder, signature, args)

    return sig, codegen


@intrinsic
def call_contact(typingctx: Any, fn: Any, handle: Any, q: Any, dq: Any, force: Any) -> Any:
    """``rbf_mujoco_contact(handle, q, dq, force)`` at the address ``fn`` (the MuJoCo plant's contact force, robot on
    wall, world frame): its status (0 = done)."""
    sig = types.int32(fn, handle, q, dq, force)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        fn_v, handle_v, q_v, dq_v, force_v = args
        fnty = function_type("rbf_mujoco_contact", native.MUJOCO)
        a = signature.args
        return builder.call(builder.inttoptr(fn_v, fnty.as_pointer()),
                            [builder.inttoptr(handle_v, _VOIDP), _data(context, builder, a[2], q_v),
                             _data(context, builder, a[3], dq_v), _data(context, builder, a[4], force_v)])

    return sig, codegen
