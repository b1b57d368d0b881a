"""The package's compiled kernels: one library compiled ahead of time, or numba's just-in-time compiler.

Every function decorated with :func:`kernel` (in the modules of ``KERNEL_MODULES``) carries an explicit
signature of float64 arrays and scalars, and releases the GIL. numba's start cost each process about a second
(import 0.4 s, CPU target 0.35 s, SciPy's BLAS 0.2 s, caches 0.1 s) and ~130 MiB of its 230 MiB peak, so the
kernels are compiled once, by numba's ``pycc``, into one extension module in a cache folder, which loads in a
millisecond without numba or LLVM: the same compiler, the same source, the same logs to the last bit.

``$RBFCONTROL_KERNELS`` chooses:

- ``aot`` (the default): the library, built by the first process that needs it (one to three minutes, once for
  each change of the kernels' source, numba, NumPy or Python), in ``$RBFCONTROL_KERNEL_DIR``, else
  ``$XDG_CACHE_HOME/rbfcontrol/kernels``, else ``~/.cache/rbfcontrol/kernels``. Where it cannot be built (no C
  compiler, a folder that cannot be written) the process says so in one line and uses ``jit``; the
  compiler's log stays beside the library's folder, and later processes use ``jit`` without trying again.
- ``checked``: the library, each call checking its arguments against the signature first. The library's
  functions do not check (an int64 or 2-D array where a float64 vector is due is read as one, or crashes),
  which numba's dispatcher does: the kernels are internal and their callers pass arrays they made, and the
  test suite runs in this mode, so that a call of the wrong type fails there with a TypeError.
- ``jit``: numba's dispatcher, compiled or loaded from its cache at import; it checks every call's types.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from . import native
from .errors import UnknownNameError

ENV_MODE, ENV_DIR = "RBFCONTROL_KERNELS", "RBFCONTROL_KERNEL_DIR"
MODES = ("aot", "checked", "jit")
#: The modules whose kernels the library holds (a test checks that it names every module using ``kernel``).
KERNEL_MODULES = ("control.kernels", "control.law_kernels", "model.kernels", "model.chain", "sim.kernels",
                  "model.true_matrices", "control.parametric_kernels", "control.torque_step",
                  "sim.engine.parametric_period", "sim.engine.period_kernels")
#: The package's modules the kernel modules import from (numba compiles the constants they take from them into
#: the library, so their source is part of its key too; a test checks the list against the imports).
KERNEL_IMPORTS = ("model.robot", "sim.engine.native_call", "control.step_layout")
LIBRARY = "_rbfcontrol_kernels"
BUILD_TIMEOUT_S = 900.0  # [s] a 2-core machine builds the library and the C++ plant in 1-3 minutes
_PACKAGE = Path(__file__).resolve().parent
_BUILDING = "build"  # the mode of the builder's own process (python -m rbfcontrol.compiled FOLDER)
_BUILT: list[tuple[str, str, Any]] = []  # (export name, signature, numba dispatcher) in the builder


def mode() -> str:
    """The kernels' mode (module docstring), from ``$RBFCONTROL_KERNELS``; an unknown value is refused."""
    value = os.environ.get(ENV_MODE, "aot") or "aot"
    if value not in (*MODES, _BUILDING):
        raise UnknownNameError(f"${ENV_MODE} value", value, MODES)
    return value


def kernel_dir() -> Path:
    """The folder of the compiled libraries (module docstring)."""
    if os.environ.get(ENV_DIR):
        return Path(os.environ[ENV_DIR])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "rbfcontrol" / "kernels"


def source_key() -> str:
    """The SHA-256 (16 hex digits) of what the library is made from: the source of this module, of the kernel
    modules and of their imports, numba's, llvmlite's, NumPy's and Python's versions, the machine's architecture."""
    digest = hashlib.sha256()
    for name in ("compiled", *KERNEL_MODULES, *KERNEL_IMPORTS):
        digest.update((_PACKAGE / f"{name.replace('.', '/')}.py").read_bytes())
    for dist in ("numba", "llvmlite"):  # their versioneer files (importlib.metadata takes ~30 ms a package)
        spec = importlib.util.find_spec(dist)
        if spec is not None and spec.origin is not None:
            origin = Path(spec.origin)
            stamp = origin.with_name("_version.py")
            info = origin.stat()
            digest.update(stamp.read_bytes() if stamp.is_file() else f"{info.st_size} {info.st_mtime_ns}".encode())
    digest.update(f"{np.__version__} {sys.version} {sys.platform} {platform.machine()}".encode())
    digest.update(native.stamp())  # the C++ built beside the kernels
    return digest.hexdigest()[:16]


def kernel(signature: str) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorate a kernel with its numba signature (``"void(f8[:, :], f8[:], f8)"``): the function of the
    library, checked or not, or numba's dispatcher, by :func:`mode`."""

    def decorate(func: Callable[..., Any]) -> Callable[..., Any]:
        name = export_name(func)
        kind, library = _state()
        if library is not None:
            compiled = getattr(library, name)
            return _checked(compiled, signature, name) if kind == "checked" else compiled
        from numba import njit

        if kind == _BUILDING:  # compiled by pycc from the signature, not here
            dispatcher = njit(func)
            _BUILT.append((name, signature, dispatcher))
            return dispatcher
        return njit(signature, cache=True, nogil=True)(func)

    return decorate


def export_name(func: Callable[..., Any]) -> str:
    """The library's name of a kernel: ``control_kernels__gaussian_activations``."""
    return f"{func.__module__.removeprefix('rbfcontrol.').replace('.', '_')}__{func.__name__}"


def native_library(name: str) -> Path | None:
    """The C++ library ``name`` (:mod:`rbfcontrol.native`) built beside this process's kernels' library, or
    None (``jit`` mode, or it was not built)."""
    library = _state()[1]
    if library is None or library.__file__ is None:
        return None
    path = Path(library.__file__).with_name(f"{name}.so")
    return path if path.is_file() else None


def using_library() -> bool:
    """Whether this process's kernels come from the library (loading them costs no numba start)."""
    return _state()[1] is not None


@cache
def _state() -> tuple[str, ModuleType | None]:
    """This process's mode (read once: every kernel of a process comes from the same place) and its library
    (built first if it is missing), or None in ``jit`` mode or where it cannot be built or loaded: then one
    line says why, and numba's kernels are used."""
    kind = mode()
    if kind in ("jit", _BUILDING):
        return kind, None
    folder: Path | str = "the cache folder"
    try:
        folder = kernel_dir() / source_key()
        found = _find(folder) or _build(folder)
        if found is None:
            return kind, None
        loader = importlib.machinery.ExtensionFileLoader(LIBRARY, str(found))
        module = importlib.util.module_from_spec(importlib.machinery.ModuleSpec(LIBRARY, loader, origin=str(found)))
        loader.exec_module(module)
    except (OSError, ImportError, RuntimeError) as err:  # no home, a folder that cannot be written, a bad file
        why = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        print(f"rbfcontrol: the compiled kernels cannot be used from {folder} ({why}); using numba's just-in-time "
              f"compiler", file=sys.stderr)
        return kind, None
    return kind, module


def _find(folder: Path) -> Path | None:
    """The library's file in ``folder``, if there is one."""
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        if (folder / f"{LIBRARY}{suffix}").is_file():
            return folder / f"{LIBRARY}{suffix}"
    return None


def _build(folder: Path) -> Path | None:
    """Build the library into ``folder`` (one process at a time; the others wait for it). None when it
    failed: a failure of the builder itself (no compiler, a compiler error) is kept in ``folder``.failed.log
    and not tried again for this source; a build that was killed or timed out is tried again next time."""
    failed = folder.with_name(folder.name + ".failed.log")
    folder.parent.mkdir(parents=True, exist_ok=True)
    with _locked(folder.parent / ".lock"):
        found = _find(folder)
        if found is not None or failed.exists():
            return found
        print(f"rbfcontrol: compiling the kernels and the plant, once for this version (one to three minutes), "
              f"into {folder}/",
              file=sys.stderr, flush=True)
        start = time.perf_counter()
        scratch = Path(tempfile.mkdtemp(prefix=".build-", dir=folder.parent))
        try:
            env = {**os.environ, ENV_MODE: _BUILDING,
                   "PYTHONPATH": os.pathsep.join(filter(None, [str(_PACKAGE.parent), os.environ.get("PYTHONPATH")]))}
            try:  # from the package's own folder: `-m` looks in the working folder first
                proc = subprocess.run([sys.executable, "-m", "rbfcontrol.compiled", str(scratch)], env=env,
                                      cwd=_PACKAGE.parent, capture_output=True, text=True, errors="replace",
                                      timeout=BUILD_TIMEOUT_S, check=False)
                log, lasting = proc.stdout + proc.stderr, proc.returncode > 0
            except subprocess.TimeoutExpired:
                log, lasting = f"the build took more than {BUILD_TIMEOUT_S:.0f} s", False
            built = (scratch / "key").read_text(encoding="utf-8") if (scratch / "key").is_file() else None
            if built != folder.name or _find(scratch) is None:  # failed, or built from a source edited meanwhile
                if lasting:
                    failed.write_text(log, encoding="utf-8")
                where = f"log: {failed}" if lasting else "it will be tried again"
                print(f"rbfcontrol: the kernels could not be compiled ahead of time ({where}); using numba's "
                      f"just-in-time compiler", file=sys.stderr)
                return None
            scratch.chmod(0o755)  # mkdtemp's folder is the owner's alone
            os.replace(scratch, folder)
        finally:
            shutil.rmtree(scratch, ignore_errors=True)
        print(f"rbfcontrol: kernels compiled in {time.perf_counter() - start:.0f} s", file=sys.stderr)
        native.announce_failures(folder)
        return _find(folder)


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (fcntl; no lock where there is none)."""
    try:
        import fcntl
    except ImportError:  # not a POSIX system
        yield
        return
    with open(path, "a+b") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


_ARG = re.compile(r"(f8|i8|b1)(\[[:, 1]*\])?$")


def parse_signature(signature: str) -> list[tuple[str, int, bool]]:
    """A signature's arguments as (scalar type, number of dimensions (0: a scalar), C-contiguous)."""
    inner = signature[signature.index("(") + 1: signature.rindex(")")]
    args, depth, start = [], 0, 0
    for i, char in enumerate(inner + ","):
        depth += char == "["
        depth -= char == "]"
        if char == "," and depth == 0:
            text = inner[start:i].strip()
            start = i + 1
            match = _ARG.match(text)
            if match is None:
                raise ValueError(f"argument {text!r} of kernel signature {signature!r}")
            dims = match.group(2) or ""
            args.append((match.group(1), dims.count(",") + 1 if dims else 0, dims.endswith("::1]")))
    return args


_DTYPES = {"f8": np.dtype(np.float64), "i8": np.dtype(np.int64), "b1": np.dtype(np.bool_)}
_SCALARS: dict[str, tuple[type, ...]] = {"f8": (int, float, np.integer, np.floating), "i8": (int, np.integer),
                                         "b1": (bool, np.bool_)}


def _checked(compiled: Callable[..., Any], signature: str, name: str) -> Callable[..., Any]:
    """``compiled`` behind a check of its arguments against ``signature`` (numba's dispatcher's TypeError)."""
    spec = [(kind, ndim, contiguous, f"{kind}[{', '.join([':'] * ndim)}]" if ndim else kind)
            for kind, ndim, contiguous in parse_signature(signature)]

    def call(*args: Any) -> Any:
        if len(args) != len(spec):
            raise TypeError(f"{name} takes {len(spec)} arguments, got {len(args)}")
        for position, (value, (kind, ndim, contiguous, wanted)) in enumerate(zip(args, spec, strict=True)):
            if ndim:
                ok = (isinstance(value, np.ndarray) and value.dtype == _DTYPES[kind] and value.ndim == ndim
                      and value.flags.writeable and (value.flags.c_contiguous or not contiguous))
            else:
                ok = isinstance(value, _SCALARS[kind])
            if not ok:
                got = f"{type(value).__name__} {getattr(value, 'dtype', '')} {getattr(value, 'shape', '')}"
                raise TypeError(f"{name}: argument {position} must be {wanted}, got {got.rstrip()}")
        return compiled(*args)

    call.__name__ = call.__qualname__ = name
    return call


def _build_library(out: Path) -> None:
    """The builder's body: import the kernel modules (each kernel a lazy numba dispatcher), export each under
    :func:`export_name` with its signature, and compile them into one extension in ``out``."""
    import importlib
    import shlex
    import sysconfig
    import warnings

    compiler = os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc"  # as setuptools picks it
    if not compiler.split() or shutil.which(shlex.split(compiler)[0]) is None:
        raise SystemExit(f"no C compiler: {compiler!r} is not on PATH")  # at once, not after LLVM's minute
    warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
    from numba.pycc import CC
    from numba.pycc import compiler as pycc_compiler

    class _ReleasingTheGIL(pycc_compiler.Flags):  # each wrapper releases the GIL, as njit(nogil=True): a batch's
        def __init__(self, *args: Any, **kwargs: Any) -> None:  # threads (sim/batch.py); pycc has no option
            super().__init__(*args, **kwargs)
            self.release_gil = True  # type: ignore[assignment]

    pycc_compiler.Flags = _ReleasingTheGIL  # type: ignore[misc]

    key = source_key()  # of the source this process compiles, before it reads it
    for name in KERNEL_MODULES:
        importlib.import_module(f"rbfcontrol.{name}")
    library = CC(LIBRARY)
    library.output_dir = str(out)
    for name, signature, dispatcher in _BUILT:
        library.export(name, signature)(dispatcher.py_func)
    started = native.start_build(out)  # the C++ compiler on the other core, while numba compiles
    library.compile()
    native.finish_build(started, out)
    if source_key() == key:  # not edited while it compiled: the parent installs it under this key only
        (out / "key").write_text(key, encoding="utf-8")


if __name__ == "__main__":  # the kernel modules register with the imported module, not with __main__
    from rbfcontrol.compiled import _build_library as build_library

    build_library(Path(sys.argv[1]))
