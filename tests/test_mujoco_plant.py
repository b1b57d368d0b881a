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
from rbfcontrol.scenario.simulation import Result, simulate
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
    Pinocchio plant's to 1e-6 m, and F_e to 1e-6 N, on the compiled engine (the C++ MuJoCo step) and on the
    reference path (the Python plant)."""
    sc = Scenario.load("paper").with_overrides(duration_s=1.5)
    pin_run = simulate(sc, "exact")
    mujoco = apply_overrides(Scenario.load("paper"), MUJOCO).with_overrides(duration_s=1.5)
    assert np.abs(pin_run.log["F_e"]).max() > 10.0
    for engine, path in (("auto", "compiled"), ("reference", "reference")):
        mj_run = simulate(mujoco, "exact", engine=engine)
        assert mj_run.meta["engine"]["path"] == path
        np.testing.assert_allclose(mj_run.log["x"], pin_run.log["x"], rtol=0.0, atol=1e-6)
        np.testing.assert_allclose(mj_run.log["F_e"], pin_run.log["F_e"], rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("arm", ["paper", "ur5-wall", "panda-wall"])
def test_the_compiled_mujoco_step_is_the_python_plants_and_its_kinematics_pinocchios(arm: str) -> None:
    """mujoco_step.cpp against MujocoPlant's Python (native=False), with friction and the wall: the same states to
    rounding over 200 steps (tanh and the wall's dot product in C++ and NumPy: 7e-18 rad on the Panda); its J (6×n)
    and tip equal Pinocchio's to 1e-14."""
    import pinocchio as pin

    from rbfcontrol.sim.friction import Friction

    scenario = Scenario.load(arm)
    robot, friction = make_robot(scenario), Friction(viscous=(0.5,), coulomb=(2.0,), velocity=(0.01,))
    wall = scenario.wall
    fast, slow = (MujocoPlant(robot, robot.urdf_xml, wall, friction, native=native) for native in (True, False))
    assert fast.compiled_step is not None and slow.compiled_step is None
    rng = np.random.default_rng(3)
    q, dq = rng.uniform(-1.0, 1.0, robot.n), rng.normal(size=robot.n)
    states = [(q, dq), (q, dq)]
    for k in range(200):
        tau = 5.0 * np.sin(0.05 * k + np.arange(robot.n))
        states = [plant.step(*state, tau, 5e-4) for plant, state in zip((fast, slow), states, strict=True)]
    np.testing.assert_allclose(states[0][0], states[1][0], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(states[0][1], states[1][1], rtol=0.0, atol=1e-10)
    jac, tip = np.zeros((6, robot.n), order="F"), np.zeros(3)
    fast.compiled_step.kinematics(q, jac, tip)
    ref = pin.computeFrameJacobian(robot.model, robot.data, robot.config(q), robot.ee_id, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(jac, ref, rtol=0.0, atol=1e-14)
    np.testing.assert_allclose(tip, robot.data.oMf[robot.ee_id].translation, rtol=0.0, atol=1e-14)


def test_the_run_folder_holds_the_plants_urdf(tmp_path: Path) -> None:
    scenario = tmp_path / "mj.toml"
    scenario.write_text('extends = "paper"\n\n[plant]\nengine = "mujoco"\nmass_scale = 1.2\n', encoding="utf-8")
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", str(scenario), "--duration", "0.02", "--no-figures", "--no-viewer",
                 "--quiet", "--out", str(out)]) == 0
    heavier = Robot.from_urdf(out / "plant.urdf")
    model = make_robot(Scenario.load("paper")).model
    assert heavier.model.inertias[1].mass == pytest.approx(1.2 * model.inertias[1].mass)


def _contact_run(duration_s: float, **environment: object) -> tuple[Result, Result]:
    """The paper's exact run on the Pinocchio plant's spring wall, and on MuJoCo's contact with ``environment``."""
    spring = simulate(apply_overrides(Scenario.load("paper"), {f"environment.{k}": v for k, v in environment.items()
                                                               if k != "friction"}).with_overrides(
        duration_s=duration_s), "exact")
    mujoco = simulate(apply_overrides(Scenario.load("paper"), {**MUJOCO, "environment.contact": "mujoco", **{
        f"environment.{k}": v for k, v in environment.items()}}).with_overrides(duration_s=duration_s), "exact")
    assert mujoco.meta["engine"]["path"] == "compiled"  # the C++ step maps the solref and reads the force
    return spring, mujoco


def test_mujocos_contact_follows_the_spring_walls_force_within_5_percent() -> None:
    """contact = mujoco, μ = 0, the paper's exact run for 10 s: F_e is within 5 % of the Pinocchio plant's at every
    sample where that is above 20 N (the issue's target; measured 0.34 %), and has no tangential part."""
    spring, mujoco = _contact_run(10.0)
    ref, mine = spring.log["F_e"], mujoco.log["F_e"]
    above = np.linalg.norm(ref, axis=1) > 20.0
    assert above.sum() > 1000 and np.abs(mine[above, 0] / ref[above, 0] - 1.0).max() < 0.05
    assert np.abs(mine[:, 1:]).max() == 0.0


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_the_compiled_contact_is_the_python_plants(mu: float) -> None:
    """mujoco_step.cpp's contact (the solref mapped at each RK4 stage, F_e from mj_contactForce) inside the
    compiled period against the reference path's Python plant: the paper's exact run, 2 s in contact, to 1e-9 m
    and 1e-6 N."""
    scenario = apply_overrides(Scenario.load("paper"), {**MUJOCO, "environment.contact": "mujoco",
                                                        "environment.friction": mu}).with_overrides(duration_s=2.0)
    fast, slow = simulate(scenario, "exact"), simulate(scenario, "exact", engine="reference")
    assert (fast.meta["engine"]["path"], slow.meta["engine"]["path"]) == ("compiled", "reference")
    assert np.abs(slow.log["F_e"]).max() > 50.0
    np.testing.assert_allclose(fast.log["x"], slow.log["x"], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(fast.log["F_e"], slow.log["F_e"], rtol=0.0, atol=1e-6)


def test_mujocos_contact_with_friction_stays_inside_the_cone_and_slides() -> None:
    """μ = 0.5: at every sample |F_t| <= μ F_n (1e-6 N of slack), and the sliding tip's friction reaches most of
    μ F_n (the rows are not left at the normal row's soft impedance)."""
    _, mujoco = _contact_run(6.0, friction=0.5)
    f = mujoco.log["F_e"]
    tangential = np.linalg.norm(f[:, 1:], axis=1)
    assert np.all(tangential <= 0.5 * f[:, 0] + 1e-6)
    assert tangential.max() > 0.8 * 0.5 * f[:, 0].max()


def test_the_walls_damping_adds_b_times_the_penetration_rate_on_both_plants() -> None:
    """environment.damping = 30 N s/m: the Pinocchio plant's logged F_e is K_e δ + B_e δ̇ (δ̇ = n · J q̇ from the
    log), never pulling; MuJoCo's contact with the same damping follows it within 5 % above 20 N."""
    spring, mujoco = _contact_run(6.0, damping=30.0)
    robot = make_robot(Scenario.load("paper"))
    log = spring.log
    rate = np.array([(robot.jacobian(q) @ dq)[0] for q, dq in zip(log["q"], log["dq"], strict=True)])
    depth = log["x"][:, 0] - 1.0
    expected = np.where(depth > 0.0, np.maximum(800.0 * depth + 30.0 * rate, 0.0), 0.0)
    np.testing.assert_allclose(log["F_e"][:, 0], expected, rtol=0.0, atol=1e-9)
    assert np.abs(30.0 * rate[depth > 0]).max() > 5.0  # the damping matters
    above = log["F_e"][:, 0] > 20.0
    assert np.abs(mujoco.log["F_e"][above, 0] / log["F_e"][above, 0] - 1.0).max() < 0.05


@pytest.mark.parametrize(("section", "table", "key", "message"), [
    ("plant", 'engine = "mujocco"', "plant.engine", "'mujoco'"),
    ("plant", 'engine = "mujoco"\n\n[payload]\nmass = 0.5\ntime = 0.0', "plant.engine", "payload"),
    ("environment", 'contact = "mujoco"', "environment.contact", "plant.engine = 'mujoco'"),
    ("environment", 'contact = "mujocco"', "environment.contact", "'mujoco'"),
    ("environment", "friction = 0.5", "environment.friction", "contact = 'mujoco'"),
    ("environment", "friction = -0.5", "environment.friction", ">= 0"),
    ("environment", "damping = -1.0", "environment.damping", ">= 0"),
    ("environment", 'contact = "mujoco"\nstiffness = 1e6\n\n[plant]\nengine = "mujoco"\n\n[simulation]\n'
                    "substeps = 1", "simulation.substeps", "use substeps >="),
])
def test_a_bad_engine_or_contact_is_refused_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                          section: str, table: str, key: str, message: str) -> None:
    """Each refused before the run: exit status 2, one line naming the key and the value that would do (a wall
    too stiff for the step: MuJoCo's time constant, 1/ω, below two steps)."""
    path = tmp_path / "bad.toml"
    path.write_text(f'extends = "paper"\n\n[{section}]\n{table}\n', encoding="utf-8")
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


def test_a_batch_over_the_walls_friction_equals_its_single_runs() -> None:
    """environment.friction is an ordinary key: a batch of two MuJoCo-contact episodes (μ = 0 and 0.5) on two
    threads gives each its own single run's log, to 1e-12 m (each plant has its own MjData)."""
    import rbfcontrol

    scenarios = [apply_overrides(Scenario.load("paper"), {**MUJOCO, "environment.contact": "mujoco",
                                                          "environment.friction": mu}).with_overrides(duration_s=1.0)
                 for mu in (0.0, 0.5)]
    for scenario, batched in zip(scenarios, rbfcontrol.simulate_batch(scenarios, "exact", threads=2), strict=True):
        single = simulate(scenario, "exact")
        np.testing.assert_allclose(batched.log["x"], single.log["x"], rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(batched.log["F_e"], single.log["F_e"], rtol=0.0, atol=1e-9)


def test_a_sweep_over_the_walls_friction_runs_each_point_on_mujocos_contact(tmp_path: Path) -> None:
    """environment.friction is an ordinary sweep key: a grid over μ on MuJoCo's contact, on two local worker
    processes, gives each row the metrics of its own simulate call (to the batch's 1e-9), and μ changes them."""
    from sweep_text import write_spec

    from rbfcontrol.sweep.engines import LocalEngine
    from rbfcontrol.sweep.run import run_sweep
    from rbfcontrol.sweep.spec import load_spec

    (tmp_path / "wall.toml").write_text('extends = "paper"\n\n[plant]\nengine = "mujoco"\n\n[environment]\n'
                                        'contact = "mujoco"\n', encoding="utf-8")
    spec = load_spec(write_spec(tmp_path, 'scenario = "wall.toml"\ncontroller = "exact"\nduration = 1.0\n\n[grid]\n'
                                          '"environment.friction" = [0.0, 0.5]\n'))
    rows = run_sweep(spec, tmp_path / "out", make_engine=lambda writer: LocalEngine(2, writer)).rows
    assert [r.status for r in rows] == ["ok", "ok"] and [r.params for r in rows] == [
        {"environment.friction": 0.0}, {"environment.friction": 0.5}]
    for row in rows:
        alone = simulate(apply_overrides(Scenario.load(tmp_path / "wall.toml"), {"simulation.duration": 1.0,
                                                                                  **row.params}), "exact").metrics
        key = "rms_impedance_error_m"
        assert row.metrics[key] == pytest.approx(alone[key], rel=1e-9)
    assert rows[0].metrics["rms_impedance_error_m"] != rows[1].metrics["rms_impedance_error_m"]
