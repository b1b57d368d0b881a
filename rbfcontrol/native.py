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
import sys
import sysconfig
from pathlib import Path

PLANT, MUJOCO = "_rbfcontrol_plant", "_rbfcontrol_mujoco"
#: the C++ libraries: name -> source, relative to the package (the MuJoCo plant's only where mujoco is installed)
SOURCES = {PLANT: "sim/engine/plant_step.cpp", MUJOCO: "sim/engine/mujoco_step.cpp"}
#: the headers the sources include, relative to the package (part of the libraries' key)
HEADERS = ("sim/engine/plant_effects.hpp",)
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
}, MUJOCO: {
    "rbf_mujoco_new": ("void *", (("model", "void *"), ("data", "void *"), ("site", "int"),
                                  ("normal", "const double *"), ("wall_pos", "double"), ("wall_k", "double"),
                                  ("friction_model", "int"),
                                  ("friction", "const double *"), ("contact", "int"), ("sphere", "int"), ("box", "int"),
                                  ("impedance", "double"), ("regulariser", "double"), ("wall_b", "double"))),
    "rbf_mujoco_free": ("void", (("handle", "void *"),)),
    # the signatures of rbf_plant_step and rbf_plant_kinematics: the compiled period calls either by its address
    "rbf_mujoco_step": ("int", (("handle", "void *"), ("q", "double *"), ("dq", "double *"),
                                ("tau", "const double *"), ("h", "double"), ("substeps", "int"),
                                ("integrator", "int"))),
    "rbf_mujoco_kinematics": ("int", (("handle", "void *"), ("q", "const double *"), ("jac", "double *"),
                                      ("tip", "double *"))),
    "rbf_mujoco_contact": ("int", (("handle", "void *"), ("q", "const double *"), ("dq", "const double *"),
                                   ("force", "double *"))),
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


def open_library(path: Path | None, name: str, what: str, instead: str) -> ctypes.CDLL | None:
    """The built library ``name`` at ``path`` with its functions' ctypes result and argument types set from
    :data:`INTERFACE`; or None: not built (``path`` None), or ctypes cannot load it (a damaged file, a C++ runtime
    that does not match), which one line on stderr says, naming ``what`` it is and what runs ``instead``."""
    if path is None:
        return None
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as err:
        print(f"rbfcontrol: the compiled {what} {path} cannot be loaded ({err}); {instead}", file=sys.stderr)
        return None
    kinds = {"void": None, "int": ctypes.c_int, "double": ctypes.c_double}
    for function, (result, args) in INTERFACE[name].items():
        handle = getattr(lib, function)
        handle.restype = kinds.get(result, ctypes.c_void_p)
        handle.argtypes = [kinds.get(kind, ctypes.c_void_p) for _, kind in args]
    return lib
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


def mujoco_prefix() -> Path | None:
    """The folder of the ``mujoco`` wheel (its ``include/mujoco`` headers and ``libmujoco.so.*``), without importing
    MuJoCo, or None where it is not installed."""
    spec = importlib.util.find_spec("mujoco")
    if spec is None or spec.origin is None:
        return None
    folder = Path(spec.origin).resolve().parent
    return folder if (folder / "include" / "mujoco" / "mujoco.h").is_file() and _libmujoco(folder) else None


def _libmujoco(folder: Path) -> Path | None:
    found = sorted(folder.glob("libmujoco.so*"))
    return found[0] if found else None


def stamp() -> bytes:
    """What the C++ libraries are made from, for the library's key: this module, the sources and headers, and the
    version headers of Pinocchio, Eigen and MuJoCo (or that MuJoCo is not installed)."""
    parts = [Path(__file__).read_bytes(), *((_PACKAGE / source).read_bytes() for source in SOURCES.values()),
             *((_PACKAGE / header).read_bytes() for header in HEADERS)]
    root = prefix()
    if root is not None:
        for header in ("include/pinocchio/config.hpp", "include/eigen3/Eigen/src/Core/util/Macros.h"):
            path = root / header
            parts.append(path.read_bytes() if path.is_file() else b"-")
    mujoco = mujoco_prefix()
    parts.append(b"no mujoco" if mujoco is None else (mujoco / "include" / "mujoco" / "mujoco.h").read_bytes())
    return b"\0".join(parts)


def _command(name: str, compiler: str, root: Path, interface: Path, out: Path) -> list[str] | None:
    """The compiler's command line for library ``name``, or None where it cannot be built here (MuJoCo's without
    the mujoco wheel)."""
    source = str(_PACKAGE / SOURCES[name])
    base = [*shlex.split(compiler), *FLAGS, "-include", str(interface), source, "-o", str(out / f"{name}.so")]
    if name == PLANT:
        return [*base, *(f"-D{d}" for d in DEFINES), f"-I{root / 'include'}", f"-I{root / 'include' / 'eigen3'}"]
    mujoco = mujoco_prefix()
    library = _libmujoco(mujoco) if mujoco is not None else None
    if mujoco is None or library is None:
        return None
    return [*base, "-DNDEBUG", f"-I{mujoco / 'include'}", str(library), f"-Wl,-rpath,{mujoco}"]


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
    for name in SOURCES:
        interface = out / f"{name}_interface.h"
        interface.write_text(header(name), encoding="utf-8")
        command = _command(name, compiler, root, interface, out)
        if command is None:
            (out / f"{name}.failed.log").write_text("the mujoco package is not installed", encoding="utf-8")
            continue
        started.append((name, subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)))
    return started


def finish_build(started: list[tuple[str, subprocess.Popen[bytes]]], out: Path) -> None:
    """Wait for :func:`start_build`'s compilers; a failed one leaves its library out and its log in ``out``
    (:func:`failure_log`)."""
    for name, proc in started:
        log, _ = proc.communicate()
        if proc.returncode != 0:
            (out / f"{name}.failed.log").write_bytes(log)


def announce_failures(folder: Path) -> None:
    """One line on stderr for each library that could not be built in ``folder`` (MuJoCo's only where the mujoco
    wheel is installed: without it, not building it is expected)."""
    import sys

    if (plant_log := failure_log(folder)) is not None:
        print(f"rbfcontrol: the compiled plant could not be built ({plant_log}); the plant steps through "
              f"Pinocchio's Python API", file=sys.stderr)
    if mujoco_prefix() is not None and (mujoco_log := failure_log(folder, MUJOCO)) is not None:
        print(f"rbfcontrol: the compiled MuJoCo plant could not be built ({mujoco_log}); MuJoCo steps from Python",
              file=sys.stderr)


def failure_log(folder: Path, name: str = PLANT) -> Path | None:
    """The compiler's log of a library that failed to build in ``folder``, if one did."""
    path = folder / f"{name}.failed.log"
    return path if path.is_file() else None
