"""A plant that is not the model: the ``[plant]`` table's arm changes (mass_scale, com_offset, armature) against
analytic consequences and a finite-difference gradient of the potential energy; "true" is the plant's in the log,
the held-out states and the exact controller, while ``nominal`` runs exact's law on the controllers' model; every
change at its default is today's plant, and bad values of every ``[plant]`` key (the arm's, the friction's, the
drives') are refused naming it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from scenario_text import simulate_refusal

from rbfcontrol.app.cli import main
from rbfcontrol.errors import ScenarioError
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import build, make_robot, plant_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.plant import Plant
from rbfcontrol.sim.plant_arm import ArmChanges, plant_arm, plant_urdf

SHORT_S = 0.3  #: [s] of each run
REL = 1e-12  #: [-] round-off on the arm's matrices


def _states(rng: np.random.Generator, n: int, count: int = 5) -> list[tuple[np.ndarray, np.ndarray]]:
    return [(rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 1.0, n)) for _ in range(count)]


@pytest.mark.parametrize("arm", ["paper", "ur5-wall"])
def test_a_mass_scale_scales_d_c_and_g_by_it(rng: np.random.Generator, arm: str) -> None:
    """Every inertial parameter of every link times s: the dynamics are linear in them, so D, C, G times s."""
    model = make_robot(Scenario.load(arm))
    heavy = plant_arm(model, ArmChanges(mass_scale=(1.3,)))
    assert heavy is not model and heavy.model is not model.model
    for q, dq in _states(rng, model.n):
        for mine, theirs in zip(heavy.joint_dynamics(q, dq), model.joint_dynamics(q, dq), strict=True):
            np.testing.assert_allclose(mine, 1.3 * theirs, rtol=REL, atol=REL * np.abs(theirs).max())


def test_an_armature_adds_to_ds_diagonal_alone(rng: np.random.Generator) -> None:
    model = make_robot(Scenario.load("paper"))
    rotors = plant_arm(model, ArmChanges(armature_kg_m2=(0.01, 0.02, 0.03)))
    for q, dq in _states(rng, 3):
        (d1, c1, g1), (d0, c0, g0) = rotors.joint_dynamics(q, dq), model.joint_dynamics(q, dq)
        np.testing.assert_allclose(d1 - d0, np.diag([0.01, 0.02, 0.03]), rtol=0.0, atol=1e-14)
        np.testing.assert_array_equal(c1, c0)
        np.testing.assert_array_equal(g1, g0)


def test_a_com_offset_moves_g_as_the_potential_energys_gradient_says(rng: np.random.Generator) -> None:
    """G = ∂V/∂q with V = −Σ m_i g·c_i(q), each centre c_i = ᵒM_i (c_i⁰ + δ_i): central differences of V, from the
    bodies' placements alone, against the plant arm's generalized gravity."""
    model = make_robot(Scenario.load("paper"))
    offsets = ((0.02, -0.01, 0.03), (0.0, 0.04, -0.02), (-0.03, 0.0, 0.01))
    moved = plant_arm(model, ArmChanges(com_offset_m=offsets))
    masses = [model.model.inertias[j].mass for j in range(1, 4)]
    levers = [np.asarray(model.model.inertias[j].lever) + np.asarray(offsets[j - 1]) for j in range(1, 4)]
    gravity = np.asarray(model.model.gravity.linear)
    data = model.model.createData()

    def potential(q: np.ndarray) -> float:
        pin.forwardKinematics(model.model, data, q)
        return -sum(m * gravity @ data.oMi[j].act(c) for j, m, c in zip(range(1, 4), masses, levers, strict=True))

    h = 1e-6
    for q, dq in _states(rng, 3):
        gradient = np.array([(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(moved.joint_dynamics(q, dq)[2], gradient, rtol=1e-7, atol=1e-7)
        assert not np.allclose(model.joint_dynamics(q, dq)[2], gradient, atol=1e-3)  # the offsets matter


@pytest.mark.parametrize("arm", ["paper", "panda-wall"])
def test_the_plants_urdf_gives_pinocchio_the_plants_d_and_g(rng: np.random.Generator, arm: str) -> None:
    """plant.urdf, read again as any URDF (the Panda's fingers locked, their links merged into the hand), against
    the plant's arm built in memory: the same D (the armature apart, which URDF cannot hold) and G."""
    model = make_robot(Scenario.load(arm))
    n = model.n
    changes = ArmChanges(mass_scale=tuple(np.linspace(0.8, 1.5, n)),
                         com_offset_m=tuple(map(tuple, rng.normal(0.0, 0.02, (n, 3)))), armature_kg_m2=(0.1,))
    truth = plant_arm(model, changes)
    text = plant_urdf(model, changes)
    assert text.startswith("<!-- The plant's arm") and "armature (rotor inertia" in text
    again = Robot(text, model.ee_frame, locked_joints=model.locked_joints, source="plant.urdf")
    for q, _ in _states(rng, n):
        d = pin.crba(truth.model, truth.data, truth.config(q)) - np.diag(truth.model.armature)
        np.testing.assert_allclose(pin.crba(again.model, again.data, again.config(q)), d, rtol=0.0,
                                   atol=REL * np.abs(d).max())
        g = pin.computeGeneralizedGravity(truth.model, truth.data, truth.config(q))
        np.testing.assert_allclose(pin.computeGeneralizedGravity(again.model, again.data, again.config(q)), g,
                                   rtol=0.0, atol=REL * np.abs(g).max())
    assert not np.allclose(pin.computeGeneralizedGravity(model.model, model.data, model.config(q)), g)


def test_with_every_key_at_its_default_the_plant_is_the_model_itself() -> None:
    sc = Scenario.load("paper")
    model = make_robot(sc)
    assert plant_robot(sc, model) is model
    assert plant_robot(Scenario.load("fault-payload"), model) is not model  # a payload changes a copy


def test_the_logs_true_matrices_are_the_plants_when_a_python_user_passes_another_arm() -> None:
    """The issue's new user: ``simulate(..., plant=Plant(other_robot, wall))`` with masses +20 %. The log's true
    G_x at the last step is the plant's, not the controllers' model's (today's bug: the model's)."""
    sc = Scenario.load("paper").with_overrides(duration_s=SHORT_S)
    model = make_robot(sc)
    heavy = plant_arm(model, ArmChanges(mass_scale=(1.2,)))
    run = simulate(sc, plant=Plant(heavy, sc.wall))
    assert run.meta["engine"]["path"] == "compiled"
    q, dq = run.log["q"][-1], run.log["dq"][-1]
    np.testing.assert_allclose(run.matrices["Gx"][-1], heavy.workspace_dynamics(q, dq)[2], rtol=1e-10)
    assert not np.allclose(run.matrices["Gx"][-1], model.workspace_dynamics(q, dq)[2], rtol=0.05)
    held = run.heldout
    assert held is not None and len(held)
    np.testing.assert_allclose(held.gx[0], heavy.workspace_dynamics(held.q[0], held.dq[0])[2], rtol=1e-10)


@pytest.mark.parametrize("fused", [True, False])
def test_exact_reads_the_plant_and_nominal_the_model(fused: bool) -> None:
    """Equal where the plant is the model; with masses +30 % the oracle stays on the path and the nominal law,
    whose model is 30 % light, does not."""
    sc = Scenario.load("paper").with_overrides(duration_s=SHORT_S)
    same = [build(sc, kind).loop(fused=fused).run().log["x"] for kind in ("exact", "nominal")]
    np.testing.assert_array_equal(same[0], same[1])
    heavy = apply_overrides(Scenario.load("paper"), {"plant.mass_scale": 1.3}).with_overrides(duration_s=SHORT_S)
    runs = {kind: build(heavy, kind).loop(fused=fused).run() for kind in ("exact", "nominal")}
    errors = {kind: float(np.sqrt(np.mean(np.sum((r.log["x"] - r.log["x_d"]) ** 2, axis=1))))
              for kind, r in runs.items()}
    assert errors["nominal"] > 5 * errors["exact"], errors
    for run in runs.values():  # both logs hold the plant's true matrices
        q, dq = run.log["q"][-1], run.log["dq"][-1]
        truth = plant_robot(heavy, make_robot(heavy)).workspace_dynamics(q, dq)
        np.testing.assert_allclose(run.matrices["Dx"][-1], truth[0], rtol=1e-10)


def test_a_payload_is_the_plants_and_the_oracles_alone() -> None:
    base = Scenario.load("fault-payload")
    assert base.payload is not None
    sc = base.with_overrides(duration_s=base.payload.time_s + 0.1)
    parts = build(sc, "nominal")
    loop = parts.loop()
    before = parts.robot.model.inertias[parts.robot.n].mass
    loop.run()
    assert parts.robot.model.inertias[parts.robot.n].mass == before  # the controllers' model: no payload
    assert loop.truth.model.inertias[parts.robot.n].mass == pytest.approx(before + base.payload.mass_kg)


def test_the_compiled_run_of_a_changed_plant_is_the_reference_paths() -> None:
    sc = apply_overrides(Scenario.load("ur5-wall"), {"plant.mass_scale": [1.1, 1.2, 1.3, 0.9, 0.8, 1.0],
                                                     "plant.armature": 0.05, "plant.com_offset": [0.0, 0.01, 0.0]}
                         ).with_overrides(duration_s=SHORT_S)
    for kind in ("rbf", "nominal"):
        fast, slow = simulate(sc, kind), simulate(sc, kind, engine="reference")
        assert fast.meta["engine"]["path"] == "compiled" and slow.meta["engine"]["path"] == "reference"
        np.testing.assert_allclose(fast.log["x"], slow.log["x"], rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(fast.matrices["Gx"], slow.matrices["Gx"], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("table", "key", "message"), [
    ("mass_scale = 0.0", "plant.mass_scale", "must be > 0"),
    ("mass_scale = -1.2", "plant.mass_scale", "must be > 0"),
    ("mass_scale = [1.0, 1.1]", "plant.mass_scale", "one value or 3"),
    ("armature = -0.1", "plant.armature", "must be >= 0"),
    ("armature = nan", "plant.armature", "finite"),
    ("com_offset = [0.0, 0.1]", "plant.com_offset", "3 numbers"),
    ("com_offset = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]", "plant.com_offset", "one value or 3"),
    ("friction = 0.5", "plant.friction", "unknown key"),
    ("friction_viscous = -0.5", "plant.friction_viscous", "must be >= 0"),
    ("friction_coulomb = [1.0, -2.0, 0.0]", "plant.friction_coulomb", "must be >= 0"),
    ("friction_velocity = 0.0", "plant.friction_velocity", "must be > 0"),
    ("friction_coulomb = [1.0, 2.0]", "plant.friction_coulomb", "one value or 3"),
    ('friction_model = "stribeck"', "plant.friction_model", "must be one of"),
    ("friction_phi1 = 0.5", "plant.friction_phi1", "belongs to friction_model = 'sigmoid'"),
    ('friction_model = "sigmoid"\nfriction_coulomb = 1.0', "plant.friction_coulomb", "belongs to friction_model"),
    ("torque_limit = 0.0", "plant.torque_limit", "must be > 0"),
    ("torque_limit = [10.0, 10.0]", "plant.torque_limit", "one value or 3"),
    ("torque_rate_limit = -5.0", "plant.torque_rate_limit", "must be > 0"),
    ("velocity_limit = 0.0", "plant.velocity_limit", "must be > 0"),
    ("delay = -1", "plant.delay", "whole number"),
    ("delay = 1.5", "plant.delay", "whole number"),
    ("delay = 100000", "plant.delay", "from 0 to 1000"),
    ("[encoder]\nnoise_std = -1e-4", "encoder.noise_std", "must be >= 0"),
    ("[encoder]\nresolution = 0.0", "encoder.resolution", "must be > 0"),
    ("[encoder]\nresolution = [1e-4, 1e-4]", "encoder.resolution", "one value or 3"),
    ('[encoder]\nvelocity = "tachometer"', "encoder.velocity", "must be one of"),
    ('[encoder]\nvelocity = "difference"\nvelocity_cutoff = 500.0', "encoder.velocity_cutoff", "Nyquist"),
    ("[encoder]\nvelocity_cutoff = 0.0", "encoder.velocity_cutoff", "must be > 0"),
    ("[encoder]\nseed = -3", "encoder.seed", "whole number"),
])
def test_a_bad_plant_or_encoder_key_is_refused_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                         table: str, key: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    section = table if table.startswith("[") else f"[plant]\n{table}"
    path.write_text(f'extends = "paper"\n\n{section}\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match=message) as err:
        sc = Scenario.load(path)
        plant_robot(sc, make_robot(sc))
    assert err.value.key == key
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and key in lines[0], lines


def test_the_plant_pages_examples_run(tmp_path: Path) -> None:
    """docs/plant.md: its scenario file loads, with the plant's arm built from it, and its Python prints the plant's
    G_x twice."""
    import re
    import subprocess
    import sys

    text = (Path(__file__).resolve().parents[1] / "docs" / "plant.md").read_text(encoding="utf-8")
    (toml,) = re.findall(r"```toml\n(.*?)```", text, re.S)
    path = tmp_path / "mismatch.toml"
    path.write_text(toml, encoding="utf-8")
    sc = Scenario.load(path)
    truth = plant_robot(sc, make_robot(sc))
    assert truth.model.armature[2] == pytest.approx(0.005)
    (code,) = re.findall(r"```python\n(.*?)```", text, re.S)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    first, second = (np.array(part.strip(" []").split(), dtype=float) for part in out.strip().split("] ["))
    np.testing.assert_allclose(first, second, rtol=1e-10)
    (command,) = re.findall(r"```console\n(.*?)```", text, re.S)
    args = [*command.split()[1:], "--duration", "0.05", "--no-figures", "--no-viewer", "--quiet",
            "--out", str(tmp_path / "run")]
    assert main(args) == 0
    meta = json.loads((tmp_path / "run" / "metrics.json").read_text(encoding="utf-8"))
    assert meta["controller"] == "nominal" and (tmp_path / "run" / "plant.urdf").is_file()
