"""Values in a plausible wrong unit are accepted with a warning naming the key, the value and the likely
unit (issue 15, item 7; the rules in :mod:`rbfcontrol.units`); right values are accepted without one."""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.errors import PhysicallyImplausibleInertia, UnitWarning
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.presets import preset_names, preset_path
from rbfcontrol.scenario.extends import scenario_names
from rbfcontrol.scenario.scenario import Scenario


def _arm(tmp_path: Path, old: str, new: str) -> Path:
    """The paper-3r preset with its first ``old`` line replaced by ``new``."""
    text = preset_path("paper-3r").read_text()
    assert old in text
    path = tmp_path / "arm.toml"
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(("old", "new", "key", "hint"), [
    ("alpha_deg = 90.0", "alpha = 90.0", r"link\[1\]\.alpha", r"90 rad is more than 2π \(360°\).*degrees\?"),
    ("alpha_deg = 90.0", "alpha_deg = 1.5708", r"link\[1\]\.alpha_deg", r"1\.5708° is 2π/4.*radians\?"),
    ("d = 0.5", "d = 500.0", r"link\[1\]\.d", r"500 m is longer than 10 m: millimetres\? \(500 mm = 0\.5 m\)"),
    ("mass = 0.5", "mass = 0.5\nqlim_deg = [-2.8, 2.8]", r"link\[1\]\.qlim_deg",
     r"\[-2\.8, 2\.8\]° spans only 5\.6°: radians\?"),
])
def test_a_dh_value_in_a_plausible_wrong_unit_warns_naming_key_value_and_unit(
        tmp_path: Path, old: str, new: str, key: str, hint: str) -> None:
    path = _arm(tmp_path, old, new)
    with pytest.warns(UnitWarning) as record:
        DHTable.from_toml(path)
    messages = [str(w.message) for w in record]
    assert any(re.search(f"{re.escape(str(path))}: {key}: {hint}", m) for m in messages), messages


@pytest.mark.parametrize(("tables", "key", "hint"), [
    ({"controller": {"rbf": {"q_box": [-90, 90]}}}, "controller.rbf.q_box", r"\[-90, 90\] rad.*degrees\?"),
    ({"trajectory": {"omega": 180.0}}, "trajectory.omega",
     r"180 rad/s moves the reference at up to 54 m/s.*degrees per second\? \(180°/s = 3\.142 rad/s\)"),
    ({"robot": {"preset": "paper-3r", "ik_seed_deg": [0.8, 0.5, -1.6]}}, "robot.ik_seed_deg",
     r"\[0\.8, 0\.5, -1\.6\]° are all within ±2π: radians\?"),
    ({"environment": {"position": 1000.0}}, "environment.position",
     r"1000 m is longer than 10 m: millimetres\? \(1000 mm = 1 m\)"),
])
def test_a_scenario_value_in_a_plausible_wrong_unit_warns_naming_key_value_and_unit(
        tables: dict, key: str, hint: str) -> None:
    with pytest.warns(UnitWarning, match=f"{re.escape(key)}: {hint}"):
        Scenario.from_dict({"extends": "paper", **tables}, source="mine.toml")


def test_built_in_arms_and_scenarios_load_without_a_unit_warning() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnitWarning)
        warnings.simplefilter("ignore", PhysicallyImplausibleInertia)  # the PUMA 560's, as published
        for name in preset_names():
            DHTable.from_preset(name)
        for name in scenario_names():
            Scenario.load(name)


def test_a_unit_warning_is_one_line_on_the_command_line_and_the_command_goes_on(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    arm = _arm(tmp_path, "d = 0.5", "d = 500.0")
    shutil.copyfile(arm, tmp_path / "big.toml")
    assert main(["urdf", str(tmp_path / "big.toml"), "-o", str(tmp_path / "big.urdf")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("rbfcontrol: warning: ") and "millimetres?" in err[0]


def test_a_run_of_a_scenario_with_a_unit_warning_says_it_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "slow.toml").write_text('extends = "paper"\n\n[trajectory]\nomega = 40.0\n')
    monkeypatch.chdir(tmp_path)
    main(["simulate", "--scenario", "slow.toml", "--duration", "0.01", "--no-viewer", "--no-figures"])
    warned = [line for line in capsys.readouterr().err.splitlines() if "trajectory.omega" in line]
    assert len(warned) == 1 and warned[0].startswith("rbfcontrol: warning: slow.toml: "), warned
