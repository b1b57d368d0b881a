"""Each equation of the period once compiled and once in NumPy (docs/architecture.md, "Each equation once"):
the table names both functions of each equation; this checks that they exist, that the equation's tag (a
comment ``# eq. N``) is in those two functions and nowhere else in the package, and that the two give the same
numbers on random inputs (seeded), to round-off.
"""

from __future__ import annotations

import ast
import io
import re
import sys
import tokenize
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.control import kernels as ck
from rbfcontrol.control import reference as ref
from rbfcontrol.control.environment import Wall
from rbfcontrol.control.impedance import ImpedanceModel
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.control.rbf import GaussianLayer
from rbfcontrol.model import kernels as mk

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "rbfcontrol"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
TAG = re.compile(r"^(?:#|//)\s*eq\. (\d+(?:-\d+)?(?: [a-z]+)?)(?::|$)")  # "# eq. 25", "// eq. 22 step"
CPP_FUNCTION = re.compile(r"^[A-Za-z][\w:<>*& ]*?\b(\w+)\(", re.MULTILINE)  # a definition at column 0
ROW = re.compile(r"^\| `eq\. ([^`]+)` \| [^|]+ \| `([^`:]+):([^`]+)` \| `([^`:]+):([^`]+)` \|$", re.MULTILINE)
RTOL = 1e-12  #: [-] a kernel against its NumPy reference: the same arithmetic, summed in another order
CASES = 50  #: random inputs per equation


def _table() -> dict[str, tuple[tuple[str, str], tuple[str, str]]]:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    section = text[text.index("## Each equation once"):]
    return {tag: ((c_file, c_func), (r_file, r_func)) for tag, c_file, c_func, r_file, r_func in ROW.findall(section)}


def _functions(tree: ast.Module) -> list[tuple[str, int, int]]:
    """(qualified name, first line, last line) of every function and method, innermost last."""
    out = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.ClassDef):
                walk(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                out.append((f"{prefix}{child.name}", child.lineno, child.end_lineno or child.lineno))
                walk(child, f"{prefix}{child.name}.")

    walk(tree, "")
    return out


def _cpp_tags(path: Path, found: dict[str, set[tuple[str, str]]]) -> None:
    """The tags of a C++ source (``// eq. N``, a comment to the end of its line), each in the top-level function
    whose definition starts at column 0 before it and whose body (to the ``}`` at column 0) holds it."""
    lines = path.read_text(encoding="utf-8").splitlines()
    current = "<file>"
    for line in lines:
        if (match := CPP_FUNCTION.match(line)) is not None and not line.startswith(("namespace", "extern")):
            current = match.group(1)
        if "//" in line and (tag := TAG.match(line[line.index("//"):].strip())) is not None:
            found.setdefault(tag.group(1), set()).add((path.relative_to(ROOT).as_posix(), current))
        if line == "}":
            current = "<file>"


def _tags() -> dict[str, set[tuple[str, str]]]:
    """Every equation tag in the package's Python and C++: tag -> {(file, the function it is in)}."""
    found: dict[str, set[tuple[str, str]]] = {}
    for path in sorted(PACKAGE.rglob("*.cpp")):
        _cpp_tags(path, found)
    for path in sorted(PACKAGE.rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        functions = _functions(ast.parse(source))
        for token in tokenize.generate_tokens(io.StringIO(source).readline):
            if token.type != tokenize.COMMENT or (match := TAG.match(token.string)) is None:
                continue
            line = token.start[0]
            inside = [name for name, first, last in functions if first <= line <= last]
            where = inside[-1] if inside else "<module>"
            found.setdefault(match.group(1), set()).add((path.relative_to(ROOT).as_posix(), where))
    return found


def test_the_table_names_functions_that_exist() -> None:
    table = _table()
    assert len(table) >= 14, table
    for tag, pair in table.items():
        for file, name in pair:
            path = ROOT / file
            assert path.is_file(), f"eq. {tag}: {file} does not exist"
            text = path.read_text(encoding="utf-8")
            names = ({match.group(1) for match in CPP_FUNCTION.finditer(text)} if path.suffix == ".cpp" else
                     {qualname for qualname, _, _ in _functions(ast.parse(text))})
            assert name in names, f"eq. {tag}: {file} has no function {name}"


def test_each_equations_tag_is_in_its_compiled_and_its_reference_function_only() -> None:
    table, tags = _table(), _tags()
    for tag, pair in table.items():
        assert tags.get(tag) == set(pair), f"eq. {tag}: tagged in {sorted(tags.get(tag, ()))}, the table says {pair}"
    assert set(tags) <= set(table), f"tags the table does not name: {sorted(set(tags) - set(table))}"


def test_the_tag_check_finds_a_tag_in_a_third_place(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check can fail: a copy of eq. 25 tagged in another module is reported."""
    package = tmp_path / "rbfcontrol"
    (package / "sim").mkdir(parents=True)
    (package / "sim" / "copy.py").write_text("def push(x):\n    return 800.0 * x  # eq. 25\n", encoding="utf-8")
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", package)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert _tags() == {"25": {("rbfcontrol/sim/copy.py", "push")}}


# --- each kernel against its reference -------------------------------------------------------------------------
def _close(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=RTOL * max(1.0, float(np.abs(want).max())))


def _eq_2(rng: np.random.Generator) -> None:
    jac, dq, out = rng.normal(size=(6, 7)), rng.normal(size=7), np.empty(3)
    mk.task_velocity(jac, dq, out)
    _close(out, ref.task_velocity(jac, dq))


def _eq_4(rng: np.random.Generator) -> None:
    jac, f, out = rng.normal(size=(6, 7)), rng.normal(size=3), np.empty(7)
    mk.joint_torque(jac, f, out)
    _close(out, ref.joint_torque(jac, f))


def _eq_10_12_basis(rng: np.random.Generator) -> None:
    layer = GaussianLayer(rng.normal(size=(20, 6)), rng.uniform(0.3, 2.0, 20))
    u, out = rng.normal(size=6), np.empty(20)
    ck.gaussian_activations(layer.centres, layer.neg_half_inv_b2, u, out)
    _close(out, layer(u))


def _eq_16(rng: np.random.Generator) -> None:
    model = ImpedanceModel(*rng.uniform(0.5, 2.0, 1), *rng.uniform(10, 60, 1), *rng.uniform(200, 1500, 1))
    x_c, dx_c, ddx_c = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
    f_e, eps = rng.normal(size=3) * 50, rng.normal(size=(2, 3))
    x_d, dx_d, ddx_d = np.empty(3), np.empty(3), np.empty(3)
    ck.impedance_outputs(x_c, dx_c, ddx_c, eps, f_e, 1.0 / model.mass_kg, model.damping_n_s_m, model.stiffness_n_m,
                         x_d, dx_d, ddx_d)
    _close(x_d, x_c - eps[0])
    _close(dx_d, dx_c - eps[1])
    _close(ddx_d, model.acceleration(x_d, dx_d, x_c, dx_c, ddx_c, f_e))


def _eq_16_advance(rng: np.random.Generator) -> None:
    phi, gam = ImpedanceModel(*rng.uniform(0.5, 2.0, 1)).discretize(1e-3)
    eps, f_e, out = rng.normal(size=(2, 3)), rng.normal(size=3) * 50, np.empty((2, 3))
    ck.impedance_advance(phi, gam, eps, f_e, out)
    _close(out, ref.impedance_advance(phi, gam, eps, f_e))


def _eq_18_20(rng: np.random.Generator) -> None:
    x_d, dx_d, ddx_d, x, dx = (rng.normal(size=3) for _ in range(5))
    lam = float(rng.uniform(1, 20))
    e, r, dx_r, ddx_r = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    ck.tracking(x_d, dx_d, ddx_d, x, dx, lam, e, r, dx_r, ddx_r)
    want = ref.tracking_errors(x_d, dx_d, ddx_d, x, dx, lam)
    for got, expected in ((e, want.e), (r, want.r), (dx_r, want.dx_r), (ddx_r, want.ddx_r)):
        _close(got, expected)


def _eq_21_model(rng: np.random.Generator) -> None:
    d, c, g, ddx_r, dx_r, out = (rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=3),
                                 rng.normal(size=3), rng.normal(size=3), np.empty(3))
    ck.model_force(d, c, g, ddx_r, dx_r, out)
    _close(out, ref.model_force(d, c, g, ddx_r, dx_r))


def _eq_21(rng: np.random.Generator) -> None:
    model, f_e, r, out = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) * 0.02, np.empty(3)
    k, k_s = float(rng.uniform(50, 300)), float(rng.uniform(0, 3))
    for boundary in (0.0, 0.01):
        ck.control_law(model, f_e, r, k, k_s, boundary, out)
        _close(out, ref.control_law(model, f_e, r, k, k_s, boundary))


def _eq_13_15_and_23_rates(rng: np.random.Generator) -> None:
    """rbf_control_step's learned matrices against RBFNetworks.matrices, and its rates against rbf_rates."""
    n = 3
    weights = rng.normal(size=9 * 8 + 9 * 6 + 3 * 8)  # D̂_x, Ĉ_x, Ĝ_x on 8, 6 and 8 Gaussians
    networks = RBFNetworks(GaussianLayer(rng.normal(size=(8, n)), np.full(8, 1.2)),
                           GaussianLayer(rng.normal(size=(6, 2 * n)), np.full(6, 1.5)), weights)
    q, dq, x, dx, x_d, dx_d, ddx_d, f_e = (rng.normal(size=k) for k in (n, n, 3, 3, 3, 3, 3, 3))
    lam, k_gain, k_s, gamma, m, n_gain = 8.0, 150.0, 0.5, 0.4, 0.8, 0.6
    wd, wc, wg = networks.split(networks.flat)
    phi_q, phi_z, z, f_x, r = np.empty(8), np.empty(6), np.empty(2 * n), np.empty(3), np.empty(3)
    learned = (np.empty((3, 3)), np.empty((3, 3)), np.empty(3))
    rates = (np.empty((3, 3, 8)), np.empty((3, 3, 6)), np.empty((3, 8)))
    ck.rbf_control_step(q, dq, x, dx, x_d, dx_d, ddx_d, f_e, lam, k_gain, k_s, 0.0, networks.d.layer.centres,
                        networks.d.layer.neg_half_inv_b2, networks.c.layer.centres, networks.c.layer.neg_half_inv_b2,
                        wd, wc, wg, gamma, m, n_gain, phi_q, phi_z, z, f_x, r, *learned, *rates, 0, np.empty(0))
    for got, want in zip(learned, networks.matrices(q, dq), strict=True):  # eq. 13-15
        _close(got, want)
    track = ref.tracking_errors(x_d, dx_d, ddx_d, x, dx, lam)
    phi_q_ref, phi_c_ref = networks.activations(q, dq)
    for got, want in zip(rates, ref.rbf_rates(phi_q_ref[0], phi_c_ref[0], track.r, track.dx_r, track.ddx_r, gamma, m,
                                              n_gain), strict=True):  # eq. 23 rates
        _close(got, want)


def _eq_23_step(rng: np.random.Generator) -> None:
    weights, rates = rng.normal(size=40), rng.normal(size=40) * 10
    for sigma, projection, dead_zone in ((0.0, 0.0, 0.0), (0.05, 0.0, 0.0), (0.0, 3.0, 0.0), (0.02, 3.0, 1e-3)):
        r = rng.normal(size=3) * 2e-3
        got = weights.copy()
        if ck.adapts(r, dead_zone):
            ck.adapt_weights(got, rates, sigma, projection, 1e-3)
        _close(got, ref.adapt_weights(weights, rates, r, sigma, projection, dead_zone, 1e-3))


def _eq_25(rng: np.random.Generator) -> None:
    wall = Wall(position_m=float(rng.uniform(0.5, 1.5)), normal=tuple(rng.normal(size=3)),
                stiffness_n_m=float(rng.uniform(100, 1e4)))
    x = rng.normal(size=3)
    push = ck.wall_push(wall.normal_array, wall.position_m, wall.stiffness_n_m, x)
    _close(push * wall.normal_array, wall.force(x))


def _eq_22(rng: np.random.Generator) -> None:
    """The C++ plant's step (its reaction inside) against Plant's NumPy one, both integrators, pressing into the
    wall or not (tests/test_native_plant.py: to the last bit, on three arms)."""
    from rbfcontrol.model.dh import DHTable
    from rbfcontrol.model.robot import Robot
    from rbfcontrol.sim.plant import Plant

    wall = Wall(position_m=1.0, normal=(1.0, 0.0, 0.0), stiffness_n_m=800.0)
    robot = Robot.from_dh(DHTable.from_preset("paper-3r"))
    q = np.array([0.6, 0.3, -1.1]) + rng.normal(0.0, 0.3, 3)
    dq, tau = rng.normal(0.0, 1.0, 3), rng.normal(0.0, 20.0, 3)
    for integrator in ("rk4", "euler"):
        compiled, numpy_plant = Plant(robot, wall, integrator), Plant(robot, wall, integrator, native=False)
        if not compiled.native:
            pytest.skip("the compiled plant is not built here")
        for got, want in zip(compiled.step(q, dq, tau, 1e-3), numpy_plant.step(q, dq, tau, 1e-3), strict=True):
            _close(got, want)


CHECKS: dict[str, Callable[[np.random.Generator], None]] = {
    "2": _eq_2, "4": _eq_4, "10-12 basis": _eq_10_12_basis, "13-15": _eq_13_15_and_23_rates, "16": _eq_16,
    "16 advance": _eq_16_advance, "18-20": _eq_18_20, "21 model": _eq_21_model, "21": _eq_21,
    "23 rates": _eq_13_15_and_23_rates, "23 step": _eq_23_step, "25": _eq_25, "22 reaction": _eq_22, "22 step": _eq_22,
}


def test_every_equation_of_the_table_has_a_numeric_check() -> None:
    assert set(CHECKS) == set(_table())


@pytest.mark.parametrize("tag", sorted(CHECKS))
def test_the_compiled_implementation_equals_the_reference(tag: str) -> None:
    rng = np.random.default_rng(2026)
    for _ in range(CASES):
        CHECKS[tag](rng)
