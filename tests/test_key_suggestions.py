"""An unknown key's suggestion shows the suggested key's unit and names only keys of the unit its own name gives
(issue 34: ``joint_noise_std`` in [sensor] was offered the force sensor's ``noise_std``, in newtons)."""

from __future__ import annotations

from pathlib import Path

import pytest

from rbfcontrol.errors import ScenarioError, name_unit, suggest_key
from rbfcontrol.scenario.overrides import check_key
from rbfcontrol.scenario.scenario import Scenario


@pytest.mark.parametrize(("name", "unit"), [("joint_noise_std", "rad"), ("offset_deg", "deg"), ("radius_m", "m"),
                                            ("force_noise", "N"), ("period_s", "s"), ("noise_std", None)])
def test_a_key_name_gives_its_unit_by_suffix_or_word(name: str, unit: str | None) -> None:
    assert name_unit(name) == unit


def _load(tmp_path: Path, table: str) -> str:
    path = tmp_path / "variant.toml"
    path.write_text(f'extends = "paper"\n\n{table}\n')
    with pytest.raises(ScenarioError) as info:
        Scenario.load(path)
    return str(info.value)


def test_a_joint_noise_in_the_force_sensor_table_is_not_offered_the_force_noise(tmp_path: Path) -> None:
    message = _load(tmp_path, "[sensor]\njoint_noise_std = 0.001")
    assert "sensor.joint_noise_std: unknown key; allowed: noise_std" in message and "did you mean" not in message


def test_a_misspelt_key_is_offered_with_its_unit(tmp_path: Path) -> None:
    assert "(did you mean 'noise_std' [N]?)" in _load(tmp_path, "[sensor]\nnoise_stdd = 0.5")


def test_a_dotted_key_is_offered_the_key_of_its_unit_in_another_table() -> None:
    with pytest.raises(ScenarioError, match=r"did you mean 'encoder.noise_std' \[rad\]\?"):
        check_key("sensor.joint_noise_std", source="--set")


def test_without_units_the_suggestion_is_the_nearest_name() -> None:
    assert suggest_key("joint_noise_std", ["noise_std"]) == " (did you mean 'noise_std'?)"
    assert suggest_key("joint_noise_std", ["noise_std"], {"noise_std": "N"}) == ""


@pytest.mark.parametrize(("table", "name", "suggested"), [
    ("robot", "ik_seed_rad", "'ik_seed_deg' [deg]"),  # one quantity, its two units
    ("environment", "stiffness_n_m", "'stiffness' [N/m]"),  # a compound unit suffix, not metres
    ("environment", "damping_n_s_m", "'damping' [N s/m]")])
def test_a_key_named_in_another_unit_of_its_quantity_gets_the_key_and_its_unit(
        table: str, name: str, suggested: str, tmp_path: Path) -> None:
    assert f"(did you mean {suggested}?)" in _load(tmp_path, f"[{table}]\n{name} = 1.0")
