"""The cache of generated URDFs (model/urdf_cache.py): the cached text is the generator's, a changed table
is a new key, and a cache that cannot be written or holds garbage never changes a result."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from rbfcontrol.model import urdf_cache
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.urdf import dh_to_urdf


@pytest.fixture
def table() -> DHTable:
    return DHTable.from_preset("paper-3r")


def test_the_cached_urdf_is_the_generated_one_and_is_reused(table: DHTable, tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RBFCONTROL_CACHE_DIR", str(tmp_path))
    assert urdf_cache.cached_dh_urdf(table) == dh_to_urdf(table)
    (cached,) = tmp_path.glob("paper_3r-*.urdf")
    cached.write_text(cached.read_text() + "<!-- read from the cache -->")
    assert urdf_cache.cached_dh_urdf(table).endswith("<!-- read from the cache -->")


def test_a_table_that_differs_in_one_bit_has_another_key(table: DHTable) -> None:
    link = table.links[1]
    nudged = dataclasses.replace(table, links=(table.links[0],
                                               dataclasses.replace(link, mass_kg=link.mass_kg * (1 + 2**-52)),
                                               table.links[2]))
    assert urdf_cache.table_key(nudged) != urdf_cache.table_key(table)
    assert urdf_cache.table_key(dataclasses.replace(table)) == urdf_cache.table_key(table)


def test_an_unwritable_cache_falls_back_to_generating(table: DHTable, tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("RBFCONTROL_CACHE_DIR", str(blocker / "cache"))
    assert urdf_cache.cached_dh_urdf(table) == dh_to_urdf(table)
