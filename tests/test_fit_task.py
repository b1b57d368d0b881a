"""``rbfcontrol fit-task SCENARIO --out FILE.toml`` (issue 34, item 2): from a scenario that names only the arm
(``extends = "panda-wall"``, ``[robot] example_robot_data = "NAME"``), a scenario file whose task fits the arm and
runs: exact's RMS error below 1 mm, rbf's below pd's (short runs here; benchmarks/bench_arms.py runs them whole).

References: the source's own numbers (panda-wall: a spiral of radius 0.12 m about x = 0.45 m, the wall at 0.52 m;
its share of contact computed here from eq. 24), the arms' tool frames as their URDFs name them, the fitted plan's
joint path against the limits.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.scenario.build import make_robot, plan_run
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

EXIT_USAGE = 2
RUN_S = 1.5  # [s] each controller's run
EXACT_BOUND_M = 1e-3  # [m] (issue 34)
MARGIN_DEG, CONDITION_SHARE = 5.0, 0.1  # (issue 34)
SOURCE_CENTER_X_M, SOURCE_RADIUS_M, SOURCE_WALL_M, SOURCE_DURATION_S = 0.45, 0.12, 0.52, 10.0  # panda-wall
#: the tool frame the model loader chooses for each (rbfcontrol/model/arm_tree.py; tests/test_arm_defaults.py says
#: why each is the frame a reader of its URDF would pick)
FRAMES = {"ur5": "tool0", "ur10": "tool0", "ur5_limited": "tool0", "ur10_limited": "tool0", "ur3_limited": "tool0",
          "panda": "panda_hand_tcp", "kinova": "j2s6s200_end_effector", "xarm7": "link_eef", "z1": "link06",
          "bravo7_no_ee": "contact_point", "talos_arm": "wrist_left_ft_tool_link", "bravo7_gripper": "grasping_poing",
          "tiago_no_hand": "wrist_ft_tool_link"}
#: arms that may end in one line (none today: the target of issue 34 is that none does)
KNOWN_GAPS: set[str] = set()


def _source(folder: Path, arm: str, extra: str = "") -> Path:
    path = folder / f"{arm}.toml"
    path.write_text(f'extends = "panda-wall"\n\n[robot]\nexample_robot_data = "{arm}"\n{extra}')
    return path


def _fit(capsys: pytest.CaptureFixture[str], source: Path, out: Path) -> tuple[int, list[str], list[str]]:
    status = main(["fit-task", str(source), "--out", str(out)])
    captured = capsys.readouterr()
    return status, captured.out.strip().splitlines(), captured.err.strip().splitlines()


def _contact_share(center_x_m: float, radius_m: float, wall_m: float) -> float:
    """The share of the 100 Hz samples of eq. (24) over the source's run inside the wall (x_c > p)."""
    t = np.arange(0.0, SOURCE_DURATION_S + 1e-12, 0.01)
    return float(np.mean(center_x_m + radius_m * np.cos(np.pi * t) - wall_m > 0.0))


def _runs_to_target(fitted: Path) -> None:
    scenario = Scenario.load(fitted).with_overrides(duration_s=RUN_S)
    runs = {kind: simulate(scenario, kind, log_true_matrices=False) for kind in ("exact", "pd", "rbf")}
    rms = {kind: r.metrics["rms_impedance_error_m"] for kind, r in runs.items()}
    assert rms["exact"] < EXACT_BOUND_M and rms["rbf"] < rms["pd"], rms


def test_fit_task_moves_the_paper_task_onto_the_ur5_keeps_its_contact_and_writes_a_file_that_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ur5-fit.toml"
    status, lines, err = _fit(capsys, _source(tmp_path, "ur5"), out)
    assert status == 0 and not err
    assert lines[0] == "ee_frame: 'tool0' (chosen: the tip of the chain of revolute joints from the base)"
    assert lines[1].startswith("centre: [") and "] m, scale " in lines[1]
    assert lines[2].startswith("wall position: ") and " m along its normal" in lines[2]
    data = tomllib.loads(out.read_text())
    scale = float(lines[1].split("scale ")[1].split()[0])
    center, radius, wall = data["trajectory"]["center"], data["trajectory"]["radius"], data["environment"]["position"]
    assert radius == pytest.approx(scale * SOURCE_RADIUS_M, rel=1e-12)
    assert wall - center[0] == pytest.approx(scale * (SOURCE_WALL_M - SOURCE_CENTER_X_M), abs=2e-6)
    assert _contact_share(center[0], radius, wall) == _contact_share(SOURCE_CENTER_X_M, SOURCE_RADIUS_M,
                                                                     SOURCE_WALL_M)
    assert f"in contact {100 * _contact_share(center[0], radius, wall):.1f} %" in lines[2]
    scenario = Scenario.load(out)
    robot = make_robot(scenario)
    q_path = plan_run(scenario, robot).q_path_rad
    room_deg = np.degrees(np.minimum(q_path - robot.q_lower_rad, robot.q_upper_rad - q_path))
    assert room_deg.min() >= MARGIN_DEG
    assert max(robot.condition_number(q) for q in q_path[::10]) <= CONDITION_SHARE * robot.max_condition
    _runs_to_target(out)


@pytest.mark.parametrize("arm", [arm for arm in FRAMES if arm != "ur5"])
def test_every_fixed_base_arm_of_example_robot_data_ends_in_a_run_or_in_one_line(
        arm: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / f"{arm}-fit.toml"
    status, lines, err = _fit(capsys, _source(tmp_path, arm), out)
    if status != 0:
        assert arm in KNOWN_GAPS, err
        assert status == EXIT_USAGE and len(err) == 1 and err[0].startswith("rbfcontrol: error: ")
        return
    assert lines[0].startswith(f"ee_frame: '{FRAMES[arm]}' (chosen")
    _runs_to_target(out)


@pytest.mark.parametrize(("case", "message"), [
    ("missing", "no such scenario file"), ("unknown arm", "unknown example-robot-data robot 'pandas'"),
    ("no fit", "no task fits 'ur5'")])
def test_bad_input_is_one_line_and_exit_2(case: str, message: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    if case == "missing":
        source = tmp_path / "absent.toml"
    elif case == "unknown arm":
        source = tmp_path / "pandas.toml"
        source.write_text('extends = "panda-wall"\n\n[robot]\nexample_robot_data = "pandas"\n')
    else:  # a spiral of 6 m: at the smallest scale still 1.2 m, beyond the UR5's reach
        source = _source(tmp_path, "ur5", "\n[trajectory]\nradius = 6.0\nomega = 1.0\n")
    status, lines, err = _fit(capsys, source, tmp_path / "out.toml")
    assert status == EXIT_USAGE and not lines and len(err) == 1 and message in err[0], err
    assert err[0].startswith("rbfcontrol: error: ") and not (tmp_path / "out.toml").exists()


def test_a_fitted_file_written_elsewhere_finds_the_sources_files(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    """paper-learned starts from a model file beside it (controller.rbf.weights, relative to its folder): the fitted
    file, in another folder, names it by its absolute path, and so does a file that extends paper-learned."""
    source = tmp_path / "mine.toml"
    source.write_text('extends = "paper-learned"\n')
    for name in ("paper-learned", str(source)):
        out = tmp_path / "elsewhere" / f"{Path(name).stem}-fit.toml"
        out.parent.mkdir(exist_ok=True)
        status, _, err = _fit(capsys, Path(name), out)
        assert status == 0 and not err, err
        weights = Path(tomllib.loads(out.read_text())["controller"]["rbf"]["weights"])
        assert weights.is_absolute() and weights.name == "excite-model.npz" and weights.is_file()
        assert Scenario.load(out).duration_s == SOURCE_DURATION_S


def test_a_source_without_an_environment_table_has_its_default_wall_placed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """[environment] left out: the wall is there by default (kind = 'wall'), and the fit places it."""
    text = (Path(__file__).resolve().parents[1] / "rbfcontrol/scenario/scenarios/paper-tuned.toml").read_text()
    start, end = text.index("[environment]"), text.index("\n[", text.index("[environment]") + 1)
    source = tmp_path / "no-environment.toml"
    source.write_text(text[:start] + text[end + 1:])
    out = tmp_path / "fit.toml"
    status, lines, err = _fit(capsys, source, out)
    assert status == 0 and not err, err
    assert "position" in tomllib.loads(out.read_text())["environment"] and lines[2].startswith("wall position: ")
