"""Scenario inheritance: ``extends = "NAME"`` (a built-in) or ``"file.toml"`` (relative to the extending
file) takes the base's tables and updates them key by key; cycles and unknown bases are refused.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.errors import ScenarioError, UnknownNameError
from rbfcontrol.scenario.scenario import Scenario

EXIT_USAGE = 2
QUIET = ("--no-figures", "--no-viewer", "--quiet")
#: Scenario fields that name where it came from rather than what it describes
PROVENANCE = ("name", "source", "raw")


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _equal(a: Any, b: Any) -> bool:
    """Equality through dataclasses, mappings and sequences that compares NumPy arrays by value."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and np.array_equal(a, b)
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(_equal(getattr(a, f.name), getattr(b, f.name))
                                          for f in dataclasses.fields(a))
    if isinstance(a, Mapping):
        return isinstance(b, Mapping) and a.keys() == b.keys() and all(_equal(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return isinstance(b, list | tuple) and len(a) == len(b) and all(map(_equal, a, b))
    return bool(a == b)


def _differences(a: Scenario, b: Scenario) -> list[str]:
    """The fields of two scenarios that differ, provenance aside."""
    return [f.name for f in dataclasses.fields(Scenario)
            if f.name not in PROVENANCE and not _equal(getattr(a, f.name), getattr(b, f.name))]


def test_extending_paper_and_overriding_one_key_changes_that_key_only(tmp_path: Path) -> None:
    child = Scenario.load(_write(tmp_path / "stiffer.toml",
                                 'extends = "paper"\n\n[impedance]\nstiffness = 1200.0  # [N/m]\n'))
    paper = Scenario.load("paper")
    assert _equal(child.impedance, dataclasses.replace(paper.impedance, stiffness_n_m=1200.0))
    assert _differences(child, paper) == ["impedance"]
    expected_raw = {**paper.raw, "impedance": {**paper.raw["impedance"], "stiffness": 1200.0}}
    assert _equal(child.raw, expected_raw)
    assert child.name == "stiffer"


def test_extending_merges_nested_tables_key_by_key(tmp_path: Path) -> None:
    child = Scenario.load(_write(tmp_path / "nodes.toml",
                                 'extends = "paper-tuned"\n\n[controller.rbf]\nnodes = 12\n'))
    tuned = Scenario.load("paper-tuned")
    assert _equal(child.rbf, dataclasses.replace(tuned.rbf, nodes=12))  # centres, widths ... kept
    assert _differences(child, tuned) == ["rbf"]


def test_built_in_chain_fault_noise_inherits_through_paper_robust_from_paper_tuned() -> None:
    noise, robust, tuned = (Scenario.load(n) for n in ("fault-noise", "paper-robust", "paper-tuned"))
    assert noise.sensor.noise_std_n == 5.0 and noise.seed == 1
    assert (noise.adaptation, noise.gains) == (robust.adaptation, robust.gains)
    assert _equal(noise.rbf, robust.rbf) and _equal(robust.rbf, tuned.rbf)
    assert sorted(_differences(noise, robust)) == ["seed", "sensor"]


def test_a_base_file_is_found_relative_to_the_extending_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                            ) -> None:
    _write(tmp_path / "bases" / "base.toml", 'extends = "paper"\n\n[simulation]\nduration = 4.0\n')
    child = _write(tmp_path / "bases" / "deeper" / "child.toml",
                   'extends = "../base.toml"\n\n[simulation]\ndt = 0.002\n')
    monkeypatch.chdir(tmp_path)  # not the folder of either file
    scenario = Scenario.load(child)
    assert (scenario.duration_s, scenario.dt_s) == (4.0, 0.002)
    assert _differences(scenario, Scenario.load("paper")) == ["duration_s", "dt_s"]


def test_a_cycle_of_two_files_is_refused(tmp_path: Path) -> None:
    a = _write(tmp_path / "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path / "b.toml", 'extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match=r"extends itself through 'a\.toml'") as info:
        Scenario.load(a)
    assert info.value.key == "extends"


def test_a_file_extending_itself_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "self.toml", 'extends = "self.toml"\n')
    with pytest.raises(ScenarioError, match="extends itself") as info:
        Scenario.load(path)
    assert info.value.key == "extends"


def test_an_unknown_base_name_is_refused_suggesting_the_nearest(tmp_path: Path) -> None:
    path = _write(tmp_path / "typo.toml", 'extends = "papr"\n')
    with pytest.raises(UnknownNameError, match=r"unknown scenario 'papr' \(did you mean 'paper'") as info:
        Scenario.load(path)
    assert str(path) in str(info.value)  # says which file extends it


def test_a_base_file_that_does_not_exist_is_refused_naming_it(tmp_path: Path) -> None:
    path = _write(tmp_path / "orphan.toml", 'extends = "missing.toml"\n')
    with pytest.raises(ScenarioError, match=r"missing\.toml"):
        Scenario.load(path)


def test_an_extends_that_is_not_a_string_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "number.toml", "extends = 3\n")
    with pytest.raises(ScenarioError, match="must be a scenario name or file, got 3") as info:
        Scenario.load(path)
    assert info.value.key == "extends"


def test_a_cycle_is_refused_on_the_command_line_in_one_line(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:
    a = _write(tmp_path / "a.toml", 'extends = "b.toml"\n')
    _write(tmp_path / "b.toml", 'extends = "a.toml"\n')
    out = tmp_path / "out"
    status = main(["simulate", "--scenario", str(a), "--out", str(out), *QUIET])
    stdout, stderr = capsys.readouterr()
    assert status == EXIT_USAGE and stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith("rbfcontrol: error: ") and "extends itself" in lines[0]
    assert not out.exists()


# --- Scenario.from_dict resolves extends too (issue 15, item 6) -------------------------------------
def test_from_dict_resolves_a_built_in_extends() -> None:
    scenario = Scenario.from_dict({"extends": "paper", "environment": {"stiffness": 2000.0}})
    paper = Scenario.load("paper")
    assert scenario.wall is not None and scenario.wall.stiffness_n_m == 2000.0
    assert _differences(scenario, paper) == ["wall"]


def test_from_dict_resolves_a_relative_extends_against_base_dir_and_a_built_in_name_from_any_folder(
        tmp_path: Path) -> None:
    _write(tmp_path / "bases" / "base.toml", 'extends = "paper"\n\n[simulation]\nduration = 4.0\n')
    scenario = Scenario.from_dict({"extends": "base.toml", "simulation": {"dt": 0.0005}}, base_dir=tmp_path / "bases")
    assert (scenario.duration_s, scenario.dt_s) == (4.0, 0.0005)
    elsewhere = Scenario.from_dict({"extends": "paper-tuned"}, base_dir=tmp_path / "nowhere")
    assert _differences(elsewhere, Scenario.load("paper-tuned")) == []


def test_from_dict_with_a_missing_base_file_names_it() -> None:
    with pytest.raises(ScenarioError, match=r"missing\.toml: file not found"):
        Scenario.from_dict({"extends": "missing.toml"}, base_dir=Path("/nonexistent"))


def test_from_dict_does_not_change_the_dictionary_it_is_given() -> None:
    data = {"extends": "paper", "impedance": {"mass": 2.0}}
    Scenario.from_dict(data)
    assert data == {"extends": "paper", "impedance": {"mass": 2.0}}


def test_a_scenario_name_key_names_the_run_and_a_bad_one_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "file.toml", 'extends = "paper"\nname = "my-run"\n')
    assert Scenario.load(path).name == "my-run"
    with pytest.raises(ScenarioError, match=r"name: must be a name of letters") as info:
        Scenario.load(_write(tmp_path / "bad.toml", 'extends = "paper"\nname = "../up"\n'))
    assert info.value.key == "name"
