"""The paper's controller on real arms: ``ur5-wall`` (example-robot-data's UR5, 6 joints) and ``panda-wall``
(its Panda, 7 joints, fingers locked), and the DH presets with the ``[robot]`` table replaced.

Bounds (the any-arm issue): the exact controller tracks the impedance trajectory to under 1 mm RMS and
its force peaks are within 2 % of the impedance model's quasi-static value; the rbf controller's RMS error
is at most half of pd's in the same run; the null-space posture error stays under 0.1 rad RMS. Each run
is 4 s (two turns of the spiral, three contact intervals) at 1 kHz.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.control.impedance import quasi_static_force
from rbfcontrol.errors import UnknownNameError, URDFError
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

DURATION_S = 4.0  # [s] two turns of the spiral
EXACT_RMS_BOUND_M = 1e-3  # [m] (issue)
PEAK_RTOL = 0.02  # [-] each contact's peak force within 2 % of the quasi-static one (issue)
RBF_OVER_PD_BOUND = 0.5  # [-] (issue)
POSTURE_RMS_BOUND_RAD = 0.1  # [rad] (issue)
EXIT_USAGE = 2


@pytest.fixture(scope="module", params=["ur5-wall", "panda-wall"])
def arm_runs(request: pytest.FixtureRequest) -> tuple[Scenario, dict[str, Result]]:
    scenario = Scenario.load(request.param).with_overrides(duration_s=DURATION_S)
    return scenario, {kind: simulate(scenario, kind) for kind in ("exact", "pd", "rbf")}


def _contact_peaks(result: Result) -> list[tuple[float, float]]:
    """(peak |F_e|, quasi-static peak) [N] of each contact interval."""
    force = np.linalg.norm(result.log["F_e"], axis=1)
    ideal = quasi_static_force(result.log["x_c"], result.scenario.impedance, result.scenario.wall)
    inside = np.r_[False, force > 0.0, False]
    starts, ends = np.flatnonzero(~inside[:-1] & inside[1:]), np.flatnonzero(inside[:-1] & ~inside[1:])
    return [(float(force[a:b].max()), float(ideal[a:b].max())) for a, b in zip(starts, ends, strict=True)]


def test_exact_controller_tracks_the_impedance_trajectory_to_under_1_mm(arm_runs) -> None:
    _, runs = arm_runs
    assert runs["exact"].metrics["rms_impedance_error_m"] < EXACT_RMS_BOUND_M


def test_force_peaks_are_within_2_percent_of_the_quasi_static_value(arm_runs) -> None:
    _, runs = arm_runs
    peaks = _contact_peaks(runs["exact"])
    assert len(peaks) == 3  # contact around t = 0, 2 and 4 s
    for peak, ideal in peaks:
        assert peak == pytest.approx(ideal, rel=PEAK_RTOL)


def test_rbf_controller_has_at_most_half_of_pds_tracking_error(arm_runs) -> None:
    _, runs = arm_runs
    ratio = runs["rbf"].metrics["rms_impedance_error_m"] / runs["pd"].metrics["rms_impedance_error_m"]
    assert ratio < RBF_OVER_PD_BOUND


def test_null_space_posture_error_stays_under_a_tenth_of_a_radian(arm_runs) -> None:
    _, runs = arm_runs
    for kind, result in runs.items():
        assert "posture_error_rad" in result.log, kind
        assert result.metrics["rms_posture_error_rad"] < POSTURE_RMS_BOUND_RAD, kind


def test_the_arm_moves_every_joint_and_the_log_has_one_column_per_joint(arm_runs) -> None:
    scenario, runs = arm_runs
    n = make_robot(scenario).n
    log = runs["rbf"].log
    assert log["q"].shape == log["dq"].shape == log["tau"].shape == (len(log["t"]), n)
    assert np.all(np.ptp(log["q"], axis=0) > 1e-3)  # no joint stands still


@pytest.mark.parametrize(("extends", "table"), [
    ("panda-wall", 'preset = "panda"\nik_seed_deg = [0.0, -20.0, 0.0, -120.0, 0.0, 100.0, 45.0]'),
    ("ur5-wall", 'preset = "ur5"\nik_seed_deg = [180.0, -60.0, 90.0, -120.0, -90.0, 0.0]\n\n[simulation]\ndt = 0.0005'),
])
def test_dh_preset_runs_the_scenario_with_the_robot_table_replaced(tmp_path: Path, extends: str, table: str) -> None:
    path = tmp_path / "dh.toml"
    path.write_text(f'extends = "{extends}"\n\n[robot]\n{table}\n')
    scenario = Scenario.load(path).with_overrides(duration_s=1.0)
    assert "example_robot_data" not in scenario.robot and "locked_joints" not in scenario.robot
    result = simulate(scenario, "exact")
    assert result.robot.name == extends.split("-")[0] and result.metrics["rms_impedance_error_m"] < EXACT_RMS_BOUND_M


# --- bad input ------------------------------------------------------------------------------------------
def _panda_variant(tmp_path: Path, robot_table: str) -> Path:
    path = tmp_path / "variant.toml"
    path.write_text(f'extends = "panda-wall"\n\n[robot]\nexample_robot_data = "panda"\n{robot_table}\n')
    return path


@pytest.mark.parametrize(("table", "fingers_m"), [
    ('ee_frame = "panda_hand"', {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}),
    ('ee_frame = "panda_hand"\nlocked_joints = { panda_finger_joint1 = 0.02 }', {"panda_finger_joint2": 0.02}),
])
def test_the_fingers_off_the_chain_are_locked_by_default_a_mimic_with_its_master(
        tmp_path: Path, table: str, fingers_m: dict[str, float]) -> None:
    """The Panda's fingers are off the chain to panda_hand: locked at 0 m, or the second (which mimics the first,
    multiplier 1) where the first is locked by hand; the arm keeps its 7 joints."""
    robot = make_robot(Scenario.load(_panda_variant(tmp_path, table)))
    assert robot.default_locked == fingers_m and robot.n == 7
    assert robot.joint_names == [f"panda_joint{i}" for i in range(1, 8)]


@pytest.mark.parametrize(("table", "error", "message"), [
    ('ee_frame = "panda_hnd"\nlocked_joints = { panda_finger_joint1 = 0.02, panda_finger_joint2 = 0.02 }',
     UnknownNameError, r"unknown frame 'panda_hnd' \(did you mean 'panda_hand'"),
    ('ee_frame = "panda_hand"\nlocked_joints = { panda_finger_joint1 = 0.02, panda_fingerjoint2 = 0.02 }',
     UnknownNameError, r"unknown joint to lock 'panda_fingerjoint2' \(did you mean 'panda_finger_joint2'"),
    ('ee_frame = "panda_hand"\nlocked_joints = { panda_finger_joint1 = 0.06, panda_finger_joint2 = 0.02 }',
     URDFError, r"locked_joints.panda_finger_joint1: 0.06 m is outside the joint's limits \[0, 0.04\] m"),
])
def test_a_bad_real_arm_table_is_refused_in_python_and_in_one_line_on_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, error: type[Exception], message: str) -> None:
    path = _panda_variant(tmp_path, table)
    with pytest.raises(error, match=message):
        make_robot(Scenario.load(path))
    status = main(["simulate", "--scenario", str(path), "--duration", "0.1", "--out", str(tmp_path / "out"),
                   "--no-figures", "--no-viewer", "--quiet"])
    err = capsys.readouterr().err
    assert status == EXIT_USAGE and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("rbfcontrol: error: ")


def test_an_unknown_example_robot_data_name_is_refused_naming_the_nearest(tmp_path: Path) -> None:
    path = tmp_path / "variant.toml"
    path.write_text('extends = "panda-wall"\n\n[robot]\nexample_robot_data = "pandas"\nee_frame = "panda_hand"\n')
    with pytest.raises(UnknownNameError, match=r"unknown example-robot-data robot 'pandas' \(did you mean 'panda'"):
        make_robot(Scenario.load(path))


def test_a_floating_base_robot_of_example_robot_data_is_built_on_a_fixed_base(tmp_path: Path) -> None:
    """go1's loader gives it a floating base: its trunk is held at the world's origin, the other legs locked."""
    path = tmp_path / "variant.toml"
    path.write_text('extends = "panda-wall"\n\n[robot]\nexample_robot_data = "go1"\nee_frame = "FR_foot"\n')
    robot = make_robot(Scenario.load(path))
    assert robot.joint_names == ["FR_hip_joint", "FR_thigh_joint", "FR_calf_joint"]
    assert len(robot.default_locked) == 9 and robot.default_locked["RL_calf_joint"] == pytest.approx(-0.888)
    assert "floating base is held fixed" in robot.arm_notes[-1]
