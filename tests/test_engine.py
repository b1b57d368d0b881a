"""The compiled engine's declaration (rbfcontrol/sim/engine/declaration.py): every run says which path it took, and
every scenario key, set to a valid value of its own, either keeps the run compiled, with the reference path's
log, or sends it to the reference path naming that key. A plant the compiled plant does not implement (a subclass, a
stand-in, a changed gravity) never reaches it.

The walk's base is ``paper`` for :data:`WALK_S` (the rbf controller with eq. 23: compiled); the keys of the arm
that only a redundant arm has (``posture.*``, ``robot.example_robot_data``...) walk on ``ur5-wall``.
"""

from __future__ import annotations

import copy
import json
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from tables import REPO_ROOT

from rbfcontrol.app.cli import main
from rbfcontrol.errors import UnknownNameError
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot
from rbfcontrol.model.urdf import dh_to_urdf
from rbfcontrol.scenario.batch import simulate_batch
from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.extends import SCENARIO_DIR
from rbfcontrol.scenario.overrides import apply_overrides, scenario_keys
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.engine import native_plant
from rbfcontrol.sim.engine.declaration import COMPILED, REFERENCE
from rbfcontrol.sim.plant import Plant

WALK_S = 0.03  #: [s] of each walked run: 30 periods, every part of the period and of the plant taken
X_RTOL, Q_RTOL, F_ATOL_N = 1e-9, 1e-9, 1e-6  #: the issue's bounds on a compiled run against the reference path
PRESET_DH = REPO_ROOT / "rbfcontrol" / "model" / "presets" / "paper-3r.toml"
#: Stands for a URDF of the paper's arm with a fourth joint at the tip (no length, no mass), for the walk of
#: ``robot.locked_joints``: locked, the arm is the paper's 3R arm again.
FOUR_JOINTS = "<the paper's arm with a fourth joint>"

#: One valid value for each scenario key, other than the base's (None: drop the key), and the other keys it
#: needs to be read (a key alone that needs a companion, such as ``controller.composite`` without its law, is
#: walked on the companion too: the run must then fall back naming one of them). "ur5" walks on ur5-wall. The
#: posture task's keys walk on the paper's arm, which has no null space: they change nothing there, and the
#: run stays compiled; on a redundant arm the arm itself sends the run to the reference path.
WALK: dict[str, tuple[Any, dict[str, Any]]] = {
    "robot.preset": ("paper-3r-printed", {"robot.ik_seed_deg": None}),
    "robot.dh": (str(PRESET_DH), {"robot.preset": None}),
    "robot.urdf": (str(REPO_ROOT / "urdf" / "paper-3r.urdf"), {"robot.preset": None}),
    "robot.example_robot_data": ("ur5", {"ur5": True}),
    "robot.ee_frame": ("ee", {"robot.preset": None, "robot.urdf": str(REPO_ROOT / "urdf" / "paper-3r.urdf")}),
    "robot.locked_joints": ({"joint4": 0.2}, {"robot.preset": None, "robot.urdf": FOUR_JOINTS}),
    "robot.ik_seed_deg": ([40.0, 35.0, -95.0], {}),
    "robot.max_condition": (500.0, {}),
    "trajectory.kind": ("multisine", {"trajectory.radius": None, "trajectory.z_rate": None,
                                      "trajectory.omega": 1.0, "trajectory.harmonics": [1, 2],
                                      "trajectory.amplitudes": [[0.05, 0.0], [0.0, 0.05], [0.0, 0.0]],
                                      "trajectory.center": [0.8, 1.0, 0.0], "environment.kind": "none",
                                      "simulation.start": "reference"}),
    "trajectory.center": ([1.0, 1.02, 0.0], {}),
    "trajectory.radius": (0.28, {}),
    "trajectory.omega": (3.0, {}),
    "trajectory.z_rate": (0.04, {}),
    "trajectory.z_amplitude": (0.02, {"trajectory.z_rate": None, "trajectory.z_omega": 2.0}),
    "trajectory.z_omega": (2.0, {"trajectory.z_rate": None, "trajectory.z_amplitude": 0.02}),
    "trajectory.harmonics": ([1, 3], {"trajectory.kind": "multisine", "trajectory.radius": None,
                                      "trajectory.z_rate": None, "trajectory.omega": 1.0,
                                      "trajectory.amplitudes": [[0.05, 0.0], [0.0, 0.05], [0.0, 0.0]],
                                      "trajectory.center": [0.8, 1.0, 0.0], "environment.kind": "none",
                                      "simulation.start": "reference"}),
    "trajectory.amplitudes": ([[0.04, 0.0], [0.0, 0.05], [0.01, 0.0]], {
        "trajectory.kind": "multisine", "trajectory.radius": None, "trajectory.z_rate": None,
        "trajectory.omega": 1.0, "trajectory.harmonics": [1, 2], "trajectory.center": [0.8, 1.0, 0.0],
        "environment.kind": "none", "simulation.start": "reference"}),
    "trajectory.phases": ([[0.1, 0.0], [0.0, 0.2], [0.0, 0.0]], {
        "trajectory.kind": "multisine", "trajectory.radius": None, "trajectory.z_rate": None,
        "trajectory.omega": 1.0, "trajectory.harmonics": [1, 2], "trajectory.center": [0.8, 1.0, 0.0],
        "trajectory.amplitudes": [[0.05, 0.0], [0.0, 0.05], [0.0, 0.0]], "environment.kind": "none",
        "simulation.start": "reference"}),
    "environment.kind": ("none", {"environment.position": None, "environment.normal": None,
                                  "environment.stiffness": None}),
    "environment.position": (1.01, {}),
    "environment.normal": ([1.0, 0.0, 0.0001], {}),
    "environment.stiffness": (700.0, {}),
    "impedance.mass": (1.2, {}),
    "impedance.damping": (45.0, {}),
    "impedance.stiffness": (850.0, {}),
    "controller.kind": ("pd", {}),
    "controller.lambda": (9.0, {}),
    "controller.k": (180.0, {}),
    "controller.k_s": (0.5, {}),
    "controller.boundary_layer": (0.01, {}),
    "controller.gamma": (0.3, {}),
    "controller.m": (0.7, {}),
    "controller.n": (0.5, {}),
    "controller.sigma": (0.01, {}),
    "controller.projection": (1e4, {}),
    "controller.dead_zone": (1e-4, {}),
    "controller.law": ("composite", {}),
    "controller.composite": (0.5, {"controller.law": "composite"}),
    "controller.rls_gain": (0.5, {"controller.law": "rls"}),
    "controller.forgetting": (0.999, {"controller.law": "rls"}),
    "controller.rls_every": (5, {"controller.law": "rls"}),
    "controller.initial_covariance": (20.0, {"controller.law": "rls"}),
    "controller.max_covariance": (1e3, {"controller.law": "rls"}),
    "controller.gamma_theta": (5.0, {"controller.kind": "parametric"}),
    "controller.theta_initial": ("zero", {"controller.kind": "parametric"}),
    "controller.theta_friction": (True, {"controller.kind": "parametric"}),
    "controller.theta_projection": (True, {"controller.kind": "parametric"}),
    "controller.theta_base": (True, {"controller.kind": "parametric"}),
    "plant.engine": ("mujoco", {}),
    "environment.contact": ("mujoco", {"plant.engine": "mujoco"}),
    "environment.damping": (20.0, {}),
    "environment.friction": (0.3, {"plant.engine": "mujoco", "environment.contact": "mujoco"}),
    "controller.theta_file": (str(REPO_ROOT / "tests" / "data" / "paper-theta.npz"),
                              {"controller.kind": "parametric", "controller.theta_initial": "file"}),
    "controller.theta_friction_velocity": (0.05, {"controller.kind": "parametric", "controller.theta_friction": True}),
    "controller.class": ("user_controllers:GravityOnly", {"controller.kind": "python"}),
    "controller.rbf.centres": ("grid", {"controller.rbf.nodes": 2}),
    "controller.rbf.nodes": (5, {}),
    "controller.rbf.c_form": ("linear_dq", {"controller.rbf.c_nodes": 3}),
    "controller.rbf.c_nodes": (3, {"controller.rbf.c_form": "linear_dq"}),
    "controller.rbf.box_margin": (0.2, {"controller.rbf.centres": "path_grid", "controller.rbf.nodes": 2}),
    "controller.rbf.q_box": ([-1.2, 1.2], {}),
    "controller.rbf.dq_box": ([-1.2, 1.2], {}),
    "controller.rbf.width_rule": ("spacing", {"controller.rbf.width": None}),
    "controller.rbf.width": (2.0, {}),
    "controller.rbf.width_factor": (1.5, {"controller.rbf.width_rule": "spacing", "controller.rbf.width": None}),
    "controller.rbf.centres_q": ([[0.5, 0.5, -1.5], [0.9, 0.4, -1.4]], {
        "controller.rbf.centres": "given", "controller.rbf.nodes": None,
        "controller.rbf.centres_z": [[0.5, 0.5, -1.5, 0.0, 0.0, 0.0], [0.9, 0.4, -1.4, 0.1, 0.1, 0.1]]}),
    "controller.rbf.centres_z": ([[0.5, 0.5, -1.5, 0.0, 0.0, 0.0], [0.9, 0.4, -1.4, 0.2, 0.1, 0.1]], {
        "controller.rbf.centres": "given", "controller.rbf.nodes": None,
        "controller.rbf.centres_q": [[0.5, 0.5, -1.5], [0.9, 0.4, -1.4]]}),
    "controller.rbf.initial": ("fit", {"controller.rbf.fit_samples": 200}),
    "controller.rbf.weights": (str(SCENARIO_DIR / "excite-model.npz"), {
        "controller.rbf.initial": "file", "trajectory.kind": "multisine", "trajectory.radius": None,
        "trajectory.z_rate": None, "trajectory.omega": 1.0, "trajectory.harmonics": [1, 2],
        "trajectory.amplitudes": [[0.05, 0.0], [0.0, 0.05], [0.0, 0.0]], "trajectory.center": [0.87607, 1.0, 0.05],
        "environment.kind": "none", "simulation.start": "reference"}),
    "controller.rbf.fit_samples": (200, {"controller.rbf.initial": "fit"}),
    "simulation.duration": (0.02, {}),
    "simulation.dt": (0.0005, {}),
    "simulation.integrator": ("euler", {"simulation.substeps": 8}),
    "simulation.substeps": (6, {}),
    "simulation.start": ("reference", {}),
    "simulation.seed": (7, {}),
    "sensor.noise_std": (0.5, {}),
    "sensor.dropout": ([0.01, 0.02], {}),
    "sensor.dropout_mode": ("hold", {"sensor.dropout": [0.01, 0.02]}),
    "posture.rest_deg": ([40.0, 35.0, -95.0], {}),
    "posture.stiffness": (300.0, {}),
    "posture.damping": (30.0, {}),
    "posture.gravity_compensation": (False, {}),
    "payload.mass": (0.5, {"payload.time": 0.01}),
    "payload.time": (0.01, {"payload.mass": 0.5}),
    "payload.offset": ([0.0, 0.0, 0.05], {"payload.mass": 0.5, "payload.time": 0.01}),
    "plant.mass_scale": ([1.2, 0.9, 1.1], {}),
    "plant.com_offset": ([0.0, 0.01, -0.02], {}),
    "plant.armature": (0.02, {}),
    "plant.friction_model": ("sigmoid", {"plant.friction_phi1": 0.5, "plant.friction_phi2": 5.0}),
    "plant.friction_viscous": (0.3, {}),
    "plant.friction_coulomb": (1.0, {}),
    "plant.friction_velocity": (0.05, {"plant.friction_coulomb": 1.0}),
    "plant.friction_phi1": (0.5, {"plant.friction_model": "sigmoid", "plant.friction_phi2": 5.0}),
    "plant.friction_phi2": (5.0, {"plant.friction_model": "sigmoid", "plant.friction_phi1": 0.5}),
    "plant.friction_phi3": (0.04, {"plant.friction_model": "sigmoid", "plant.friction_phi1": 0.5,
                                   "plant.friction_phi2": 5.0}),
    "plant.torque_limit": ([60.0, 40.0, 15.0], {}),
    "plant.torque_rate_limit": (1500.0, {}),
    "plant.velocity_limit": (5.0, {}),
    "plant.delay": (2, {}),
    "encoder.noise_std": (1e-4, {}),
    "encoder.resolution": (1e-4, {}),
    "encoder.velocity": ("difference", {}),
    "encoder.velocity_cutoff": (50.0, {"encoder.velocity": "difference"}),
    "encoder.seed": (3, {"encoder.noise_std": 1e-4}),
}


@cache
def _four_joint_urdf() -> str:
    text = PRESET_DH.read_text(encoding="utf-8") + "\n[[link]]\na = 0.0\nalpha_deg = 0.0\nd = 0.0\nmass = 0.0\n"
    folder = Path(tempfile.mkdtemp(prefix="rbfcontrol-engine-"))
    (folder / "arm4.toml").write_text(text, encoding="utf-8")
    path = folder / "arm4.urdf"
    path.write_text(dh_to_urdf(DHTable.from_toml(folder / "arm4.toml")), encoding="utf-8")
    return str(path)


def _walked(key: str) -> Scenario:
    value, extra = WALK[key]
    extra = dict(extra)
    base = Scenario.load("ur5-wall" if extra.pop("ur5", False) else "paper")
    data = copy.deepcopy(dict(base.raw))
    data.setdefault("simulation", {})["duration"] = WALK_S
    for dotted, setting in {**extra, key: value}.items():
        *tables, name = dotted.split(".")
        node = data
        for table in tables:
            node = node.setdefault(table, {})
        if setting == FOUR_JOINTS:
            setting = _four_joint_urdf()
        if setting is None:
            node.pop(name, None)
        else:
            node[name] = copy.deepcopy(setting)
    return Scenario.from_dict(data, name=base.name, source=f"{base.source} with {key} = {value!r}",
                              base_dir=Path(base.source).parent)


def test_the_walk_names_every_scenario_key() -> None:
    assert sorted(WALK) == sorted(scenario_keys())


@pytest.mark.parametrize("key", sorted(WALK))
def test_a_key_set_to_a_value_of_its_own_keeps_the_run_compiled_or_falls_back_naming_it(key: str) -> None:
    scenario = _walked(key)
    run = simulate(scenario, log_true_matrices=False)
    engine = run.meta["engine"]
    assert set(engine) == {"path", "key", "cause"} and engine["path"] in (COMPILED, REFERENCE)
    if engine["path"] == REFERENCE:
        named = {key, *(k for k in WALK[key][1] if k != "ur5")}
        assert engine["key"] in named, (key, engine)
        return
    assert engine["key"] is None
    reference = simulate(scenario, log_true_matrices=False, engine="reference")
    assert reference.meta["engine"]["path"] == REFERENCE
    for name, rtol in (("x", X_RTOL), ("q", Q_RTOL)):
        scale = np.abs(reference.log[name]).max()
        np.testing.assert_allclose(run.log[name], reference.log[name], rtol=0.0, atol=rtol * scale, err_msg=name)
    np.testing.assert_allclose(run.log["F_e"], reference.log["F_e"], rtol=0.0, atol=F_ATOL_N)


#: [m], [rad]: a batch's episode against the single run of the same scenario (the issue's 1e-12 m)
BATCH_TOL = 1e-12


@pytest.mark.parametrize("key", sorted(WALK))
def test_a_key_set_to_a_value_of_its_own_runs_in_a_batch_as_its_single_run(key: str) -> None:
    """The same for batches: two runs of the walked scenario in one batch on two threads, each episode the single
    run to 1e-12 m on the path the single run takes."""
    scenario = _walked(key)
    pair = simulate_batch([scenario, scenario], threads=2)
    single = simulate(scenario)
    for result in pair:
        assert result.meta["batch_episodes"] == 2 and result.meta["engine"] == single.meta["engine"]
        for name in ("x", "q"):
            np.testing.assert_allclose(result.log[name], single.log[name], rtol=0.0, atol=BATCH_TOL, err_msg=name)


def test_the_papers_run_is_compiled_with_every_controller_and_law() -> None:
    paper = Scenario.load("paper").with_overrides(duration_s=WALK_S)
    for controller in ("rbf", "pd", "exact", "parametric"):
        compiled = simulate(paper, controller).meta["engine"]
        assert compiled["path"] == COMPILED and compiled["key"] is None, controller
    for law in ("composite", "rls"):
        engine = simulate(apply_overrides(paper, {"controller.law": law})).meta["engine"]
        assert engine["path"] == COMPILED, law


def test_an_unknown_engine_is_refused_naming_the_ones_there_are() -> None:
    with pytest.raises(UnknownNameError, match="auto, reference"):
        simulate(Scenario.load("paper").with_overrides(duration_s=WALK_S), engine="fast")


# --- the plant: nothing the compiled plant lacks reaches it ------------------------------------------------
class _Damped(Plant):
    """A plant with joint damping: an override the compiled plant does not have."""

    def accel(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        return super().accel(q, dq, tau - 0.1 * dq)


def _paper_parts(**kwargs: Any) -> Any:
    return build(Scenario.load("paper").with_overrides(duration_s=WALK_S), **kwargs)


def test_a_plant_subclass_a_stand_in_or_an_unbuilt_plant_runs_on_the_reference_path() -> None:
    parts = _paper_parts()
    if not parts.plant.native:
        pytest.skip("the compiled plant is not built here")
    parts.plant = _Damped(parts.robot, parts.scenario.wall)
    loop = parts.loop()
    assert loop.engine.path == REFERENCE and loop.engine.feature == "plant" and "_Damped" in loop.engine.cause
    same_kinematics = Robot.from_dh(DHTable.from_preset("paper-3r"))  # another object: the plant's own arm
    assert _paper_parts(plant=Plant(same_kinematics, parts.scenario.wall)).loop().engine.path == COMPILED
    other_arm = Robot.from_dh(DHTable.from_preset("paper-3r-printed"))  # other lengths: the period measures wrong
    stand_in = _paper_parts(plant=Plant(other_arm, parts.scenario.wall)).loop().engine
    assert stand_in.path == REFERENCE and stand_in.feature == "plant" and "kinematics" in stand_in.cause


@pytest.mark.parametrize("change", ["set_gravity", "the model's gravity itself"])
def test_a_gravity_changed_after_the_plant_was_built_reaches_the_compiled_plant(change: str) -> None:
    """Robot.set_gravity counts as a change of the model (model_revision); a change made to the Pinocchio model
    directly is caught by the compiled plant's fingerprint of what it copied, when the loop is built: either way
    the compiled plant's copy is rebuilt, and steps as a plant built after the change does."""
    parts = _paper_parts()
    if not parts.plant.native:
        pytest.skip("the compiled plant is not built here")
    if change == "set_gravity":
        parts.robot.set_gravity([0.0, 0.0, -3.71])
    else:
        parts.robot.model.gravity.linear = np.array([0.0, 0.0, -3.71])
    stale = parts.plant.compiled_step if change != "set_gravity" else None  # the copy before the check
    loop = parts.loop()
    assert loop.engine.path == COMPILED and parts.plant.native, loop.engine
    assert parts.plant.compiled_step is not stale
    moon = loop.run()  # and the steps are the new gravity's: the same as a plant built after the change
    again = _paper_parts()
    again.robot.set_gravity([0.0, 0.0, -3.71])
    np.testing.assert_allclose(moon.log["q"], again.loop().run().log["q"], rtol=0.0, atol=1e-12)


# --- what a user sees -----------------------------------------------------------------------------------------
def test_simulate_says_once_on_stderr_why_a_run_is_on_the_reference_path_and_writes_it_to_run_json(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """No scenario key sends a run of the built-in arms to the reference path: the machine does, where the C++
    plant cannot be built (stood for by a library that is not there)."""
    monkeypatch.setattr(native_plant, "_library", lambda: None)
    out = tmp_path / "run"
    assert main(["simulate", "--scenario", "excite", "--duration", str(WALK_S), "--no-figures", "--no-viewer",
                 "--out", str(out)]) == 0
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "reference path" in line]
    assert len(lines) == 1 and "the compiled library" in lines[0] and "not built here" in lines[0], err
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["engine"]["path"] == REFERENCE and manifest["engine"]["key"] is None
    assert manifest["format_version"] == 1


def test_a_compiled_run_says_nothing_of_its_path_and_its_run_json_says_compiled(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--duration", str(WALK_S), "--no-figures", "--no-viewer", "--out", str(out)]) == 0
    assert "reference path" not in capsys.readouterr().err
    assert json.loads((out / "run.json").read_text())["engine"]["path"] == COMPILED

