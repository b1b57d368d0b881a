"""Robot dynamics against an independent implementation written from the DH table (dh_reference.py).

The reference reads the TOML file with tomllib, places COM and inertia in DH link frame i (docs/dh-file.md)
and computes D by the Lagrangian sum over links, G as the gradient of the potential energy and
τ = D q̈ + C q̇ + G by a recursive Newton-Euler in world axes: no rbfcontrol.model.urdf, no Pinocchio. One
short test per quantity (gravity zeroed for the Coriolis term, velocity zeroed for gravity), in the
manner of adam's cross-checks.
"""

from __future__ import annotations

import math
from pathlib import Path

import dh_reference as ref
import numpy as np
import pinocchio as pin
import pytest
from tables import load_table, table_path

from rbfcontrol.model.dh import ROD_RADIUS_M
from rbfcontrol.model.robot import Robot

DYN_RTOL = 1e-10  # [-] relative error allowed between Pinocchio and the reference (round-off only)
GRADIENT_STEP = 1e-6  # [rad] central-difference step for ∂V/∂q
GRADIENT_RTOL = 1e-8  # [-] central difference of V against the analytic gravity torque
N_CONFIGS = 10  # random configurations per table

#: Tables with com/inertia in link frame i: the PUMA 560 (standard DH, published values) and two
#: made-up arms with off-diagonal inertias, offsets, base/tool transforms and tilted gravity.
INERTIAL_TABLES = ["puma560", "made_up_standard", "made_up_modified"]
#: Tables without com/inertia: the slender-rod model along the DH segments.
ROD_TABLES = ["paper-3r", "paper-3r-printed", "ur5", "panda"]


class Case:
    """A table seen by both sides: the package's Robot and the reference's bodies per configuration."""

    def __init__(self, name: str, folder: Path) -> None:
        path = table_path(name, folder)
        self.name = name
        self.robot = Robot.from_dh(load_table(path))
        self.table = ref.read_table(path)
        self.rod = name in ROD_TABLES

    def reference(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[ref.Body]]:
        frames = ref.dh_frames(self.table, q)
        axes, points = ref.joint_axes(self.table, frames)
        bodies = ref.rod_bodies(self.table, frames, ROD_RADIUS_M) if self.rod \
            else ref.bodies_from_table(self.table, frames)
        return axes, points, bodies


@pytest.fixture(scope="module")
def cases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Case]:
    folder = tmp_path_factory.mktemp("tables")
    return {name: Case(name, folder) for name in INERTIAL_TABLES + ROD_TABLES}


def _rel(err: np.ndarray, scale: np.ndarray) -> float:
    return float(np.abs(err).max() / max(float(np.abs(scale).max()), 1e-300))


def _state(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return rng.uniform(-math.pi, math.pi, n), rng.uniform(-2.0, 2.0, n), rng.uniform(-3.0, 3.0, n)


ALL_DYNAMICS_TABLES = INERTIAL_TABLES + ROD_TABLES


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_mass_matrix_equals_the_lagrangian_sum_over_links(name: str, cases: dict[str, Case],
                                                          rng: np.random.Generator) -> None:
    case = cases[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, case.table.n)
        expected = ref.lagrangian_mass_matrix(*case.reference(q))
        worst = max(worst, _rel(case.robot.joint_dynamics(q, dq)[0] - expected, expected))
    assert worst <= DYN_RTOL, f"{name}: relative error of D {worst:.3g}"


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_gravity_torque_equals_the_gradient_of_potential_energy(name: str, cases: dict[str, Case],
                                                                rng: np.random.Generator) -> None:
    case = cases[name]
    gravity_m_s2 = case.table.gravity_m_s2
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, case.table.n)
        expected = ref.gravity_torque(*case.reference(q), gravity_m_s2)
        worst = max(worst, _rel(case.robot.joint_dynamics(q, dq)[2] - expected, expected))
    assert worst <= DYN_RTOL, f"{name}: relative error of G {worst:.3g}"


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_reference_gravity_torque_is_the_numeric_gradient_of_its_potential(
        name: str, cases: dict[str, Case], rng: np.random.Generator) -> None:
    """Keeps the reference honest: -Σ m J_vᵀ g is ∂V/∂q of V = -Σ m gᵀ c (central differences)."""
    case = cases[name]
    gravity_m_s2 = case.table.gravity_m_s2

    def energy(q: np.ndarray) -> float:
        return ref.potential_energy(case.reference(q)[2], gravity_m_s2)

    q, _, _ = _state(rng, case.table.n)
    numeric = np.array([(energy(q + GRADIENT_STEP * e) - energy(q - GRADIENT_STEP * e)) / (2 * GRADIENT_STEP)
                        for e in np.eye(case.table.n)])
    analytic = ref.gravity_torque(*case.reference(q), gravity_m_s2)
    assert _rel(numeric - analytic, analytic) <= GRADIENT_RTOL


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_reference_newton_euler_mass_matrix_equals_the_lagrangian_one(
        name: str, cases: dict[str, Case], rng: np.random.Generator) -> None:
    """Keeps the reference honest: column j of D is the RNEA torque of q̈ = e_j, q̇ = 0, g = 0."""
    case = cases[name]
    q, _, _ = _state(rng, case.table.n)
    axes, points, bodies = case.reference(q)
    zero = np.zeros(case.table.n)
    columns = np.column_stack([ref.rnea(axes, points, bodies, zero, e, np.zeros(3))
                               for e in np.eye(case.table.n)])
    lagrangian = ref.lagrangian_mass_matrix(axes, points, bodies)
    assert _rel(columns - lagrangian, lagrangian) <= DYN_RTOL


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_coriolis_torque_equals_newton_euler_without_gravity_or_acceleration(
        name: str, cases: dict[str, Case], rng: np.random.Generator) -> None:
    case = cases[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, _ = _state(rng, case.table.n)
        axes, points, bodies = case.reference(q)
        expected = ref.rnea(axes, points, bodies, dq, np.zeros(case.table.n), np.zeros(3))
        worst = max(worst, _rel(case.robot.joint_dynamics(q, dq)[1] @ dq - expected, expected))
    assert worst <= DYN_RTOL, f"{name}: relative error of C q̇ {worst:.3g}"


@pytest.mark.parametrize("name", ALL_DYNAMICS_TABLES)
def test_inverse_dynamics_equals_newton_euler(name: str, cases: dict[str, Case],
                                              rng: np.random.Generator) -> None:
    """τ = D q̈ + C q̇ + G of Robot against the reference's RNEA, gravity of the table included."""
    case = cases[name]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q, dq, ddq = _state(rng, case.table.n)
        axes, points, bodies = case.reference(q)
        expected = ref.rnea(axes, points, bodies, dq, ddq, case.table.gravity_m_s2)
        mass, coriolis, gravity = case.robot.joint_dynamics(q, dq)
        worst = max(worst, _rel(mass @ ddq + coriolis @ dq + gravity - expected, expected))
    assert worst <= DYN_RTOL, f"{name}: relative error of τ {worst:.3g}"


# --- the rod model by hand ---------------------------------------------------------------------------
def _body_in_world(robot: Robot, joint_name: str, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], world COM [m] and world-axes inertia about it [kg m²] of the body moved by a joint."""
    joint_id = robot.model.getJointId(joint_name)
    pin.forwardKinematics(robot.model, robot.data, q)
    placement = robot.data.oMi[joint_id]
    inertia = robot.model.inertias[joint_id]
    rot = placement.rotation
    return inertia.mass, placement.act(inertia.lever), rot @ inertia.inertia @ rot.T


def test_rod_link_of_paper_3r_has_its_mass_at_the_middle_of_its_segment() -> None:
    """paper-3r link 2 is a = 1 m, 1 kg: a cylinder of radius ROD_RADIUS_M from the shoulder
    (0, 0, 0.5) to the elbow, COM at the middle, I = m (3r² + L²)/12 across, m r²/2 along."""
    robot = Robot.from_dh(load_table(table_path("paper-3r", Path())))
    q = np.array([0.0, math.pi / 2, 0.3])  # link 2 points straight up from the shoulder
    mass, com, inertia = _body_in_world(robot, "joint2", q)
    assert mass == pytest.approx(1.0, abs=1e-15)
    np.testing.assert_allclose(com, [0.0, 0.0, 0.5 + 0.5], rtol=0, atol=1e-12)
    across = 1.0 * (3 * ROD_RADIUS_M**2 + 1.0**2) / 12
    along = 1.0 * ROD_RADIUS_M**2 / 2
    np.testing.assert_allclose(inertia, np.diag([across, across, along]), rtol=0, atol=1e-12)
    assert pin.computeTotalMass(robot.model) == pytest.approx(0.5 + 1.0 + 0.8, abs=1e-12)


def test_rod_link_of_printed_paper_3r_splits_its_mass_over_both_segments() -> None:
    """paper-3r-printed link 2 has d = 0.5 m and a = 1 m: 1/3 kg on the d segment, 2/3 kg on the a
    segment, COM at their mass-weighted middle (along the joint-2 axis 1/3 · 0.25 + 2/3 · 0.5)."""
    robot = Robot.from_dh(load_table(table_path("paper-3r-printed", Path())))
    q = np.zeros(3)
    mass, com, _ = _body_in_world(robot, "joint2", q)
    assert mass == pytest.approx(1.0, abs=1e-15)
    # at q = 0: frame 1 has z along -y of the world (α1 = 90°), x along x; the d segment runs along
    # z_1 (world -y), then the a segment along x
    np.testing.assert_allclose(com, [2.0 / 3.0 * 0.5, -(1.0 / 3.0 * 0.25 + 2.0 / 3.0 * 0.5), 0.0],
                               rtol=0, atol=1e-12)
