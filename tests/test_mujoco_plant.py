"""MuJoCo as a second plant (issue 32, in part): its dynamics against Pinocchio's under the same torques, the spring
wall's run against the Pinocchio plant's, the run folder's plant.urdf, and the refusals of plant.engine."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from scenario_text import simulate_refusal

from rbfcontrol.app.cli import main
from rbfcontrol.errors import ScenarioError, URDFError
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.mujoco_plant import MujocoPlant
from rbfcontrol.sim.plant import Plant

MUJOCO = {"plant.engine": "mujoco"}


@pytest.mark.parametrize("arm", ["paper", "ur5-wall", "panda-wall"])
def test_out_of_contact_mujoco_and_pinocchio_agree_to_1e_8_rad_over_a_second(arm: str) -> None:
    """The same torque sequence (a sum of sines, 1 kHz, 1 s) from the same state: the two plants' joint paths
    agree to 1e-8 rad (the issue's bound; measured 4e-12 on the Panda, whose locked fingers MuJoCo fuses)."""
    robot = make_robot(Scenario.load(arm))
    mujoco, pinocchio = MujocoPlant(robot, robot.urdf_xml, None), Plant(robot, None, native=False)
    q0 = np.random.default_rng(0).uniform(-1.0, 1.0, robot.n)
    np.testing.assert_allclose(mujoco.tip(q0), robot.position(q0), rtol=0.0, atol=1e-14)
    states = [(q0.copy(), np.zeros(robot.n)), (q0.copy(), np.zeros(robot.n))]
    for k in range(1000):
        tau = 2.0 * np.sin(0.01 * k + np.arange(robot.n))  # [N m]
        states = [plant.step(*state, tau, 1e-3) for plant, state in zip((mujoco, pinocchio), states, strict=True)]
    assert np.abs(states[0][0] - states[1][0]).max() < 1e-8
    assert np.abs(states[0][0] - q0).max() > 0.1  # the arm moved


def test_the_papers_exact_run_on_the_spring_wall_matches_the_pinocchio_plants() -> None:
    """engine = mujoco with eq. (25)'s spring wall: the paper's exact run (1.5 s, in contact from 0.4 s) follows the
    Pinocchio plant's to 1e-6 m, and F_e to 1e-6 N; the run says it takes the reference path because of
    plant.engine."""
    sc = Scenario.load("paper").with_overrides(duration_s=1.5)
    pin_run = simulate(sc, "exact")
    mj_run = simulate(apply_overrides(Scenario.load("paper"), MUJOCO).with_overrides(duration_s=1.5), "exact")
    assert mj_run.meta["engine"]["path"] == "reference" and mj_run.meta["engine"]["key"] == "plant.engine"
    assert np.abs(pin_run.log["F_e"]).max() > 10.0
    np.testing.assert_allclose(mj_run.log["x"], pin_run.log["x"], rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(mj_run.log["F_e"], pin_run.log["F_e"], rtol=0.0, atol=1e-6)


def test_the_run_folder_holds_the_plants_urdf(tmp_path: Path) -> None:
    scenario = tmp_path / "mj.toml"
    scenario.write_text('extends = "paper"\n\n[plant]\nengine = "mujoco"\nmass_scale = 1.2\n', encoding="utf-8")
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", str(scenario), "--duration", "0.02", "--no-figures", "--no-viewer",
                 "--quiet", "--out", str(out)]) == 0
    heavier = Robot.from_urdf(out / "plant.urdf")
    model = make_robot(Scenario.load("paper")).model
    assert heavier.model.inertias[1].mass == pytest.approx(1.2 * model.inertias[1].mass)


@pytest.mark.parametrize(("table", "key", "message"), [
    ('engine = "mujocco"', "plant.engine", "'mujoco'"),
    ('engine = "mujoco"\n\n[payload]\nmass = 0.5\ntime = 0.0', "plant.engine", "payload"),
])
def test_a_bad_engine_is_refused_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str,
                                               key: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(f'extends = "paper"\n\n[plant]\n{table}\n', encoding="utf-8")
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and key in lines[0] and message in lines[0], lines


@pytest.mark.filterwarnings("ignore:.*triangle inequality")
def test_an_arm_mujoco_cannot_compile_is_refused_with_mujocos_message() -> None:
    """puma560 as published has a link with a zero principal inertia, which MuJoCo refuses."""
    robot = Robot.from_dh(DHTable.from_preset("puma560"))
    with pytest.raises(URDFError, match="MuJoCo cannot compile the arm") as err:
        MujocoPlant(robot, robot.urdf_xml, None)
    assert err.value.key == "plant.engine" and "inertia" in str(err.value).lower()


def test_without_mujoco_the_engine_is_refused_saying_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)
    robot = make_robot(Scenario.load("paper"))
    with pytest.raises(ScenarioError, match=r"pip install") as err:
        MujocoPlant(robot, robot.urdf_xml, None)
    assert err.value.key == "plant.engine"
