"""DH table to URDF: frames, names, limits, the committed files, the reference robots, the command."""

from __future__ import annotations

import dataclasses
import math
import shutil
import subprocess
import sys
from pathlib import Path
from xml.etree import ElementTree

import dh_reference as ref
import example_robot_data  # a hard dependency (pyproject): a broken install fails here, it does not skip
import numpy as np
import pinocchio as pin
import pytest
from tables import ALL_TABLES, REPO_ROOT, load_table, table_path

from rbfcontrol.app.cli import main
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.presets import preset_names
from rbfcontrol.model.robot import Robot
from rbfcontrol.model.urdf import UNLIMITED_RANGE_RAD, dh_to_urdf, same_urdf_text, write_preset_urdfs
from rbfcontrol.model.urdf_check import check_urdf

FK_TOL = 1e-12  # [m], [-]: generated URDF vs product of DH matrices
REFERENCE_ROBOT_TOL = 1e-9  # [m], [-]: preset vs example-robot-data's URDF (measured 1.4e-11, 1e-16)
MASS_TOL = 1e-12  # [kg]
N_CONFIGS = 20  # random configurations per table
#: The PUMA 560's published inertias break the triangle inequality; that warning is tested elsewhere.
pytestmark = pytest.mark.filterwarnings("ignore::rbfcontrol.errors.PhysicallyImplausibleInertia")


def _frame_poses(robot: Robot, q: np.ndarray, names: list[str]) -> list[np.ndarray]:
    pin.framesForwardKinematics(robot.model, robot.data, q)
    return [robot.data.oMf[robot.model.getFrameId(name)].homogeneous for name in names]


@pytest.mark.parametrize("name", ALL_TABLES)
def test_generated_urdf_forward_kinematics_equals_the_product_of_dh_matrices(
        name: str, tmp_path: Path, rng: np.random.Generator) -> None:
    """``ee`` is F_n · tool; URDF ``link{i}`` is DH frame i-1 turned by θ_i (standard) or DH frame i
    (modified), as urdf.py documents."""
    path = table_path(name, tmp_path)
    robot = Robot.from_dh(load_table(path))
    table = ref.read_table(path)
    names = [f"link{i + 1}" for i in range(table.n)] + ["ee"]
    worst = 0.0
    for _ in range(N_CONFIGS):
        q = rng.uniform(-math.pi, math.pi, table.n)
        frames = ref.dh_frames(table, q)
        if table.convention == "standard":
            links = [frames[i] @ ref.rz(q[i] + table.links[i].offset_rad) for i in range(table.n)]
        else:
            links = frames[1:-1]
        for got, expected in zip(_frame_poses(robot, q, names), [*links, frames[-1]], strict=True):
            worst = max(worst, float(np.abs(got - expected).max()))
        np.testing.assert_allclose(robot.position(q), frames[-1][:3, 3], rtol=0, atol=FK_TOL)
    assert worst <= FK_TOL, f"{name}: max |T_urdf - T_dh| = {worst:.3g}"


@pytest.mark.parametrize("name", ALL_TABLES)
def test_generated_urdf_names_links_joints_and_limits_as_documented(name: str, tmp_path: Path) -> None:
    table = load_table(table_path(name, tmp_path))
    root = check_urdf(dh_to_urdf(table))
    assert root.get("name") == table.name
    assert [link.get("name") for link in root.findall("link")] == \
        ["base_link", *(f"link{i + 1}" for i in range(table.n)), "ee"]
    joints = root.findall("joint")
    assert [j.get("name") for j in joints] == [*(f"joint{i + 1}" for i in range(table.n)), "ee_joint"]
    assert [j.get("type") for j in joints] == ["revolute"] * table.n + ["fixed"]
    for i, (joint, link) in enumerate(zip(joints, table.links, strict=False)):
        assert joint.find("axis").get("xyz").split() == ["0.0", "0.0", "1.0"]
        limit = joint.find("limit")
        lower, upper = link.qlim_rad if link.qlim_rad is not None else UNLIMITED_RANGE_RAD
        assert float(limit.get("lower")) == pytest.approx(lower, abs=1e-15), f"joint{i + 1}"
        assert float(limit.get("upper")) == pytest.approx(upper, abs=1e-15), f"joint{i + 1}"


@pytest.mark.parametrize("name", ALL_TABLES)
def test_generated_urdf_carries_every_link_mass_and_the_table_gravity(name: str, tmp_path: Path) -> None:
    table = load_table(table_path(name, tmp_path))
    robot = Robot.from_dh(table)
    masses = [robot.model.inertias[robot.model.getJointId(f"joint{i + 1}")].mass for i in range(table.n)]
    np.testing.assert_allclose(masses, [link.mass_kg for link in table.links], rtol=0, atol=MASS_TOL)
    np.testing.assert_array_equal(robot.gravity_m_s2, table.gravity_m_s2)
    assert robot.n == table.n
    np.testing.assert_allclose(robot.q_lower_rad, [k.qlim_rad[0] if k.qlim_rad else UNLIMITED_RANGE_RAD[0]
                                                   for k in table.links], rtol=0, atol=1e-15)


@pytest.fixture(scope="module")
def example_robots() -> dict[str, object]:
    return {"ur5": example_robot_data.load("ur5"), "panda": example_robot_data.load("panda")}


@pytest.mark.parametrize(("name", "base_frame", "tip_frame"), [
    ("ur5", "base", "tool0"),
    ("panda", "panda_link0", "panda_link8"),
])
def test_preset_reproduces_the_example_robot_data_arm(name: str, base_frame: str, tip_frame: str,
                                                      example_robots: dict, rng: np.random.Generator) -> None:
    """The UR5 preset gives ``tool0`` in ``base``, the Panda preset ``panda_link8`` in ``panda_link0``
    (measured 1.4e-11 and 1e-16), full pose, same joint angles, no offsets."""
    other = example_robots[name]
    model, data = other.model, other.model.createData()
    robot = Robot.from_dh(load_table(table_path(name, Path())))
    worst = 0.0
    for _ in range(N_CONFIGS):
        q = rng.uniform(-math.pi, math.pi, robot.n)
        q_other = np.concatenate([q, np.zeros(model.nq - robot.n)])  # the Panda's two finger joints
        pin.framesForwardKinematics(model, data, q_other)
        expected = (data.oMf[model.getFrameId(base_frame)].inverse() * data.oMf[model.getFrameId(tip_frame)])
        (got,) = _frame_poses(robot, q, ["ee"])
        worst = max(worst, float(np.abs(got - expected.homogeneous).max()))
    assert worst <= REFERENCE_ROBOT_TOL, f"{name}: max |T - T_example_robot_data| = {worst:.3g}"


def test_committed_preset_urdfs_are_up_to_date() -> None:
    """Like robot_descriptions' ``--check`` test: the files in ``urdf/`` are what the presets generate."""
    assert write_preset_urdfs(REPO_ROOT / "urdf", check=True) == []
    assert sorted(p.stem for p in (REPO_ROOT / "urdf").glob("*.urdf")) == preset_names()


#: A relative change of every input [-] of the size of a last-bit difference between CPUs (a few ulps), and one
#: that a real edit of a table would make (its smallest: a digit in the ninth place).
LAST_BITS, REAL_EDIT = 1e-15, 1e-9


def _scaled(table: DHTable, factor: float) -> DHTable:
    """``table`` with every number it holds multiplied by ``factor`` (lengths, angles, masses, COMs, inertias,
    the base and tool translations)."""
    def scale(value: object) -> object:
        return None if value is None else np.asarray(value) * factor

    links = tuple(dataclasses.replace(
        link, a_m=link.a_m * factor, alpha_rad=link.alpha_rad * factor, d_m=link.d_m * factor,
        offset_rad=link.offset_rad * factor, mass_kg=link.mass_kg * factor, com_m=scale(link.com_m),
        inertia_kg_m2=scale(link.inertia_kg_m2)) for link in table.links)
    base, tool = table.base.copy(), table.tool.copy()
    base[:3, 3] *= factor
    tool[:3, 3] *= factor
    return dataclasses.replace(table, links=links, base=base, tool=tool)


@pytest.mark.parametrize("name", preset_names())
def test_a_last_bit_change_of_every_input_leaves_the_committed_urdf_up_to_date(name: str) -> None:
    """Another CPU's libm and SIMD paths change the last bits of the generated numbers (issue: 'panda.urdf out
    of date' on an AMD machine, iyy 0.0019027458851471777 against 0.00190274588514718): the check compares
    numbers, so a table whose every input moved by a few ulps still matches the committed file, and one whose
    inputs moved by a real edit's amount does not."""
    committed = (REPO_ROOT / "urdf" / f"{name}.urdf").read_text(encoding="utf-8")
    table = DHTable.from_preset(name)
    assert same_urdf_text(committed, dh_to_urdf(table))
    nudged = dh_to_urdf(_scaled(table, 1.0 + LAST_BITS))
    assert nudged != dh_to_urdf(table)  # the nudge reaches the text: the check is what absorbs it
    assert same_urdf_text(committed, nudged)
    assert not same_urdf_text(committed, dh_to_urdf(_scaled(table, 1.0 + REAL_EDIT)))


def test_the_urdf_comparison_reads_numbers_as_numbers_rotations_as_rotations_and_the_rest_as_text() -> None:
    text = ('<robot name="r"><!-- Generated --><link name="l1"><inertia ixx="0.0019027458851471777" ixy="9.7e-18"/>'
            '</link><joint name="j"><origin rpy="0 0 -1.5707963267948966" xyz="0 0 0.333"/></joint></robot>')
    same = [text.replace("0.0019027458851471777", "0.00190274588514718"),  # the two digits
            text.replace("9.7e-18", "0.0"),  # a zero's round-off: the absolute floor
            text.replace('rpy="0 0 -1.5707963267948966"', 'rpy="3.141592653589793 3.141592653589793 '
                         '1.5707963267948966"'),  # another triple of the same rotation
            text.replace("><", ">\n  <")]  # layout
    changed = [text.replace("0.0019027458851471777", "0.0019027458"),  # 2e-8 relative
               text.replace("ixy", "iyz"), text.replace('name="l1"', 'name="l2"'),
               text.replace("Generated", "Edited"), text.replace("0.333", "0.334"),
               text.replace('rpy="0 0', 'rpy="0 0 0'), text.replace("</link>", "</link><link/>"),
               text.replace("</robot>", "")]
    assert all(same_urdf_text(text, other) for other in same)
    assert not any(same_urdf_text(text, other) for other in changed)


def test_a_committed_urdf_that_is_a_folder_or_not_utf8_is_reported_stale(tmp_path: Path) -> None:
    folder = tmp_path / "urdf"
    shutil.copytree(REPO_ROOT / "urdf", folder)
    (folder / "ur5.urdf").write_bytes(b"\xff\xfe not UTF-8")
    (folder / "panda.urdf").unlink()
    (folder / "panda.urdf").mkdir()
    assert write_preset_urdfs(folder, check=True) == ["panda.urdf", "ur5.urdf"]


def test_urdf_check_command_passes_on_the_committed_files(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["urdf", "--all-presets", str(REPO_ROOT / "urdf"), "--check"]) == 0
    assert "up to date" in capsys.readouterr().out


def test_urdf_check_command_reports_a_stale_file_and_writes_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "urdf"
    shutil.copytree(REPO_ROOT / "urdf", folder)
    stale = folder / "ur5.urdf"
    stale.write_text(stale.read_text().replace('value="3.7"', 'value="3.8"', 1))
    (folder / "panda.urdf").unlink()
    before = stale.read_text()
    assert write_preset_urdfs(folder, check=True) == ["panda.urdf", "ur5.urdf"]
    assert main(["urdf", "--all-presets", str(folder), "--check"]) == 1
    err = capsys.readouterr().err
    assert "panda.urdf" in err and "ur5.urdf" in err
    assert stale.read_text() == before and not (folder / "panda.urdf").exists()
    assert main(["urdf", "--all-presets", str(folder)]) == 0  # regenerate
    assert write_preset_urdfs(folder, check=True) == []


def test_urdf_command_writes_a_paper_3r_urdf_that_loads_and_matches_the_dh_fk(
        tmp_path: Path, rng: np.random.Generator) -> None:
    out = tmp_path / "out.urdf"
    done = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "urdf", "--preset", "paper-3r", "-o",
                           str(out)], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
    robot = Robot.from_urdf(out)
    table = DHTable.from_preset("paper-3r")
    for _ in range(N_CONFIGS):
        q = rng.uniform(-math.pi, math.pi, 3)
        np.testing.assert_allclose(robot.position(q), table.forward_kinematics(q)[:3, 3], rtol=0, atol=FK_TOL)


def test_urdf_command_prints_to_stdout_and_reads_a_table_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = table_path("made_up_modified", tmp_path)
    assert main(["urdf", str(path)]) == 0
    printed = capsys.readouterr().out
    assert printed == dh_to_urdf(DHTable.from_toml(path))
    ElementTree.fromstring(printed)
