"""The kernels' library compiled ahead of time (:mod:`rbfcontrol.compiled`): the paper's run logs the same
arrays to the last bit with it as with numba's just-in-time kernels; a run with it loads neither numba, LLVM
nor SciPy; its ``checked`` mode refuses a call that numba's dispatcher would refuse; a library that cannot be built
or kept falls back to numba with one line, once; an unknown mode is refused by name."""

from __future__ import annotations

import ast
import importlib.machinery
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol import compiled
from rbfcontrol.control import kernels

TIMEOUT_S = 300.0
PACKAGE = Path(compiled.__file__).parent

#: A paper run of 0.5 s in a fresh process, its log saved to argv[1]; prints which of numba, LLVM and SciPy (numba
#: imports it for its BLAS) it loaded.
RUN = """\
import sys
import numpy as np
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

result = simulate(Scenario.load("paper").with_overrides(duration_s=0.5))
arrays = {**result.log, **{f"true_{k}": v for k, v in result.matrices.items()}}
np.savez(sys.argv[1], **{k: v for k, v in arrays.items() if isinstance(v, np.ndarray) and v.dtype.kind == "f"})
print(*sorted(m for m in ("numba", "llvmlite", "scipy") if m in sys.modules))
"""


def _run(tmp_path: Path, kernels_mode: str, **env: str) -> tuple[subprocess.CompletedProcess[str], Path]:
    log = tmp_path / f"{kernels_mode}.npz"
    proc = subprocess.run([sys.executable, "-c", RUN, str(log)], capture_output=True, text=True, timeout=TIMEOUT_S,
                          env={**os.environ, "RBFCONTROL_KERNELS": kernels_mode, **env})
    assert proc.returncode == 0, proc.stderr
    return proc, log


def test_the_paper_run_logs_the_same_bits_with_the_library_as_with_numbas_kernels(tmp_path: Path) -> None:
    """Every logged array to the last bit, but the learned-vs-true log's (MODEL_LOG)."""
    (aot, aot_log), (jit, jit_log) = _run(tmp_path, "aot"), _run(tmp_path, "jit")
    assert aot.stdout.split() == []  # the library's run loaded neither numba, LLVM nor SciPy
    assert jit.stdout.split() == ["llvmlite", "numba", "scipy"]
    with np.load(aot_log) as a, np.load(jit_log) as b:
        assert sorted(a.files) == sorted(b.files) and {"q", "x", "F_e", "tau", "weight_norm", "true_Dx"} <= set(a.files)
        for name in a.files:
            if name in MODEL_LOG:  # the library's run logs them from the C++ model, numba's after the run: round-off
                scale = max(1.0, float(np.nanmax(np.abs(b[name]))))
                np.testing.assert_allclose(a[name], b[name], rtol=0.0, atol=1e-12 * scale, err_msg=name)
                continue
            assert np.array_equal(a[name], b[name], equal_nan=True), name


#: The learned-vs-true log's true matrices and the errors against them. With the library, the fused period computes
#: them each period from the C++ copy of the arm (rbf_plant_dynamics), which ``jit`` mode does not build: it takes
#: them after the run from Pinocchio's RNEA in blocks (rbfcontrol/model/true_matrices.py), the same matrices to
#: round-off (measured: at most 8.6e-15 of their scale, in C_x), not to the bit.
MODEL_LOG = {"true_Dx", "true_Cx", "true_Gx", "err_Dx", "err_Cx", "err_Gx", "rel_err_Dx", "rel_err_Cx", "rel_err_Gx"}


def test_every_module_that_declares_a_kernel_is_in_the_library() -> None:
    declaring = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "kernel":
                declaring.add(".".join(path.relative_to(PACKAGE).with_suffix("").parts))
    assert declaring == set(compiled.KERNEL_MODULES)


def test_the_librarys_key_covers_every_package_module_the_kernel_modules_import_from() -> None:
    """numba compiles the constants a kernel takes from another module into the library: that module's source
    must be part of the key, or an edited threshold would keep loading the old library."""
    imported = set()
    for name in compiled.KERNEL_MODULES:
        path = PACKAGE / f"{name.replace('.', '/')}.py"
        package = name.rsplit(".", 1)[0].split(".")
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join([*base, *(node.module.split(".") if node.module else [])])
                # `from .x import y` imports from x; `from . import x` imports the module x itself
                for module in [target] if node.module else [f"{target}.{alias.name}" for alias in node.names]:
                    imported |= {module} if (PACKAGE / f"{module.replace('.', '/')}.py").is_file() else set()
    assert imported - {"compiled"} - set(compiled.KERNEL_MODULES) == set(compiled.KERNEL_IMPORTS)


def test_the_librarys_key_changes_with_a_kernel_imports_source(tmp_path: Path) -> None:
    """A copy of the package whose step layout differs by one constant gets another key."""
    import shutil

    copy = tmp_path / "rbfcontrol"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__"))
    code = "import rbfcontrol.compiled as c; print(c.source_key())"
    keys = []
    layout = Path("control") / "step_layout.py"
    for edit in ("", "\nSCALARS = SCALARS + 1\n"):
        (copy / layout).write_text((PACKAGE / layout).read_text(encoding="utf-8") + edit, encoding="utf-8")
        keys.append(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                   cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(tmp_path)}).stdout.strip())
    assert keys[0] == compiled.source_key() and keys[1] != keys[0]


def test_a_signature_parses_into_kinds_dimensions_and_contiguity() -> None:
    assert compiled.parse_signature("void(f8[:, :], f8[:], f8, i8, f8[::1], f8[:, :, :])") == [
        ("f8", 2, False), ("f8", 1, False), ("f8", 0, False), ("i8", 0, False), ("f8", 1, True), ("f8", 3, False)]
    with pytest.raises(ValueError, match="'c16'"):
        compiled.parse_signature("void(c16)")


@pytest.mark.skipif(compiled.mode() != "checked" or not compiled.using_library(),
                    reason="the checks wrap the library's functions in 'checked' mode (the test suite's own)")
def test_a_checked_kernel_refuses_what_numbas_dispatcher_refuses_and_computes_the_gaussians() -> None:
    centres, nbq, u, out = np.array([[0.0, 0.0], [1.0, 2.0]]), np.array([-0.5, -2.0]), np.array([1.0, 1.0]), np.empty(2)
    kernels.gaussian_activations(centres, nbq, u, out)
    np.testing.assert_allclose(out, np.exp(np.array([-0.5 * 2.0, -2.0 * 1.0])), rtol=1e-15)
    read_only = out.copy()
    read_only.flags.writeable = False
    wrong = {"int64 centres": (centres.astype(np.int64), nbq, u, out), "2-D u": (centres, nbq, u[None], out),
             "a list": (centres, nbq, [1.0, 1.0], out), "float32 out": (centres, nbq, u, out.astype(np.float32)),
             "read-only out": (centres, nbq, u, read_only), "too few": (centres, nbq, u)}
    for args in wrong.values():
        with pytest.raises(TypeError, match="control_kernels__gaussian_activations"):
            kernels.gaussian_activations(*args)


def test_without_a_c_compiler_a_run_says_so_once_and_uses_numba(tmp_path: Path) -> None:
    env = {"RBFCONTROL_KERNEL_DIR": str(tmp_path / "kernels"), "CC": str(tmp_path / "no-such-cc")}
    first, _ = _run(tmp_path, "aot", **env)
    assert first.stdout.split() == ["llvmlite", "numba", "scipy"]
    lines = first.stderr.splitlines()
    assert lines[0].startswith("rbfcontrol: compiling the kernels") and len(lines) == 2
    assert lines[1].startswith("rbfcontrol: the kernels could not be compiled ahead of time (log: ")
    log = Path(lines[1].split("(log: ")[1].split(")")[0])
    assert "no C compiler" in log.read_text(encoding="utf-8")
    again, _ = _run(tmp_path, "aot", **env)  # not tried again for this source: silent, numba's kernels
    assert again.stderr == "" and again.stdout.split() == ["llvmlite", "numba", "scipy"]


def test_a_kernel_folder_that_cannot_be_made_falls_back_to_numba_with_one_line(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc, _ = _run(tmp_path, "aot", RBFCONTROL_KERNEL_DIR=str(blocker / "kernels"))
    assert proc.stdout.split() == ["llvmlite", "numba", "scipy"]
    assert proc.stderr.startswith("rbfcontrol: the compiled kernels cannot be used from ")
    assert len(proc.stderr.splitlines()) == 1


def test_an_unknown_kernels_mode_is_refused_by_name_with_exit_status_2(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "simulate", "--duration", "0.1", "--out",
                           str(tmp_path / "out"), "--no-figures", "--no-viewer", "--quiet"], capture_output=True,
                          text=True, timeout=TIMEOUT_S, env={**os.environ, "RBFCONTROL_KERNELS": "fast"})
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        "rbfcontrol: error: unknown $RBFCONTROL_KERNELS value 'fast'; known: aot, checked, jit"]


def test_a_kernels_library_that_cannot_be_loaded_falls_back_to_numba_with_one_line(tmp_path: Path) -> None:
    """A library of another version or a damaged file where this version's belongs: one line, numba's kernels."""
    key = subprocess.run([sys.executable, "-c", "from rbfcontrol import compiled; print(compiled.source_key())"],
                         capture_output=True, text=True, timeout=TIMEOUT_S, check=True).stdout.strip()
    folder = tmp_path / "kernels" / key
    folder.mkdir(parents=True)
    (folder / f"{compiled.LIBRARY}{importlib.machinery.EXTENSION_SUFFIXES[0]}").write_bytes(b"not this version")
    env = {**os.environ, "RBFCONTROL_KERNELS": "aot", "RBFCONTROL_KERNEL_DIR": str(tmp_path / "kernels")}
    proc = subprocess.run([sys.executable, "-c", "from rbfcontrol import compiled; print(compiled.using_library())"],
                          capture_output=True, text=True, timeout=TIMEOUT_S, env=env)
    assert proc.returncode == 0 and proc.stdout.strip() == "False", proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"rbfcontrol: the compiled kernels cannot be used from {folder}")
