"""Robot (Pinocchio): Jacobians against finite differences, properties of the joint-space and workspace
dynamics (paper eqs. 1-8, eq. 7 corrected)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from tables import ALL_TABLES, load_table, robot_of, table_path, truncated_table

from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot

STEP = 1e-6  # [rad] central-difference step (error ~ STEP² ≈ 1e-12 relative, round-off ~ 1e-10)
FD_TOL = 1e-7  # [-] relative error allowed between an analytic derivative and its central difference
SYM_TOL = 1e-12  # [-] relative asymmetry allowed in D and D_x
IDENTITY_TOL = 1e-9  # [-] relative error of the workspace identity (exact algebra, round-off only)
N_CONFIGS = 10  # random configurations per table
MAX_TEST_CONDITION = 50.0  # [-] configurations drawn for workspace tests stay this far from singular

#: 3-joint arms, for the workspace matrices: the two paper presets and a made-up modified-DH arm with
#: full inertia tensors (first three links of the made-up table).
WORKSPACE_TABLES = ["paper-3r", "paper-3r-printed", "made_up_modified[:3]", "made_up_standard[:3]"]


def _robot(name: str, folder: Path) -> Robot:
    if name.endswith("[:3]"):
        return Robot.from_dh(truncated_table(name.removesuffix("[:3]"), 3, folder))
    return robot_of(name, folder)


def _rel(err: np.ndarray, scale: np.ndarray) -> float:
    return float(np.abs(err).max() / max(float(np.abs(scale).max()), 1e-300))


def _state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.uniform(-math.pi, math.pi, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-3.0, 3.0, n)


def _regular_state(robot: Robot, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    while True:
        q, dq, ddq = _state(rng, robot.n)
        if robot.condition_number(q) < MAX_TEST_CONDITION:
            return q, dq, ddq


@pytest.fixture(scope="module")
def robots(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Robot]:
    folder = tmp_path_factory.mktemp("tables")
    return {name: _robot(name, folder) for name in [*ALL_TABLES, *WORKSPACE_TABLES]}


# --- kinematics ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALL_TABLES)
def test_jacobian_matches_finite_differences_of_position(name: str, robots: dict[str, Robot],
                                                         rng: np.random.Generator) -> None:
    robot = robots[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, _, _ = _state(rng, robot.n)
        jac = robot.jacobian(q)
        assert jac.shape == (3, robot.n)
        numeric = np.column_stack([(robot.position(q + STEP * e) - robot.position(q - STEP * e)) / (2 * STEP)
                                   for e in np.eye(robot.n)])
        worst = max(worst, _rel(jac - numeric, jac))
    assert worst <= FD_TOL, f"{name}: relative error {worst:.3g}"


@pytest.mark.parametrize("name", ALL_TABLES)
def test_jacobian_dot_matches_central_differences_of_jacobian_along_velocity(
        name: str, robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """J̇(q, q̇) = d/dt J(q + t q̇) at t = 0 (pinocchio#2141 had this wrong in older releases)."""
    robot = robots[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, robot.n)
        numeric = (robot.jacobian(q + STEP * dq) - robot.jacobian(q - STEP * dq)) / (2 * STEP)
        worst = max(worst, _rel(robot.jacobian_dot(q, dq) - numeric, numeric))
    assert worst <= FD_TOL, f"{name}: relative error {worst:.3g}"


@pytest.mark.parametrize("name", ALL_TABLES)
def test_position_is_the_dh_tool_frame(name: str, robots: dict[str, Robot], tmp_path: Path,
                                       rng: np.random.Generator) -> None:
    table = load_table(table_path(name, tmp_path))
    for _ in range(N_CONFIGS):
        q, _, _ = _state(rng, table.n)
        np.testing.assert_allclose(robots[name].position(q), table.forward_kinematics(q)[:3, 3], rtol=0,
                                   atol=1e-12)


def test_robot_from_urdf_file_equals_robot_from_dh(tmp_path: Path, rng: np.random.Generator) -> None:
    from rbfcontrol.model.urdf import dh_to_urdf

    table = DHTable.from_preset("paper-3r")
    path = tmp_path / "arm.urdf"
    path.write_text(dh_to_urdf(table))
    from_dh = Robot.from_dh(table)
    from_file, from_text = Robot.from_urdf(path), Robot.from_urdf(path.read_text())
    q, dq, _ = _state(rng, 3)
    for robot in (from_file, from_text):
        for got, expected in zip(robot.joint_dynamics(q, dq), from_dh.joint_dynamics(q, dq), strict=True):
            np.testing.assert_array_equal(got, expected)


# --- joint space -----------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALL_TABLES)
def test_mass_matrix_is_symmetric_positive_definite(name: str, robots: dict[str, Robot],
                                                    rng: np.random.Generator) -> None:
    robot = robots[name]
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, robot.n)
        mass, _, _ = robot.joint_dynamics(q, dq)
        assert _rel(mass - mass.T, mass) <= SYM_TOL
        assert np.linalg.eigvalsh(mass)[0] > 0


@pytest.mark.parametrize("name", ALL_TABLES)
def test_mass_matrix_derivative_minus_twice_coriolis_is_skew_symmetric(
        name: str, robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """Ḋ - 2C skew (Ḋ by central difference of D along q̇): C is Christoffel-consistent."""
    robot = robots[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, robot.n)
        _, coriolis, _ = robot.joint_dynamics(q, dq)
        mass_dot = (robot.joint_dynamics(q + STEP * dq, dq)[0] - robot.joint_dynamics(q - STEP * dq, dq)[0]) \
            / (2 * STEP)
        skew = mass_dot - 2 * coriolis
        worst = max(worst, _rel(skew + skew.T, mass_dot))
    assert worst <= FD_TOL, f"{name}: relative asymmetry {worst:.3g}"


@pytest.mark.parametrize("name", ALL_TABLES)
def test_forward_dynamics_inverts_the_equation_of_motion(name: str, robots: dict[str, Robot],
                                                         rng: np.random.Generator) -> None:
    robot = robots[name]
    for _ in range(N_CONFIGS):
        q, dq, ddq = _state(rng, robot.n)
        mass, coriolis, gravity = robot.joint_dynamics(q, dq)
        tau = mass @ ddq + coriolis @ dq + gravity
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, tau), ddq, rtol=IDENTITY_TOL,
                                   atol=IDENTITY_TOL * float(np.abs(ddq).max()))


def test_gravity_torque_follows_set_gravity(robots: dict[str, Robot], rng: np.random.Generator) -> None:
    robot = Robot.from_dh(DHTable.from_preset("paper-3r"))
    q, dq, _ = _state(rng, 3)
    g_default = robot.joint_dynamics(q, dq)[2]
    robot.set_gravity([0.0, 0.0, -2 * 9.81])
    np.testing.assert_allclose(robot.joint_dynamics(q, dq)[2], 2 * g_default, rtol=1e-12, atol=1e-12)
    robot.set_gravity([0.0, 0.0, 0.0])
    np.testing.assert_array_equal(robot.joint_dynamics(q, dq)[2], np.zeros(3))


# --- workspace (eqs. 6-8) ---------------------------------------------------------------------------
@pytest.mark.parametrize("name", WORKSPACE_TABLES)
def test_workspace_inertia_is_symmetric_positive_definite(name: str, robots: dict[str, Robot],
                                                          rng: np.random.Generator) -> None:
    robot = robots[name]
    for _ in range(N_CONFIGS):
        q, dq, _ = _regular_state(robot, rng)
        dx, _, _ = robot.workspace_dynamics(q, dq)
        assert _rel(dx - dx.T, dx) <= SYM_TOL * MAX_TEST_CONDITION**2
        assert np.linalg.eigvalsh((dx + dx.T) / 2)[0] > 0


@pytest.mark.parametrize("name", WORKSPACE_TABLES)
def test_workspace_inertia_derivative_minus_twice_coriolis_is_skew_symmetric(
        name: str, robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """Ḋ_x - 2C_x skew (Ḋ_x by central difference of D_x along q̇); fails with the printed eq. (7)."""
    robot = robots[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _regular_state(robot, rng)
        _, cx, _ = robot.workspace_dynamics(q, dq)
        dx_dot = (robot.workspace_dynamics(q + STEP * dq, dq)[0]
                  - robot.workspace_dynamics(q - STEP * dq, dq)[0]) / (2 * STEP)
        skew = dx_dot - 2 * cx
        worst = max(worst, _rel(skew + skew.T, dx_dot))
    assert worst <= FD_TOL * MAX_TEST_CONDITION, f"{name}: relative asymmetry {worst:.3g}"


@pytest.mark.parametrize("name", WORKSPACE_TABLES)
def test_workspace_equation_of_motion_equals_the_joint_space_one_mapped_by_jacobian(
        name: str, robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """``D_x ẍ + C_x ẋ + G_x = J⁻ᵀ (D q̈ + C q̇ + G)`` with ẋ = J q̇, ẍ = J q̈ + J̇ q̇."""
    robot = robots[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, ddq = _regular_state(robot, rng)
        mass, coriolis, gravity = robot.joint_dynamics(q, dq)
        dx, cx, gx = robot.workspace_dynamics(q, dq)
        jac, jac_dot = robot.jacobian(q), robot.jacobian_dot(q, dq)
        xd, xdd = jac @ dq, jac @ ddq + jac_dot @ dq
        lhs = dx @ xdd + cx @ xd + gx
        rhs = np.linalg.solve(jac.T, mass @ ddq + coriolis @ dq + gravity)
        worst = max(worst, _rel(lhs - rhs, rhs))
    assert worst <= IDENTITY_TOL, f"{name}: relative error {worst:.3g}"


@pytest.mark.parametrize("name", WORKSPACE_TABLES)
def test_workspace_gravity_is_the_joint_gravity_mapped_by_jacobian(
        name: str, robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """G_x = J⁻ᵀ G (eq. 8): the force at the tool that holds the arm still, Jᵀ G_x = G."""
    robot = robots[name]
    q, dq, _ = _regular_state(robot, rng)
    _, _, gx = robot.workspace_dynamics(q, dq)
    gravity = robot.joint_dynamics(q, dq)[2]
    np.testing.assert_allclose(robot.jacobian(q).T @ gx, gravity, rtol=0,
                               atol=IDENTITY_TOL * float(np.abs(gravity).max()))


def test_printed_eq_7_breaks_the_workspace_identity_that_the_corrected_one_keeps(
        robots: dict[str, Robot], rng: np.random.Generator) -> None:
    """The identity test can tell: with the paper's printed ``C_x = J⁻ᵀ (C - D J⁻ᵀ J̇) J⁻¹`` it fails
    (docs/paper.md, errata)."""
    robot = robots["paper-3r"]
    q, dq, ddq = _regular_state(robot, rng)
    mass, coriolis, gravity = robot.joint_dynamics(q, dq)
    dx, cx, gx = robot.workspace_dynamics(q, dq)
    jac, jac_dot = robot.jacobian(q), robot.jacobian_dot(q, dq)
    jinv = np.linalg.inv(jac)
    printed_cx = jinv.T @ (coriolis - mass @ jinv.T @ jac_dot) @ jinv
    xd, xdd = jac @ dq, jac @ ddq + jac_dot @ dq
    rhs = np.linalg.solve(jac.T, mass @ ddq + coriolis @ dq + gravity)
    assert _rel(dx @ xdd + cx @ xd + gx - rhs, rhs) <= IDENTITY_TOL
    assert _rel(dx @ xdd + printed_cx @ xd + gx - rhs, rhs) > 1e-3
