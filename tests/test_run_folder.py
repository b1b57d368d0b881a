"""A run folder stands on its own (issue 15, items 2 and 3): what it ran, resolved (``scenario.toml``,
``robot.urdf``, the DH table copied), reproduced bit for bit from that file and viewed from any working
folder; and which run may write into which folder (``run.json``, ``--force``), never mixing two runs and
never touching a user's other file."""

from __future__ import annotations

import json
import shutil
import tomllib
import warnings
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.presets import preset_path
from rbfcontrol.model.urdf import dh_to_urdf
from rbfcontrol.scenario.scenario import Scenario

SHORT = ["--no-figures", "--no-viewer", "--quiet"]
DURATION_S = "0.05"  # 50 control periods: enough to differ between controllers, quick to run


def _simulate(*args: str) -> int:
    return main(["simulate", "--duration", DURATION_S, *SHORT, *args])


def _log(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "log.npz", allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _meta(folder: Path) -> dict:
    return json.loads(str(_log(folder)["meta"]))


@pytest.fixture
def user_scenario(tmp_path: Path) -> Path:
    """A user's scenario in its own folder: extends a built-in, names its own DH table by a relative path."""
    user = tmp_path / "user"
    user.mkdir()
    shutil.copyfile(preset_path("paper-3r"), user / "mine.toml")
    (user / "mine_dh.toml").write_text('extends = "paper"\n\n[robot]\ndh = "mine.toml"\n'
                                       'ik_seed_deg = [45.0, 30.0, -90.0]\n\n[impedance]\nstiffness = 1000.0\n')
    return user / "mine_dh.toml"


def test_a_run_folder_holds_what_it_ran_resolved(tmp_path: Path, user_scenario: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(user_scenario.parent)
    out = tmp_path / "run"
    assert _simulate("--scenario", user_scenario.name, "--controller", "pd", "--out", str(out)) == 0
    tables = tomllib.loads((out / "scenario.toml").read_text())
    assert "extends" not in tables and tables["name"] == "mine_dh"
    assert tables["controller"]["kind"] == "pd" and tables["simulation"]["duration"] == float(DURATION_S)
    assert tables["impedance"]["stiffness"] == 1000.0 and tables["environment"]["stiffness"] == 800.0  # merged
    assert tables["robot"]["dh"] == "robot_dh.toml"  # copied beside it
    assert (out / "robot_dh.toml").read_bytes() == (user_scenario.parent / "mine.toml").read_bytes()
    assert (out / "robot.urdf").read_text() == dh_to_urdf(DHTable.from_toml(user_scenario.parent / "mine.toml"))
    meta, metrics = _meta(out), json.loads((out / "metrics.json").read_text())
    assert meta["run_files"]["scenario"] == "scenario.toml" and meta["run_files"]["urdf"] == "robot.urdf"
    for record in (meta, metrics):
        assert record["seed"] == 0 and set(record["versions"]) >= {"rbfcontrol", "pinocchio", "numpy"}


def test_a_run_reproduces_bit_for_bit_from_its_scenario_file_in_another_folder(
        tmp_path: Path, user_scenario: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(user_scenario.parent)
    first = tmp_path / "first"
    assert _simulate("--scenario", user_scenario.name, "--out", str(first)) == 0
    moved = tmp_path / "moved"
    shutil.move(first, moved)  # the folder stands on its own: moved, it still runs
    shutil.rmtree(user_scenario.parent)  # and the user's files are gone
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["simulate", "--scenario", str(moved / "scenario.toml"), "--out", "again", *SHORT]) == 0
    a, b = _log(moved), _log(elsewhere / "again")
    assert sorted(a) == sorted(b)
    for key in a:
        if key != "meta":
            assert a[key].tobytes() == b[key].tobytes(), f"log.npz {key} differs"
    meta_a, meta_b = _meta(moved), _meta(elsewhere / "again")
    for key in ("scenario", "controller", "seed", "dt_s", "substeps", "versions"):
        assert meta_a[key] == meta_b[key]


def test_a_changed_plant_writes_its_arm_beside_the_models(tmp_path: Path) -> None:
    """paper-mismatch (links 30 % heavier): plant.urdf is robot.urdf with each link's mass times 1.3, named in the
    run's files; a run whose plant is its model writes none."""
    import xml.etree.ElementTree as ET

    assert _simulate("--scenario", "paper-mismatch", "--out", str(tmp_path / "mismatch")) == 0
    assert _simulate("--scenario", "paper", "--out", str(tmp_path / "paper")) == 0
    assert _meta(tmp_path / "mismatch")["run_files"]["plant_urdf"] == "plant.urdf"
    assert "plant_urdf" not in _meta(tmp_path / "paper")["run_files"]
    assert not (tmp_path / "paper" / "plant.urdf").exists()

    def masses(path: Path) -> dict[str, float]:
        root = ET.fromstring(path.read_text(encoding="utf-8").split("-->", 1)[-1])
        return {link.get("name"): float(m.get("value")) for link in root.iter("link")
                if (m := link.find("inertial/mass")) is not None}

    model, plant = masses(tmp_path / "mismatch" / "robot.urdf"), masses(tmp_path / "mismatch" / "plant.urdf")
    moved = [name for name in model if model[name] > 0.0]
    assert moved and all(plant[name] == pytest.approx(1.3 * model[name], rel=1e-15) for name in moved)


def test_view_rebuilds_a_user_scenario_run_from_any_working_folder(
        tmp_path: Path, user_scenario: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rbfcontrol.viewer.scene import ViewedRun

    monkeypatch.chdir(user_scenario.parent)
    assert _simulate("--scenario", user_scenario.name, "--out", str(tmp_path / "run")) == 0
    shutil.rmtree(user_scenario.parent)
    monkeypatch.chdir(tmp_path)
    run = ViewedRun.load(tmp_path / "run")
    assert run.robot.urdf_xml == (tmp_path / "run" / "robot.urdf").read_text()
    assert run.wall is not None and run.title == "mine_dh · controller rbf"


def test_a_scenario_changed_in_python_after_loading_warns_that_its_file_may_not_reproduce_it(tmp_path: Path) -> None:
    from dataclasses import replace

    from rbfcontrol.app.run_folder import write_run_files
    from rbfcontrol.scenario.build import make_robot

    scenario = Scenario.load("paper")
    changed = replace(scenario, gains=replace(scenario.gains, k_n_s_m=150.0))
    with pytest.warns(RuntimeWarning, match=r"may not reproduce this run.*\(gains differ"):
        write_run_files(changed, make_robot(changed), tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # an unchanged one does not warn
        write_run_files(replace(scenario, seed=7), make_robot(scenario), tmp_path / "same")


# --- which run writes where -------------------------------------------------------------------------
def test_another_controller_writes_its_own_default_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert _simulate() == 0
    assert _simulate("--controller", "pd") == 0
    assert _simulate("--controller", "rbf") == 0  # the scenario's own controller: its own folder again
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["paper", "paper-pd"]
    assert _meta(tmp_path / "results" / "paper")["controller"] == "rbf"
    assert _meta(tmp_path / "results" / "paper-pd")["controller"] == "pd"


def test_the_same_run_again_replaces_its_own_files_and_leaves_no_mix_nor_a_users_file_deleted(
        tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--duration", DURATION_S, "--no-viewer", "--quiet", "--out", str(out)]) == 0
    assert len(list((out / "figures").glob("*.png"))) == 5
    (out / "notes.txt").write_text("mine")
    assert _simulate("--out", str(out)) == 0  # no figures this time
    assert not (out / "figures").exists(), "the first run's figures were left beside the second run's log"
    assert (out / "notes.txt").read_text() == "mine"
    manifest = json.loads((out / "run.json").read_text())
    assert manifest["complete"] and set(manifest["files"]) == {"log.npz", "metrics.json", "model.npz",
                                                               "robot.urdf", "scenario.toml"}


def test_a_folder_holding_another_runs_outputs_is_refused_and_left_as_it_was(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert _simulate("--out", str(out)) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert _simulate("--controller", "pd", "--out", str(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another run (scenario 'paper', controller 'rbf')" in err[0] and "--force" in err[0]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_force_replaces_the_other_runs_files_and_only_those(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _simulate("--out", str(out)) == 0
    (out / "notes.txt").write_text("mine")
    assert _simulate("--controller", "pd", "--out", str(out), "--force") == 0
    assert _meta(out)["controller"] == "pd" and (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "run.json").read_text())["controller"] == "pd"


def test_a_users_file_where_a_run_would_write_is_refused_even_with_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "scenario.toml").write_text("# my own notes, not a run's\n")
    for extra in ([], ["--force"]):
        assert _simulate("--out", str(out), *extra) == 2
        assert "scenario.toml, which no run of rbfcontrol wrote" in capsys.readouterr().err
    assert (out / "scenario.toml").read_text() == "# my own notes, not a run's\n"
    assert sorted(p.name for p in out.iterdir()) == ["scenario.toml"]


def test_a_folder_written_before_manifests_is_known_by_its_logs_meta(tmp_path: Path) -> None:
    out = tmp_path / "old"
    assert _simulate("--out", str(out)) == 0
    (out / "run.json").unlink()
    assert _simulate("--controller", "pd", "--out", str(out)) == 2  # another run's: refused
    assert _simulate("--out", str(out)) == 0  # the same run: replaced
    assert (out / "run.json").is_file()


def test_a_run_again_from_its_own_folder_into_that_folder_replaces_itself(
        tmp_path: Path, user_scenario: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(user_scenario.parent)
    out = tmp_path / "run"
    assert _simulate("--scenario", user_scenario.name, "--out", str(out)) == 0
    first = _log(out)
    assert _simulate("--scenario", str(out / "scenario.toml"), "--out", str(out)) == 0
    again = _log(out)
    assert all(first[k].tobytes() == again[k].tobytes() for k in first if k != "meta")
    assert (out / "robot_dh.toml").read_bytes() == (user_scenario.parent / "mine.toml").read_bytes()


def test_an_example_robot_data_run_records_its_mesh_folders_and_views_from_anywhere(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from rbfcontrol.viewer.scene import ViewedRun

    out = tmp_path / "ur5"
    assert _simulate("--scenario", "ur5-wall", "--out", str(out)) == 0
    tables = tomllib.loads((out / "scenario.toml").read_text())
    assert tables["robot"]["example_robot_data"] == "ur5" and "urdf" not in tables["robot"]
    dirs = _meta(out)["run_files"]["package_dirs"]
    assert dirs and all(Path(d).is_dir() for d in dirs)
    assert "package://" in (out / "robot.urdf").read_text()
    monkeypatch.chdir(tmp_path)
    run = ViewedRun.load(out)
    assert len(run.robot.geometry("visual").geometryObjects) > 0  # its meshes resolve


def test_a_warm_start_from_a_model_file_is_copied_into_the_run_folder_and_reproduces(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    first = tmp_path / "first"
    assert _simulate("--out", str(first)) == 0  # an rbf run: its model.npz
    user = tmp_path / "user"
    user.mkdir()
    shutil.copyfile(first / "model.npz", user / "learned.npz")
    (user / "warm.toml").write_text('extends = "paper"\n\n[controller.rbf]\ninitial = "file"\n'
                                    'weights = "learned.npz"\n')
    warm = tmp_path / "warm"
    assert _simulate("--scenario", str(user / "warm.toml"), "--out", str(warm)) == 0
    tables = tomllib.loads((warm / "scenario.toml").read_text())
    assert tables["controller"]["rbf"]["weights"] == "initial_model.npz"
    assert (warm / "initial_model.npz").read_bytes() == (user / "learned.npz").read_bytes()
    shutil.rmtree(user)
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--scenario", str(warm / "scenario.toml"), "--out", "again", *SHORT]) == 0
    a, b = _log(warm), _log(tmp_path / "again")
    assert all(a[k].tobytes() == b[k].tobytes() for k in a if k != "meta")


def test_a_users_plant_urdf_where_a_run_would_write_its_own_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "plant.urdf").write_text("<robot name='mine'/>\n", encoding="utf-8")
    assert _simulate("--scenario", "paper-mismatch", "--out", str(out), "--force") == 2
    assert (out / "plant.urdf").read_text(encoding="utf-8") == "<robot name='mine'/>\n"
