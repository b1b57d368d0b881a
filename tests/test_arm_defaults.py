"""A URDF arm without ``ee_frame`` (issue 34, items 3 and 4): the tool frame is the last frame of the chain of
revolute joints from the base, the joints off that chain are locked at their neutral value, and a bad inertia on
a link the arm does not move is a warning. The expected frames are what a person reading each URDF picks: the
tool flange or tool centre point past the last arm joint, not a gripper's finger, a sensor or a camera."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.app.run_folder import write_run_files
from rbfcontrol.errors import PhysicallyImplausibleInertia, SimulationError, URDFError
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.validate import inertia

#: arm: (tool frame, number of arm joints, joints locked by default)
EXPECTED = {
    "ur5": ("tool0", 6, []),  # the ROS-Industrial flange, not the older ee_link beside it
    "panda": ("panda_hand_tcp", 7, ["panda_finger_joint1", "panda_finger_joint2"]),  # the hand's TCP
    "kinova": ("j2s6s200_end_effector", 6, []),  # not the fixed fingers' tips
    "z1": ("link06", 6, ["jointGripper"]),  # the flange; the gripper's stator and jaw are the tool's
    "xarm7": ("link_eef", 7, []),
    "talos_arm": ("wrist_left_ft_tool_link", 6, ["gripper_left_joint"]),  # the F/T sensor's tool side
    "bravo7_gripper": ("grasping_poing", 6, ["bravo_finger1_joint", "bravo_finger2_joint"]),  # (sic) the grasp
    "tiago_no_hand": ("wrist_ft_tool_link", 7, ["wheel_right_joint", "wheel_left_joint", "torso_lift_joint",
                                                "head_1_joint", "head_2_joint"]),
}


@pytest.fixture(scope="module")
def arms() -> dict[str, Robot]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PhysicallyImplausibleInertia)  # tiago's antennas (tested below)
        return {name: Robot.from_example_robot_data(name) for name in EXPECTED}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_the_default_tool_frame_is_the_one_a_reader_of_the_urdf_picks(arms: dict[str, Robot], name: str) -> None:
    frame, joints, locked = EXPECTED[name]
    robot = arms[name]
    assert (robot.ee_frame, robot.n, sorted(robot.default_locked)) == (frame, joints, sorted(locked))
    assert robot.ee_frame_chosen and f"tool frame {frame!r}" in robot.arm_notes[0]
    assert all(value == 0.0 for value in robot.default_locked.values())  # neutral, within every limit here


def test_a_given_ee_frame_is_kept_and_the_arm_is_the_same_model(arms: dict[str, Robot]) -> None:
    """ur5-wall names tool0: the same frame, no joint locked, the same position at a posture as the default."""
    given = Robot.from_example_robot_data("ur5", "tool0")
    assert not given.ee_frame_chosen and given.default_locked == {} and given.arm_notes == []
    q = np.array([0.3, -1.2, 1.4, -0.5, 0.9, 0.2])
    np.testing.assert_array_equal(given.position(q), arms["ur5"].position(q))


def test_the_locked_tiago_arm_is_its_seven_arm_joints_and_its_antennas_only_warn() -> None:
    with pytest.warns(PhysicallyImplausibleInertia) as said:
        robot = Robot.from_example_robot_data("tiago_no_hand")
    assert robot.joint_names == [f"arm_{i}_joint" for i in range(1, 8)]
    for side in ("left", "right"):  # eigenvalue -3.535e-08 kg m² each, on links fixed to the (locked) base
        assert any(f"base_antenna_{side}_link'/inertia" in str(w.message) and "does not move this link"
                   in str(w.message) for w in said)


def test_a_bad_inertia_on_a_link_the_arm_moves_is_still_refused() -> None:
    text = Robot.from_example_robot_data("xarm7").urdf_xml
    start = text.index('<link name="link3"')
    inertia_at = text.index("ixy=", start)
    bad = text[:inertia_at] + 'ixy="5.0" ' + text[text.index(" ", inertia_at) + 1:]
    with pytest.raises(URDFError, match=r"link 'link3'/inertia: must be positive semi-definite"):
        Robot.from_urdf(bad)


def test_a_slightly_negative_inertia_is_read_as_published_with_a_warning() -> None:
    """Smallest eigenvalue -1e-7 × the largest: a warning; -1e-5 ×: refused."""
    with pytest.warns(PhysicallyImplausibleInertia, match="read as published"):
        inertia(np.diag([1.0, 1.0, -1e-7]), source="t", key="k", error=URDFError)
    with pytest.raises(URDFError, match="must be positive semi-definite"):
        inertia(np.diag([1.0, 1.0, -1e-5]), source="t", key="k", error=URDFError)


def test_the_chosen_frame_is_written_into_the_run_folders_scenario(tmp_path: Path) -> None:
    path = tmp_path / "xarm7.toml"
    path.write_text('extends = "panda-wall"\n\n[robot]\nexample_robot_data = "xarm7"\n')
    scenario = Scenario.load(path)
    robot = make_robot(scenario)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # "may not reproduce this run" would be one
        write_run_files(scenario, robot, tmp_path / "out")
    again = Scenario.load(tmp_path / "out" / "scenario.toml")
    assert again.robot["ee_frame"] == "link_eef" and make_robot(again).ee_frame == "link_eef"


def test_the_command_names_the_chosen_frame_once_and_run_json_records_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "xarm7.toml"
    path.write_text('extends = "panda-wall"\n\n[robot]\nexample_robot_data = "xarm7"\n')
    out = tmp_path / "out"
    status = main(["simulate", "--scenario", str(path), "--duration", "0.05", "--out", str(out), "--no-figures",
                   "--no-viewer"])
    err = capsys.readouterr().err
    assert status == 0, err
    assert [line for line in err.splitlines() if "tool frame" in line] == [
        "rbfcontrol: UF_ROBOT: tool frame 'link_eef' (no ee_frame given: the last frame of the chain of revolute "
        "joints from the base)"]
    arm = json.loads((out / "run.json").read_text())["arm"]
    assert arm["ee_frame"] == "link_eef" and arm["ee_frame_chosen"] and arm["locked_by_default"] == []


def test_result_metrics_carry_stopped_as_metrics_json_does() -> None:
    """A run whose gains diverge (gamma = 1e9, as in the sweep tests) stops: its Result's metrics say where."""
    scenario = Scenario.load("paper").with_overrides(duration_s=0.3)
    scenario = apply_overrides(scenario, {"controller.gamma": 1e9})
    with pytest.raises(SimulationError) as info:
        simulate(scenario)
    result = info.value.result
    assert isinstance(result, Result) and result.metrics["stopped"] == result.stopped
    assert str(result.metrics["stopped"]).startswith("stopped at t = ")


PAPER_URDF = Path(__file__).resolve().parents[1] / "urdf" / "paper-3r.urdf"
LINK2_IXX = '<inertia ixx="0.0002" ixy="0.0" ixz="0.0" iyy="0.08343333333333335"'


def test_a_bad_inertia_on_a_moving_link_is_refused_whatever_the_tool_frame_or_the_locks() -> None:
    """link2 moves with joints 1 and 2: a negative principal inertia there is refused, with the tool frame before
    every joint (no chain, so no link is known to stay put) and without the default locks, as with the tip."""
    bad = PAPER_URDF.read_text().replace(LINK2_IXX, LINK2_IXX.replace('ixx="0.0002"', 'ixx="-5.0"'))
    assert bad != PAPER_URDF.read_text()
    for frame, lock in (("ee", True), ("base_link", True), ("ee", False)):
        with pytest.raises(URDFError, match="link2"):
            Robot(bad, frame, lock_off_chain=lock)


def test_a_dh_urdf_keeps_its_ee_tip_without_ee_frame_when_a_link_hangs_past_it() -> None:
    """The package's DH URDFs end at the link `ee` (the default before the choice): a camera fixed past it is not
    the tool frame a URDF without ee_frame gets, and the run says nothing of a choice."""
    camera = ('<link name="camera_link"/><joint name="camera_joint" type="fixed"><parent link="ee"/>'
              '<child link="camera_link"/><origin xyz="0 0 0.05" rpy="0 0 0"/></joint></robot>')
    robot = Robot(PAPER_URDF.read_text().replace("</robot>", camera))
    assert robot.ee_frame == "ee" and not robot.ee_frame_chosen and robot.n == 3
