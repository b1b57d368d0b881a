"""Dotted-key overrides of a scenario (``rbfcontrol.scenario.overrides``): a key changes that key only, the
result is validated as a scenario file (a wrong value is refused naming the key), unknown keys name the
nearest one, and relative file paths stay relative to the scenario's own file."""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import pytest
from scenario_text import edited, scenario_text

import rbfcontrol.model.presets as presets
from rbfcontrol.errors import ScenarioError
from rbfcontrol.scenario.overrides import apply_overrides, check_key, key_unit, scenario_keys
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.schema import SCHEMA

#: Scenario fields that name where it came from rather than what it describes
PROVENANCE = ("name", "source", "raw")


def _differences(a: Scenario, b: Scenario) -> list[str]:
    out = []
    for f in dataclasses.fields(Scenario):
        if f.name in PROVENANCE:
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if repr(x) != repr(y):  # reprs compare the NumPy arrays of the rbf options by value
            out.append(f.name)
    return out


def test_every_key_of_the_schema_is_a_dotted_scenario_key() -> None:
    keys = scenario_keys()
    expected = [f"{table}.{key}" for table, entries in SCHEMA.items() for key in entries
                if f"{table}.{key}" not in SCHEMA]
    assert keys == expected
    assert "controller.gamma" in keys and "controller.rbf.nodes" in keys and "controller.rbf" not in keys


def test_an_override_changes_that_key_only() -> None:
    paper = Scenario.load("paper")
    new = apply_overrides(paper, {"controller.gamma": 4.0})
    assert new.adaptation == dataclasses.replace(paper.adaptation, gamma=4.0)
    assert _differences(new, paper) == ["adaptation"]
    assert new.raw["controller"]["gamma"] == 4.0 and paper.raw["controller"]["gamma"] == 0.4  # base untouched
    assert new.source == paper.source and new.name == paper.name


def test_a_key_of_the_networks_table_overrides_that_key_only() -> None:
    tuned = Scenario.load("paper-tuned")
    new = apply_overrides(tuned, {"controller.rbf.nodes": 12, "impedance.stiffness": 1200.0})
    assert new.rbf.nodes == 12 and new.rbf.centres == tuned.rbf.centres == "path"
    assert new.impedance.stiffness_n_m == 1200.0
    assert sorted(_differences(new, tuned)) == ["impedance", "rbf"]


def test_overriding_the_duration_gives_the_scenario_of_the_duration_flag() -> None:
    paper = Scenario.load("paper")
    by_key = apply_overrides(paper, {"simulation.duration": 0.5, "controller.kind": "pd"})
    by_flag = paper.with_overrides(duration_s=0.5, controller="pd")
    assert _differences(by_key, by_flag) == []


def test_an_override_of_the_wrong_type_is_refused_naming_the_key_and_the_overrides() -> None:
    with pytest.raises(ScenarioError, match=r"sweep\.toml: grid: controller\.gamma: must be a number, got 'big'"):
        apply_overrides(Scenario.load("paper"), {"controller.gamma": "big"}, source="sweep.toml: grid")


def test_an_override_out_of_range_is_refused_as_the_file_would_refuse_it() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.k: must be > 0"):
        apply_overrides(Scenario.load("paper"), {"controller.k": -5.0})


def test_an_unknown_dotted_key_names_the_nearest_valid_one() -> None:
    with pytest.raises(ScenarioError, match=r"controller\.gama: unknown scenario key \(did you mean 'controller\.gam"):
        apply_overrides(Scenario.load("paper"), {"controller.gama": 4.0})
    with pytest.raises(ScenarioError, match=r"did you mean 'controller\.rbf\.nodes'"):
        check_key("controller.rbf.node", source="x")


def test_a_relative_dh_file_stays_relative_to_the_scenario_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                                                ) -> None:
    folder = tmp_path / "scenarios"
    folder.mkdir()
    shutil.copy(Path(presets.__file__).with_name("presets") / "paper-3r.toml", folder / "arm.toml")
    text = edited(scenario_text("paper"), 'preset = "paper-3r"', 'dh = "arm.toml"')
    (folder / "mine.toml").write_text(text)
    scenario = Scenario.load(folder / "mine.toml")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the override must not resolve arm.toml against the working folder
    new = apply_overrides(scenario, {"controller.k": 300.0})
    assert Path(new.robot["dh"]) == (folder / "arm.toml").resolve()
    assert new.raw["robot"]["dh"] == "arm.toml" and os.getcwd() == str(elsewhere)


def test_units_of_dotted_keys_come_from_the_schema() -> None:
    assert key_unit("controller.gamma") == "kg s²/m²"
    assert key_unit("controller.k") == "N s/m"
    assert key_unit("simulation.duration") == "s"
    assert key_unit("controller.kind") == ""
