"""C++ built against the installed Pinocchio's headers: the plant's RK4 step (``sim/engine/plant_step.cpp``).

Built by the same builder as the kernels' library (:mod:`rbfcontrol.compiled`), beside it in its folder and in
parallel with it (each takes one to three minutes on a 2-core machine), and covered by its key: this
module's and the C++ source, and the Pinocchio and Eigen headers it compiles against (their version files).
Pinocchio's headers and the Boost headers come with the ``pin`` wheel (its ``cmeel.prefix``), Eigen's with
``cmeel-eigen``. Where there is no C++ compiler, or no headers, or the compiler fails, the library is not
built, its log stays in the folder and the plant stays on Pinocchio's Python API
(:class:`rbfcontrol.sim.plant.Plant`); the process that built it says so in one line. The functions' C
signatures are declared once, in :data:`INTERFACE`: the source is compiled with the header made from it, and the
ctypes bindings and the LLVM types of the compiled kernels' calls are made from it too.

The C++ is compiled with ``-ffp-contract=off`` (clang contracts ``a + b * c`` by default on some targets),
without ``-march=native`` or ``-ffast-math``: no fused multiply-add that the installed Pinocchio does not do,
so the compiled step gives the Python plant's states to the last bit.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import shlex
import shutil
import subprocess
import sysconfig
from pathlib import Path

PLANT = "_rbfcontrol_plant"
#: the C++ libraries: name -> source, relative to the package
SOURCES = {PLANT: "sim/engine/plant_step.cpp"}
#: The C interface of each library, declared here once: a function is (its C return type, its arguments as
#: (name, C type) pairs). The header its source is compiled against comes from it (:func:`header`: a definition
#: that differs from its declaration is a compile error), and so do the ctypes bindings (:func:`bind`) and the
#: LLVM types through which a compiled kernel calls the functions (``rbfcontrol.sim.engine.native_call``).
INTERFACE: dict[str, dict[str, tuple[str, tuple[tuple[str, str], ...]]]] = {PLANT: {
    "rbf_plant_new": ("void *", (("n", "int"), ("parents", "const int *"), ("kinds", "const int *"),
                                 ("placements", "const double *"), ("inertias", "const double *"),
                                 ("armature", "const double *"), ("gravity", "const double *"), ("ee_parent", "int"),
                                 ("ee_placement", "const double *"), ("normal", "const double *"),
                                 ("wall_pos", "double"), ("wall_k", "double"), ("friction_model", "int"),
                                 ("friction", "const double *"))),
    "rbf_plant_free": ("void", (("handle", "void *"),)),
    "rbf_plant_step": ("int", (("handle", "void *"), ("q", "double *"), ("dq", "double *"), ("tau", "const double *"),
                               ("h", "double"), ("substeps", "int"), ("integrator", "int"))),
    "rbf_plant_kinematics": ("int", (("handle", "void *"), ("q", "const double *"), ("jac", "double *"),
                                     ("tip", "double *"))),
    "rbf_plant_dynamics": ("int", (("handle", "void *"), ("q", "const double *"), ("dq", "const double *"),
                                   ("full", "int"), ("mass", "double *"), ("coriolis", "double *"),
                                   ("gravity", "double *"), ("jac_dot", "double *"))),
    "rbf_plant_regressor": ("int", (("handle", "void *"), ("q", "const double *"), ("dq", "const double *"),
                                    ("dq_r", "const double *"), ("ddq_r", "const double *"), ("y", "double *"))),
    "rbf_plant_parameter_matrices": ("int", (("handle", "void *"), ("q", "const double *"), ("dq", "const double *"),
                                             ("theta", "const double *"), ("mass", "double *"),
                                             ("coriolis", "double *"), ("gravity", "double *"))),
}}
#: the C types an interface may use
C_TYPES = ("void", "int", "double", "void *", "const int *", "const double *", "double *")


def header(name: str) -> str:
    """The C declarations of library ``name``'s functions (:data:`INTERFACE`), as its source is compiled with."""
    lines = [f"// The C interface of {name}, generated from rbfcontrol/native.py's INTERFACE: do not edit.",
             '#ifdef __cplusplus\nextern "C" {\n#endif']
    for function, (result, args) in INTERFACE[name].items():
        lines.append(f"{result} {function}({', '.join(f'{kind} {arg}' for arg, kind in args)});")
    lines.append("#ifdef __cplusplus\n}\n#endif\n")
    return "\n".join(lines)


def bind(lib: ctypes.CDLL, name: str) -> None:
    """Set the ctypes result and argument types of library ``name``'s functions from :data:`INTERFACE`."""
    kinds = {"void": None, "int": ctypes.c_int, "double": ctypes.c_double}
    for function, (result, args) in INTERFACE[name].items():
        handle = getattr(lib, function)
        handle.restype = kinds.get(result, ctypes.c_void_p)
        handle.argtypes = [kinds.get(kind, ctypes.c_void_p) for _, kind in args]
_PACKAGE = Path(__file__).resolve().parent
#: Pinocchio 4's compile definitions (its CMake package's INTERFACE_COMPILE_DEFINITIONS)
DEFINES = ("BOOST_MPL_LIMIT_LIST_SIZE=30", "BOOST_MPL_LIMIT_VECTOR_SIZE=30", "BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
           "BOOST_FUSION_INVOKE_MAX_ARITY=12", "NDEBUG")
FLAGS = ("-O3", "-std=c++17", "-shared", "-fPIC", "-w", "-ffp-contract=off")


def prefix() -> Path | None:
    """The folder of the ``pin`` wheel's headers and libraries (its cmeel prefix), without importing Pinocchio."""
    spec = importlib.util.find_spec("pinocchio")
    if spec is None or spec.origin is None:
        return None
    for folder in Path(spec.origin).resolve().parents:
        if (folder / "include" / "pinocchio" / "config.hpp").is_file():
            return folder
    return None


def stamp() -> bytes:
    """What the C++ libraries are made from, for the library's key: this module, the sources, and the version
    headers of Pinocchio and Eigen."""
    parts = [Path(__file__).read_bytes(), *((_PACKAGE / source).read_bytes() for source in SOURCES.values())]
    root = prefix()
    if root is not None:
        for header in ("include/pinocchio/config.hpp", "include/eigen3/Eigen/src/Core/util/Macros.h"):
            path = root / header
            parts.append(path.read_bytes() if path.is_file() else b"-")
    return b"\0".join(parts)


def start_build(out: Path) -> list[tuple[str, subprocess.Popen[bytes]]]:
    """Start compiling each library into ``out`` (the caller waits): [(name, process)]; none, with a line on
    stderr, where there is no C++ compiler or no headers."""
    compiler = os.environ.get("CXX") or sysconfig.get_config_var("CXX") or "c++"
    root = prefix()
    missing = ("no C++ compiler: " + repr(compiler) if not compiler.split()
               or shutil.which(shlex.split(compiler)[0]) is None else
               "no Pinocchio headers" if root is None else
               "no Eigen headers (the cmeel-eigen package)" if not (root / "include/eigen3/Eigen/Core").is_file()
               else "")
    if missing:
        for name in SOURCES:
            (out / f"{name}.failed.log").write_text(missing, encoding="utf-8")
        return []
    assert root is not None
    started = []
    for name, source in SOURCES.items():
        interface = out / f"{name}_interface.h"
        interface.write_text(header(name), encoding="utf-8")
        command = [*shlex.split(compiler), *FLAGS, *(f"-D{d}" for d in DEFINES), f"-I{root / 'include'}",
                   f"-I{root / 'include' / 'eigen3'}", "-include", str(interface), str(_PACKAGE / source), "-o",
                   str(out / f"{name}.so")]
        started.append((name, subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)))
    return started


def finish_build(started: list[tuple[str, subprocess.Popen[bytes]]], out: Path) -> None:
    """Wait for :func:`start_build`'s compilers; a failed one leaves its library out and its log in ``out``
    (:func:`failure_log`)."""
    for name, proc in started:
        log, _ = proc.communicate()
        if proc.returncode != 0:
            (out / f"{name}.failed.log").write_bytes(log)


def failure_log(folder: Path, name: str = PLANT) -> Path | None:
    """The compiler's log of a library that failed to build in ``folder``, if one did."""
    path = folder / f"{name}.failed.log"
    return path if path.is_file() else None
