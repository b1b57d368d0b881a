"""The compiled plant (rbfcontrol/sim/engine/native_plant.py, sim/engine/plant_step.cpp) against the plant on
Pinocchio's Python API as the second implementation: the same RK4 steps to the last bit, against the wall and in free
space, on the paper's arm, the UR5 and the Panda; the same paper run bit for bit; a payload (which changes the
model in place) rebuilds the compiled plant's copy, in the loop or outside it; an arm, a subclass or a build it does
not support keeps the Python plant."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol import native
from rbfcontrol.control.environment import Wall
from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.engine import native_plant
from rbfcontrol.sim.plant import Plant, add_payload

pytestmark = pytest.mark.skipif(native_plant._library() is None, reason="the compiled plant was not built here")
STATES = 200


def _state(rng: np.random.Generator, q_path: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State ``s`` of a test's sample: (q [rad], q̇ [rad/s], τ [N m]), q near the planned path ``q_path`` for odd
    ``s`` (half of them pressing into the wall) and far from it for even ``s``."""
    n = q_path.shape[1]
    q = q_path[rng.integers(len(q_path))] + rng.normal(0.0, 0.02 if s % 2 else 0.5, n)
    return q, rng.normal(0.0, 1.0, n), rng.normal(0.0, 20.0, n)


@pytest.mark.parametrize("name", ["paper", "ur5-wall", "panda-wall"])
@pytest.mark.parametrize("with_wall", [True, False])
@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_a_compiled_step_is_the_python_plants_to_the_last_bit(name: str, with_wall: bool, integrator: str) -> None:
    scenario = Scenario.load(name)
    robot = make_robot(scenario)
    wall = scenario.wall if with_wall else None
    compiled, python = Plant(robot, wall, integrator), Plant(make_robot(scenario), wall, integrator, native=False)
    assert compiled.native and not python.native
    rng = np.random.default_rng(7)
    parts = build(apply_overrides(scenario, {"simulation.duration": 0.01}))
    q_path = parts.plan.q_path_rad
    touching = 0
    for s in range(STATES):
        q, dq, tau = _state(rng, q_path, s)
        h = float(rng.choice([1e-3, 2.5e-4]))
        mine, theirs = compiled.step(q, dq, tau, h), python.step(q, dq, tau, h)
        assert np.array_equal(mine[0], theirs[0]) and np.array_equal(mine[1], theirs[1]), (s, mine, theirs)
        if wall is not None:
            touching += wall.penetration_m(robot.position(q)) > 0
    assert wall is None or 10 < touching < STATES  # both sides of the wall were stepped


@pytest.mark.parametrize("name", ["paper", "ur5-wall", "panda-wall"])
def test_the_compiled_dynamics_are_pinocchios_python_apis(name: str) -> None:
    """D, C, G and the tip's J̇ of the C++ model copy against crba, computeCoriolisMatrix, computeGeneralizedGravity
    and getFrameJacobianTimeVariation from Python, on random states: the same algorithms on the same model, so
    the bound is the last bits (2 ulp of the largest entry); D symmetric as the binding returns it, and the
    property that ties C to D, Ḋ = C + Cᵀ (Ḋ by central differences along q̇)."""
    import pinocchio as pin

    parts = build(Scenario.load(name).with_overrides(duration_s=0.1))
    robot = parts.robot
    step = native_plant.NativeStep.of(robot, None)
    assert step is not None
    rng = np.random.default_rng(11)
    model, data = robot.model, robot.data
    for s in range(20):
        q, dq, _ = _state(rng, parts.plan.q_path_rad, s)
        mass, coriolis, gravity, jac_dot = step.dynamics(q, dq)
        ref_mass = np.array(pin.crba(model, data, q))
        ref_coriolis = np.array(pin.computeCoriolisMatrix(model, data, q, dq))
        ref_gravity = np.array(pin.computeGeneralizedGravity(model, data, q))
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        ref_jac_dot = pin.getFrameJacobianTimeVariation(model, data, robot.ee_id, lwa)
        for got, want in ((mass, ref_mass), (coriolis, ref_coriolis), (gravity, ref_gravity), (jac_dot, ref_jac_dot)):
            np.testing.assert_allclose(got, want, rtol=0.0, atol=4.5e-16 * max(1.0, np.abs(want).max()))
        np.testing.assert_array_equal(mass, mass.T)
        h = 1e-6  # [s]
        mass_dot = (np.array(pin.crba(model, data, q + h * dq)) - np.array(pin.crba(model, data, q - h * dq))) / (2 * h)
        np.testing.assert_allclose(mass_dot, coriolis + coriolis.T, rtol=0.0, atol=1e-7 * np.abs(mass).max())


def test_the_measurements_jacobian_serves_the_next_step_at_its_own_configuration_alone() -> None:
    """The compiled plant's first RK4 stage takes the J and tip of the last measurement (rbf_plant_kinematics)
    where the step starts at the measured configuration, bit for bit, and computes them where it does not."""
    scenario = Scenario.load("paper")
    robot, wall = make_robot(scenario), scenario.wall
    compiled, python = Plant(robot, wall), Plant(make_robot(scenario), wall, native=False)
    step = compiled.compiled_step
    assert step is not None
    rng = np.random.default_rng(11)
    q_path = build(apply_overrides(scenario, {"simulation.duration": 0.01})).plan.q_path_rad
    jac, tip = np.zeros((6, robot.n), order="F"), np.zeros(3)
    touching = 0
    for s in range(STATES):
        q, dq, tau = _state(rng, q_path, s)
        measured = q if s // 2 % 2 else q + rng.normal(0.0, 0.05, robot.n)  # the step's own q, or another one
        step.kinematics(measured, jac, tip)
        np.testing.assert_allclose(tip, robot.position(measured), rtol=0.0, atol=1e-12)  # [m]
        mine, theirs = step.step(q, dq, tau, 1e-3), python.step(q, dq, tau, 1e-3)
        assert np.array_equal(mine[0], theirs[0]) and np.array_equal(mine[1], theirs[1]), (s, mine, theirs)
        touching += wall.penetration_m(robot.position(q)) > 0
    assert 10 < touching < STATES - 10  # both sides of the wall, each with its own and another measurement


def test_the_paper_run_is_the_same_bits_with_either_plant() -> None:
    scenario = apply_overrides(Scenario.load("paper"), {"simulation.duration": 2.0})
    runs = []
    for use_native in (True, False):
        parts = build(scenario)
        parts.plant = Plant(parts.robot, scenario.wall, native=use_native)
        assert parts.plant.native == use_native
        runs.append(parts.loop().run())
    for key, theirs in runs[1].log.items():
        assert np.array_equal(runs[0].log[key], theirs, equal_nan=True), key


def test_a_payload_rebuilds_the_compiled_plants_copy_of_the_model_at_its_time() -> None:
    scenario = apply_overrides(Scenario.load("fault-payload"), {"simulation.duration": 5.5})
    runs, plants = [], []
    for use_native in (True, False):
        parts = build(scenario)
        parts.plant = Plant(parts.robot, scenario.wall, native=use_native)
        assert parts.plant.native == use_native  # before the payload
        plants.append(parts.plant)
        runs.append(parts.loop().run())
    assert scenario.payload is not None and scenario.payload.time_s < 5.5
    assert plants[0].native  # still, on the model with the payload
    for key, theirs in runs[1].log.items():
        assert np.array_equal(runs[0].log[key], theirs, equal_nan=True), key


def test_a_payload_added_outside_the_loop_reaches_the_next_step() -> None:
    scenario = Scenario.load("paper")
    robot, twin = make_robot(scenario), make_robot(scenario)
    compiled, python = Plant(robot, scenario.wall), Plant(twin, scenario.wall, native=False)
    q, dq, tau = np.array([0.3, 0.8, -0.6]), np.array([0.2, -0.1, 0.4]), np.array([5.0, -3.0, 1.0])
    assert compiled.native
    for arm in (robot, twin):
        add_payload(arm, 0.5, np.zeros(3))
    mine, theirs = compiled.step(q, dq, tau, 1e-3), python.step(q, dq, tau, 1e-3)
    assert compiled.native  # its copy of the model rebuilt with the payload
    assert np.array_equal(mine[1], theirs[1])
    before = Plant(make_robot(scenario), scenario.wall, native=False).step(q, dq, tau, 1e-3)
    assert np.abs(mine[1] - before[1]).max() > 1e-3  # [rad/s] the payload moved the step


class _Damped(Plant):
    """A plant with a joint damping of its own, on top of Plant.accel."""

    def accel(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return super().accel(q, dq, tau - 2.0 * dq)


def test_a_subclass_that_overrides_the_dynamics_keeps_them() -> None:
    robot = make_robot(Scenario.load("paper"))
    assert not _Damped(robot, None).native and _Damped(robot, None).compiled_step is None


def test_an_arm_with_a_joint_it_does_not_support_keeps_the_python_plant(monkeypatch: pytest.MonkeyPatch) -> None:
    robot = make_robot(Scenario.load("paper"))
    monkeypatch.setattr(native_plant, "JOINT_KINDS", {"JointModelRX": 0, "JointModelRY": 1})  # the paper's are RZ
    assert not Plant(robot, Wall(normal=(1.0, 0.0, 0.0), position_m=1.0, stiffness_n_m=800.0)).native


def test_without_a_cpp_compiler_the_build_leaves_a_log_naming_it(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-c++"))
    assert native.start_build(tmp_path) == []
    log = native.failure_log(tmp_path)
    assert log is not None and "no C++ compiler" in log.read_text(encoding="utf-8")


# --- the C interface, declared once (rbfcontrol/native.py's INTERFACE) -----------------------------------------
_DEFINITION = re.compile(r"^(void \*|void|int) (rbf_plant_\w+)\(([^)]*)\)", re.MULTILINE)


def _definitions(source: str) -> dict[str, tuple[str, tuple[tuple[str, str], ...]]]:
    """The C functions plant_step.cpp defines in its extern "C" block, as (result, ((name, type), ...))."""
    block = source[source.index('extern "C" {'):]
    out = {}
    for result, name, params in _DEFINITION.findall(block):
        args = []
        for param in " ".join(params.split()).split(", "):
            kind, _, arg = param.rpartition(" ")
            args.append((arg.lstrip("*"), (kind + " *" if arg.startswith("*") else kind).replace("  ", " ")))
        out[name] = (result, tuple(args))
    return out


def test_the_cpp_defines_the_declared_interface_and_nothing_else() -> None:
    source = (Path(native.__file__).parent / native.SOURCES[native.PLANT]).read_text(encoding="utf-8")
    assert _definitions(source) == native.INTERFACE[native.PLANT]
    header = native.header(native.PLANT)
    assert ("int rbf_plant_step(void * handle, double * q, double * dq, const double * tau, double h, int substeps, "
            "int integrator);") in header


def test_the_bindings_come_from_the_declared_interface() -> None:
    lib = native_plant._library()
    assert lib is not None
    assert lib.rbf_plant_step.argtypes == [ctypes.c_void_p] * 4 + [ctypes.c_double, ctypes.c_int, ctypes.c_int]
    assert lib.rbf_plant_step.restype is ctypes.c_int and lib.rbf_plant_free.restype is None
    pytest.importorskip("numba")  # the kernels' side: the LLVM type of the same function
    from rbfcontrol.sim.engine.native_call import function_type

    assert str(function_type("rbf_plant_step")) == "i32 (i8*, double*, double*, double*, double, i32, i32)"


def test_a_definition_that_differs_from_the_declared_interface_does_not_compile(tmp_path: Path) -> None:
    """The C++ is compiled with native.header's declarations included first: a definition whose types differ (here
    the declaration says ``double substeps``) is a conflicting declaration, an error of the compiler (a syntax
    check: ~20 s of one core)."""
    compiler = shutil.which("c++")
    root = native.prefix()
    if compiler is None or root is None:
        pytest.skip("no C++ compiler or no Pinocchio headers here")
    wrong = tmp_path / "interface.h"
    wrong.write_text(native.header(native.PLANT).replace("double h, int substeps", "double h, double substeps"))
    proc = subprocess.run([compiler, *native.FLAGS, *(f"-D{d}" for d in native.DEFINES), f"-I{root / 'include'}",
                           f"-I{root / 'include' / 'eigen3'}", "-include", str(wrong), "-fsyntax-only",
                           str(Path(native.__file__).parent / native.SOURCES[native.PLANT])],
                          capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode != 0 and "conflicting declaration of C function" in proc.stderr, proc.stderr[-2000:]


# --- each way the build can fail: one line, and the plant on Pinocchio's Python API -------------------------
def test_a_cpp_compile_error_leaves_its_log_and_no_library(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    broken = tmp_path / "broken-c++"
    broken.write_text("#!/bin/sh\necho 'plant_step.cpp:1:1: error: this compiler fails on purpose' >&2\nexit 1\n")
    broken.chmod(0o755)
    monkeypatch.setenv("CXX", str(broken))
    native.finish_build(native.start_build(tmp_path), tmp_path)
    log = native.failure_log(tmp_path)
    assert log is not None and "fails on purpose" in log.read_text(encoding="utf-8")
    assert not (tmp_path / f"{native.PLANT}.so").exists()


def test_a_plant_library_that_cannot_be_loaded_says_so_in_one_line_and_the_plant_stays_on_python(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    """A library of another version or a damaged file in the kernels' folder: ctypes cannot load it."""
    foreign = tmp_path / f"{native.PLANT}.so"
    foreign.write_bytes(b"\x7fELF not a library of this version")
    monkeypatch.setattr(native_plant.compiled, "native_library", lambda name: foreign)
    native_plant._library.cache_clear()
    try:
        assert native_plant._library() is None
        lines = capsys.readouterr().err.splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"rbfcontrol: the compiled plant {foreign} cannot be loaded")
        robot = make_robot(Scenario.load("paper"))
        plant = Plant(robot, None)
        assert not plant.native and plant.engine_gap is not None and plant.engine_gap.feature == "library"
    finally:
        native_plant._library.cache_clear()
