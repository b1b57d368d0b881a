"""The package's layout by concept (docs/architecture.md), enforced on the source: every module's imports,
read with :mod:`ast` (nothing is imported to check them), against the rules of the layout.

- the folders in data-flow order: ``model`` < ``control`` < ``sim`` < ``scenario`` < ``sweep`` < the faces
  ``viewer`` < ``app`` (the command line opens the viewer); a module imports only its own folder, the
  bottom modules (``errors``, ``validate``, ``units``, ``files``, ``_version``, ``compiled``) and folders
  earlier in that order;
- nothing outside ``app`` imports ``app``; no module imports the package's ``__init__``;
- no import cycle between modules;
- optional dependencies (matplotlib, meshcat, Dask, Optuna, pyarrow) are imported only by the modules that need
  them, and never at ``import rbfcontrol``;
- no module is much longer than 300 lines.

Each check is a function of the parsed imports, so the tests at the end can show that a broken rule is
named, with the file and the import.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "rbfcontrol"
#: The folders in data-flow order: each may import the ones before it (docs/architecture.md, top to bottom).
ORDER = ("model", "control", "sim", "scenario", "sweep", "viewer", "app")
#: Modules at the bottom, importable by every folder.
BOTTOM = ("errors", "validate", "units", "files", "_version", "compiled", "native")
#: Optional dependencies and the folders whose modules may import them.
OPTIONAL = {"matplotlib": ("app", "sweep"), "meshcat": ("viewer",), "dask": ("sweep",), "distributed": ("sweep",),
            "optuna": ("sweep",), "pyarrow": ("sweep",)}
MAX_LINES = 320  # "a module stays around 300 lines or fewer"


@dataclass(frozen=True)
class Import:
    """``module`` (dotted, inside the package: ``rbfcontrol.sim.loop``) imports ``target`` at ``line``."""

    module: str
    file: str
    line: int
    target: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line} imports {self.target}"


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, root: Path) -> list[Import]:
    """Every import statement of the file (at any depth, under TYPE_CHECKING too), as absolute names."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel = str(path.relative_to(root.parent))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [Import(name, rel, node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                absolute = ".".join(base + ([node.module] if node.module else []))
            else:
                absolute = node.module or ""
            if node.module is None or (node.level and not node.module):  # from . import x: x may be a module
                out += [Import(name, rel, node.lineno, f"{absolute}.{alias.name}") for alias in node.names]
            else:
                out.append(Import(name, rel, node.lineno, absolute))
    return out


def package_imports(root: Path = PACKAGE) -> list[Import]:
    return [imp for path in sorted(root.rglob("*.py")) for imp in imports_of(path, root)]


def _folder(dotted: str, top: str) -> str | None:
    """The layout folder (or bottom module) of a dotted name inside the package, else None."""
    parts = dotted.split(".")
    if parts[0] != top or len(parts) < 2:
        return None
    return parts[1]


def first_level(root: Path = PACKAGE) -> set[str]:
    """The package's folders and top-level modules (``model``, ``errors``, ...)."""
    return {p.stem for p in root.iterdir() if p.suffix == ".py" or (p.is_dir() and (p / "__init__.py").exists())}


def layer_violations(imports: Iterable[Import], known: set[str], top: str = "rbfcontrol") -> list[str]:
    """Imports that go up the data flow, sideways between the faces, or into the package's ``__init__``
    (``known``: the package's folders and top-level modules; any other name comes from ``__init__``)."""
    bad = []
    for imp in imports:
        target = _folder(imp.target, top)
        if imp.target == top or (target is not None and target not in known):
            if imp.module != top:
                bad.append(f"{imp}: no module imports the package's __init__")
            continue
        if target is None:
            continue
        source = _folder(imp.module, top)
        if target in BOTTOM or target == source:
            continue
        if target == "app":
            bad.append(f"{imp}: nothing outside app/ imports app/")
            continue
        if source in (None, *BOTTOM):  # the package __init__ may name anything lazily; the bottom nothing
            if source in BOTTOM:
                bad.append(f"{imp}: the bottom modules ({', '.join(BOTTOM)}) import nothing of ours above them")
            continue
        if target not in ORDER:
            continue
        if ORDER.index(target) > ORDER.index(source):
            bad.append(f"{imp}: {source}/ may not import {target}/ (it comes later in the data flow)")
    return bad


def package_modules(root: Path = PACKAGE) -> set[str]:
    return {module_name(path, root) for path in root.rglob("*.py")}


def cycles(imports: Iterable[Import], modules: set[str], top: str = "rbfcontrol") -> list[list[str]]:
    """Import cycles between the package's ``modules`` (strongly connected components of more than one)."""
    graph: dict[str, set[str]] = {module: set() for module in modules}
    for imp in imports:
        graph.setdefault(imp.module, set())
        if imp.target.split(".")[0] == top and imp.target != top:
            graph[imp.module].add(imp.target)
    nodes = set(graph)
    for targets in graph.values():  # "from .x import y" names x.y: keep the module x
        for target in list(targets):
            if target not in nodes and target.rpartition(".")[0] in nodes:
                targets.discard(target)
                targets.add(target.rpartition(".")[0])
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(node: str) -> None:  # Tarjan's algorithm
        index[node] = low[node] = len(index)
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if nxt not in graph:
                continue
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def optional_violations(imports: Iterable[Import], top: str = "rbfcontrol") -> list[str]:
    bad = []
    for imp in imports:
        dep = imp.target.split(".")[0]
        if dep in OPTIONAL and _folder(imp.module, top) not in OPTIONAL[dep]:
            bad.append(f"{imp}: {dep} is optional: only {', '.join(OPTIONAL[dep])} may import it")
    return bad


# --- the package ---------------------------------------------------------------------------------------
def test_every_folder_imports_only_folders_before_it_in_the_data_flow() -> None:
    assert layer_violations(package_imports(), first_level()) == []


def test_there_is_no_import_cycle_between_modules() -> None:
    assert cycles(package_imports(), package_modules()) == []


def test_optional_dependencies_are_imported_only_by_the_modules_that_need_them() -> None:
    assert optional_violations(package_imports()) == []


def test_importing_rbfcontrol_and_its_simulator_loads_no_optional_dependency() -> None:
    code = ("import sys, rbfcontrol; rbfcontrol.simulate; rbfcontrol.Scenario; rbfcontrol.Robot; "
            f"print(sorted(m for m in {sorted(OPTIONAL)!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "[]"


def test_every_module_stays_around_300_lines_or_fewer() -> None:
    long = {str(p.relative_to(PACKAGE.parent)): n for p in PACKAGE.rglob("*.py")
            if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert long == {}


def test_the_public_names_are_importable_from_the_package() -> None:
    import rbfcontrol

    for name in ("DHTable", "Robot", "Scenario", "simulate", "dh_to_urdf", "RbfControlError", "Result"):
        assert getattr(rbfcontrol, name) is not None, name


# --- the checks themselves fail on broken rules, naming the file and the import --------------------------
def _fake_package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "rbfcontrol"
    for rel, text in {"__init__.py": "", "errors.py": "", **files}.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    for folder in {Path(rel).parts[0] for rel in files if "/" in rel}:
        (root / folder / "__init__.py").touch()
    return root


@pytest.mark.parametrize(("files", "expected"), [
    ({"model/robot.py": "from ..control.rbf import GaussianLayer\n", "control/rbf.py": ""},
     "rbfcontrol/model/robot.py:1 imports rbfcontrol.control.rbf: model/ may not import control/"),
    ({"control/laws.py": "def f():\n    from ..sim.loop import ClosedLoop\n", "sim/loop.py": ""},
     "rbfcontrol/control/laws.py:2 imports rbfcontrol.sim.loop: control/ may not import sim/"),
    ({"sim/loop.py": "from rbfcontrol.scenario.build import build\n", "scenario/build.py": ""},
     "rbfcontrol/sim/loop.py:1 imports rbfcontrol.scenario.build: sim/ may not import scenario/"),
    ({"scenario/build.py": "from ..sweep.engine import run\n", "sweep/engine.py": ""},
     "rbfcontrol/scenario/build.py:1 imports rbfcontrol.sweep.engine: scenario/ may not import sweep/"),
    ({"viewer/scene.py": "from ..app.outputs import read_log\n", "app/outputs.py": ""},
     "rbfcontrol/viewer/scene.py:1 imports rbfcontrol.app.outputs: nothing outside app/ imports app/"),
    ({"sim/loop.py": "from .. import __version__\n"},
     "rbfcontrol/sim/loop.py:1 imports rbfcontrol.__version__: no module imports the package's __init__"),
    ({"sim/loop.py": "import rbfcontrol\n"},
     "rbfcontrol/sim/loop.py:1 imports rbfcontrol: no module imports the package's __init__"),
])
def test_a_broken_layer_rule_is_named_with_its_file_and_import(tmp_path: Path, files: dict[str, str],
                                                               expected: str) -> None:
    root = _fake_package(tmp_path, files)
    found = layer_violations(package_imports(root), first_level(root))
    assert any(v.startswith(expected) for v in found), found


def test_an_import_cycle_is_found(tmp_path: Path) -> None:
    root = _fake_package(tmp_path, {"sim/a.py": "from .b import x\n", "sim/b.py": "from . import a\n"})
    assert cycles(package_imports(root), package_modules(root)) == [["rbfcontrol.sim.a", "rbfcontrol.sim.b"]]


def test_an_optional_dependency_imported_by_the_simulator_is_named(tmp_path: Path) -> None:
    root = _fake_package(tmp_path, {"sim/loop.py": "import matplotlib.pyplot as plt\n"})
    assert optional_violations(package_imports(root)) == [
        "rbfcontrol/sim/loop.py:1 imports matplotlib.pyplot: matplotlib is optional: only app, sweep may import it"]


#: Heavy modules the simulator loads only when it needs them: numba with the first loop (and only without the
#: compiled library), yourdfpy (and trimesh, networkx, scipy with it) only where a URDF is written, not for a
#: cached preset.
HEAVY = ("numba", "yourdfpy", "trimesh", "networkx", "scipy", "matplotlib", "meshcat", "pinocchio.visualize",
         "multiprocessing")


def test_importing_the_simulator_loads_no_heavy_module() -> None:
    code = ("import sys, rbfcontrol; rbfcontrol.simulate; rbfcontrol.Scenario; rbfcontrol.Robot; "
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert done.stdout.strip() == "[]"


def test_a_cached_preset_arm_loads_without_the_urdf_writer(tmp_path: Path) -> None:
    code = ("import sys; from rbfcontrol.model.dh import DHTable; from rbfcontrol.model.robot import Robot; "
            "Robot.from_dh(DHTable.from_preset('paper-3r')); print('yourdfpy' in sys.modules)")
    env = {**__import__("os").environ, "RBFCONTROL_CACHE_DIR": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env,
                           check=True).stdout.strip() for _ in range(2)]
    assert runs == ["True", "False"]  # the first run writes the cache, the second reads it
