"""A controller of one's own named in the scenario (issue 31, item 2): the example runs through the command, a
run folder that runs it again, a sweep's worker processes and a module on sys.path; each bad class is refused
before the run with one line naming controller.class."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scenario_text import simulate_refusal

from rbfcontrol.app.cli import main
from rbfcontrol.errors import ScenarioError
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "user_controller"
SHORT = ["--duration", "0.3", "--no-figures", "--no-viewer", "--quiet"]


def _user(tmp_path: Path) -> Path:
    """The example's scenario and module, copied into a folder of the user's own."""
    folder = tmp_path / "mine"
    folder.mkdir()
    for name in ("user_controller.toml", "gravity_pd.py"):
        shutil.copyfile(EXAMPLES / name, folder / name)
    return folder / "user_controller.toml"


def _log(folder: Path) -> dict[str, np.ndarray]:
    with np.load(folder / "log.npz", allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def test_the_example_runs_and_its_run_folder_runs_it_again_elsewhere(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    scenario = _user(tmp_path)
    first = tmp_path / "first"
    assert main(["simulate", "--scenario", str(scenario), "--out", str(first), *SHORT]) == 0
    metrics = json.loads((first / "metrics.json").read_text(encoding="utf-8"))
    run = json.loads((first / "run.json").read_text(encoding="utf-8"))
    assert metrics["controller"] == "gravity-pd" and run["controller"] == "python"
    assert run["engine"]["path"] == "reference" and run["engine"]["key"] == "controller.class"
    assert (first / "gravity_pd.py").read_bytes() == (scenario.parent / "gravity_pd.py").read_bytes()
    shutil.rmtree(scenario.parent)  # the user's folder gone: the run folder stands on its own
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert main(["simulate", "--scenario", str(first / "scenario.toml"), "--out", "again", "--no-figures",
                 "--no-viewer", "--quiet"]) == 0
    a, b = _log(first), _log(elsewhere / "again")
    for key in ("x", "tau", "F_e"):
        assert a[key].tobytes() == b[key].tobytes(), key


def test_the_controller_does_what_its_class_says() -> None:
    """GravityPD is eq. (21) with G_x alone: between pd (no model terms) and exact (all of them) on paper-tuned."""
    sc = Scenario.load(EXAMPLES / "user_controller.toml").with_overrides(duration_s=2.0)
    errors = {kind: simulate(sc, kind).metrics["rms_impedance_error_m"] for kind in ("pd", "exact")}
    mine = simulate(sc)
    assert mine.controller == "gravity-pd"
    assert errors["exact"] < mine.metrics["rms_impedance_error_m"] < 0.5 * errors["pd"], (mine.metrics, errors)


def test_a_sweeps_worker_processes_import_it_the_same_way(tmp_path: Path) -> None:
    scenario = _user(tmp_path)
    spec = scenario.parent / "gains.toml"
    spec.write_text('scenario = "user_controller.toml"\nduration = 0.2\n\n[grid]\n"controller.k" = [150.0, 250.0]\n',
                    encoding="utf-8")
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "sweep", str(spec), "--out", str(out),
                           "--workers", "2", "--no-figures", "--quiet"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    with (out / "results.csv").open(encoding="utf-8", newline="") as table:
        rows = list(csv.DictReader(table))
    assert len(rows) == 2 and all(r["status"] == "ok" and r["engine_key"] == "controller.class" for r in rows), rows


def test_a_module_on_sys_path_is_found_and_named_by_its_class(tmp_path: Path) -> None:
    """tests/user_controllers.py is on sys.path, not beside the scenario; a class without a name of its own is
    named by the class."""
    path = tmp_path / "on_path.toml"
    path.write_text('extends = "paper"\n\n[controller]\nkind = "python"\nclass = "user_controllers:GravityOnly"\n',
                    encoding="utf-8")
    run = simulate(Scenario.load(path).with_overrides(duration_s=0.1))
    assert run.controller == "GravityOnly" and run.meta["engine"]["key"] == "controller.class"


@pytest.mark.parametrize(("text", "module", "message"), [
    ('class = "no_colon"', None, "must be 'module:Class'"),
    ("", None, "needs the class"),
    ('class = "not_there_at_all:X"', None, "does not import: ModuleNotFoundError"),
    ('class = "broken:X"', "def oops(:\n", "does not import: SyntaxError"),
    ('class = "raises:X"', "raise RuntimeError('no licence server')\n", "RuntimeError: no licence server"),
    ('class = "user_controllers:Missing"', None, "has no 'Missing'"),
    ('class = "user_controllers:NotAController"', None, "not a task-space force law"),
    ('class = "user_controllers:refuses"', None, "ValueError: this controller is for 7-joint arms"),
])
def test_a_bad_class_is_refused_before_the_run_naming_the_key(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                              text: str, module: str | None, message: str) -> None:
    if module is not None:
        (tmp_path / f"{text.split(chr(34))[1].split(':')[0]}.py").write_text(module, encoding="utf-8")
    path = tmp_path / "bad.toml"
    path.write_text(f'extends = "paper"\n\n[controller]\nkind = "python"\n{text}\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match=message) as err:
        simulate(Scenario.load(path).with_overrides(duration_s=0.01))
    assert err.value.key == "controller.class"
    status, lines = simulate_refusal(path, tmp_path / "out", capsys)
    assert status == 2 and len(lines) == 1 and "controller.class" in lines[0] and message.split(":")[0] in lines[0]


def test_the_command_lines_override_needs_the_class_too(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="needs the scenario's class") as err:
        simulate(Scenario.load("paper").with_overrides(controller="python", duration_s=0.01))
    assert err.value.key == "controller.class"
    sc = apply_overrides(Scenario.load("paper"), {"controller.class": "user_controllers:GravityOnly"})
    assert simulate(sc.with_overrides(controller="python", duration_s=0.05)).controller == "GravityOnly"


def test_the_pages_command_runs_from_the_repository(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import re

    root = Path(__file__).resolve().parents[1]
    (command,) = re.findall(r"```console\n(.*?)```", (root / "docs" / "user-controller.md").read_text(encoding="utf-8"),
                            re.S)
    monkeypatch.chdir(root)
    assert main([*command.split()[1:], "--out", str(tmp_path / "run"), *SHORT]) == 0


def test_a_users_own_file_of_the_modules_name_in_the_run_folder_is_kept(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    scenario = _user(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    (out / "gravity_pd.py").write_text("# the user's own notes\n", encoding="utf-8")
    assert main(["simulate", "--scenario", str(scenario), "--out", str(out), *SHORT]) == 0
    assert "left as it is" in capsys.readouterr().err
    assert (out / "gravity_pd.py").read_text(encoding="utf-8") == "# the user's own notes\n"
