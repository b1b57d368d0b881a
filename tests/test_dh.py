"""DH tables: loading, conventions, forward kinematics, inertial data and the rod model."""

from __future__ import annotations

import math
from pathlib import Path

import dh_reference as ref
import numpy as np
import pytest
from tables import ALL_TABLES, load_table, table_path

from rbfcontrol.model.dh import (
    ROD_RADIUS_M,
    DHTable,
    inertia_matrix,
    matrix_to_rpy,
    rod_inertial,
    rpy_to_matrix,
)
from rbfcontrol.model.presets import preset_names

FK_TOL = 1e-12  # [m] and [-]: forward kinematics is a product of a few exact 4×4 matrices
ROUND_TRIP_TOL = 1e-12  # [rad] rpy -> matrix -> rpy
INERTIA_TOL = 1e-15  # [kg m²] closed-form rod inertia
N_CONFIGS = 20  # random configurations per table


@pytest.mark.parametrize("name", ALL_TABLES)
def test_forward_kinematics_equals_the_product_of_dh_matrices(name: str, tmp_path: Path,
                                                              rng: np.random.Generator) -> None:
    path = table_path(name, tmp_path)
    table = load_table(path)
    reference = ref.read_table(path)
    worst = 0.0
    for _ in range(N_CONFIGS):
        q = rng.uniform(-math.pi, math.pi, table.n)
        expected = ref.dh_frames(reference, q)[1:]  # F_1 .. F_n, ee
        got = table.frames(q)
        assert len(got) == len(expected)
        worst = max(worst, *(float(np.abs(g - e).max()) for g, e in zip(got, expected, strict=True)))
        np.testing.assert_allclose(table.forward_kinematics(q), expected[-1], rtol=0, atol=FK_TOL)
    assert worst <= FK_TOL, f"{name}: max |T - T_ref| = {worst:.3g}"


def test_every_preset_loads_with_its_joint_count() -> None:
    joints = {"paper-3r": 3, "paper-3r-printed": 3, "ur5": 6, "puma560": 6, "panda": 7}
    assert set(joints) <= set(preset_names())
    for name, n in joints.items():
        table = load_table(table_path(name, Path()))
        assert table.n == n
        assert table.convention == ("modified" if name == "panda" else "standard")


def test_convention_changes_the_kinematics_of_the_same_numbers(tmp_path: Path) -> None:
    """The Panda's numbers read as standard DH put the flange far from where modified DH does: the
    file must name its convention (read as standard DH it is 1.9 m off)."""
    path = table_path("panda", tmp_path)
    text = path.read_text().replace('convention = "modified"', 'convention = "standard"')
    standard = tmp_path / "panda_standard.toml"
    standard.write_text(text)
    q = np.full(7, 0.3)
    gap = np.linalg.norm(DHTable.from_toml(path).forward_kinematics(q)[:3, 3]
                         - DHTable.from_toml(standard).forward_kinematics(q)[:3, 3])
    assert gap > 0.1


def test_degrees_and_radians_give_the_same_link(write_toml) -> None:
    common = 'name = "t"\nconvention = "standard"\n'
    deg = DHTable.from_toml(write_toml(common + """
        [[link]]
        a = 0.1
        d = 0.2
        alpha_deg = 90.0
        offset_deg = -45.0
        qlim_deg = [-120.0, 150.0]
        mass = 1.0
        """, "deg.toml")).links[0]
    rad = DHTable.from_toml(write_toml(common + f"""
        [[link]]
        a = 0.1
        d = 0.2
        alpha = {math.pi / 2!r}
        offset = {-math.pi / 4!r}
        qlim = [{math.radians(-120.0)!r}, {math.radians(150.0)!r}]
        mass = 1.0
        """, "rad.toml")).links[0]
    assert deg.alpha_rad == pytest.approx(math.pi / 2, abs=1e-15)
    assert deg.offset_rad == pytest.approx(-math.pi / 4, abs=1e-15)
    assert deg.qlim_rad == pytest.approx((math.radians(-120.0), math.radians(150.0)), abs=1e-15)
    assert (rad.alpha_rad, rad.offset_rad) == pytest.approx((deg.alpha_rad, deg.offset_rad), abs=1e-15)
    assert rad.qlim_rad == pytest.approx(deg.qlim_rad, abs=1e-15)


def test_optional_keys_take_their_documented_defaults(write_toml) -> None:
    table = DHTable.from_toml(write_toml("""
        name = "t"
        convention = "modified"
        [[link]]
        a = 0.0
        alpha = 0.0
        d = 0.3
        mass = 1.0
        """))
    np.testing.assert_array_equal(table.gravity_m_s2, [0.0, 0.0, -9.81])
    np.testing.assert_array_equal(table.base, np.eye(4))
    np.testing.assert_array_equal(table.tool, np.eye(4))
    link = table.links[0]
    assert link.offset_rad == 0.0 and link.qlim_rad is None
    assert link.com_m is None and link.inertia_kg_m2 is None  # the rod model


def test_offset_shifts_the_joint_angle(write_toml) -> None:
    """θ = q + offset: a table with offset at q equals the table without it at q + offset."""
    body = 'name = "t"\nconvention = "{conv}"\n[[link]]\na = 0.4\nalpha_deg = 30.0\nd = 0.1\nmass = 1.0\n'
    for conv in ("standard", "modified"):
        plain = DHTable.from_toml(write_toml(body.format(conv=conv), "plain.toml"))
        shifted = DHTable.from_toml(write_toml(body.format(conv=conv) + "offset = 0.7\n", "shifted.toml"))
        np.testing.assert_allclose(shifted.forward_kinematics([0.2]), plain.forward_kinematics([0.9]),
                                   rtol=0, atol=FK_TOL)


def test_inertia_six_vector_is_ixx_iyy_izz_ixy_iyz_ixz() -> None:
    got = inertia_matrix([1.0, 2.0, 3.0, 0.4, 0.5, 0.6])
    np.testing.assert_array_equal(got, [[1.0, 0.4, 0.6], [0.4, 2.0, 0.5], [0.6, 0.5, 3.0]])


def test_rpy_is_rz_ry_rx_and_round_trips(rng: np.random.Generator) -> None:
    worst = 0.0
    for _ in range(N_CONFIGS):
        rpy = rng.uniform([-math.pi, -math.pi / 2 + 0.01, -math.pi], [math.pi, math.pi / 2 - 0.01, math.pi])
        rot = rpy_to_matrix(rpy)
        np.testing.assert_allclose(rot, ref.xyz_rpy([0, 0, 0], list(rpy))[:3, :3], rtol=0, atol=FK_TOL)
        worst = max(worst, float(np.abs(matrix_to_rpy(rot) - rpy).max()))
    assert worst <= ROUND_TRIP_TOL


def test_rod_of_one_segment_is_a_solid_cylinder_about_its_middle() -> None:
    p0, p1 = np.array([0.1, 0.2, 0.3]), np.array([0.1, 0.2, 1.3])  # 1 m along z
    mass_kg, radius = 2.0, 0.05
    com, inertia = rod_inertial([(p0, p1)], mass_kg, radius)
    np.testing.assert_allclose(com, [0.1, 0.2, 0.8], rtol=0, atol=1e-15)
    across = mass_kg * (3 * radius**2 + 1.0) / 12
    np.testing.assert_allclose(inertia, np.diag([across, across, mass_kg * radius**2 / 2]), rtol=0,
                               atol=INERTIA_TOL)


def test_rod_of_two_segments_splits_the_mass_by_length() -> None:
    """An L-shaped rod: 0.5 m up z then 1 m along x, mass 3 kg: 1 kg and 2 kg, combined with the
    parallel-axis theorem about the common COM."""
    origin, knee, end = np.zeros(3), np.array([0.0, 0.0, 0.5]), np.array([1.0, 0.0, 0.5])
    com, inertia = rod_inertial([(origin, knee), (knee, end)], 3.0, ROD_RADIUS_M)
    up = ref.rod_body(origin, knee, 1.0, ROD_RADIUS_M)
    along = ref.rod_body(knee, end, 2.0, ROD_RADIUS_M)
    expected = ref.composite_body([up, along])
    np.testing.assert_allclose(com, [2 * 0.5 / 3, 0.0, (1 * 0.25 + 2 * 0.5) / 3], rtol=0, atol=1e-15)
    np.testing.assert_allclose(com, expected.com_m, rtol=0, atol=1e-15)
    np.testing.assert_allclose(inertia, expected.inertia_kg_m2, rtol=0, atol=1e-14)


def test_rod_of_zero_length_is_a_small_sphere() -> None:
    point = np.array([0.3, -0.1, 0.2])
    com, inertia = rod_inertial([(point, point.copy())], 2.0, 0.05)
    np.testing.assert_array_equal(com, point)
    np.testing.assert_allclose(inertia, np.eye(3) * 0.4 * 2.0 * 0.05**2, rtol=0, atol=INERTIA_TOL)


@pytest.mark.parametrize("name", preset_names())
def test_reach_bounds_the_tool_distance(name: str, rng: np.random.Generator) -> None:
    table = load_table(table_path(name, Path()))
    for _ in range(N_CONFIGS):
        tip = table.forward_kinematics(rng.uniform(-math.pi, math.pi, table.n))[:3, 3]
        assert np.linalg.norm(tip - table.base[:3, 3]) <= table.reach_m() + FK_TOL
