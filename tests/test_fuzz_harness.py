"""The fuzz harness itself: a crash in the worker fails the case (with the input saved) and the next case
runs in a new worker; the property fails on a foreign exception, a numerical warning, a traceback or a
second line on the command line; the TOML writer of the structured mutations writes what tomllib reads; the npz
mutants are the same bytes whenever they are drawn.
"""

from __future__ import annotations

import io
import math
import time
import tomllib
import zipfile
from collections.abc import Callable
from pathlib import Path

import fuzz_harness
import fuzzing
import numpy as np
import pytest
from fuzz_harness import READERS, Stats, Worker, check_mutant, problems
from fuzzing import dump_toml

PACKAGE = Path(fuzz_harness.PACKAGE)


def test_a_segfault_in_the_worker_is_a_crash_and_the_next_case_runs_in_a_new_worker(fuzz_worker: Worker) -> None:
    outcome = fuzz_worker.run("_crash", b"", False)
    assert outcome["status"] == "crash" and "SIGSEGV" in outcome["message"], outcome
    starts = fuzz_worker.starts
    preset = (PACKAGE / "model" / "presets" / "paper-3r.toml").read_bytes()
    assert fuzz_worker.run("dh", preset, False)["status"] == "ok"
    assert fuzz_worker.starts == starts + 1


def test_a_crashing_mutant_fails_its_check_with_the_input_saved(fuzz_worker: Worker, tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(fuzz_harness, "FOUND", tmp_path)
    stats = Stats("_crash")
    with pytest.raises(AssertionError, match=r"_crash mutant saved in .*_crash-failing\.bin"):
        check_mutant(fuzz_worker, "_crash", b"\x01", stats)
    assert (tmp_path / "_crash-failing.bin").read_bytes() == b"\x01"
    assert "SIGSEGV" in (tmp_path / "_crash-failing.bin.txt").read_text()


def _cli(stderr: str, status: int = 2) -> dict[str, object]:
    return {"argv": ["urdf", "x.toml"], "status": status, "stdout": "", "stderr": stderr}


OWN = {"status": "own", "message": "x.toml: link[1].a: must be a number", "past_format": True}


@pytest.mark.parametrize(("outcome", "broken"), [
    ({"status": "foreign", "type": "OverflowError", "message": "int too large"}, True),
    ({"status": "ok", "warnings": [("RuntimeWarning", "overflow encountered in multiply")]}, True),
    ({"status": "ok", "warnings": [("PhysicallyImplausibleInertia", "breaks the triangle inequality")]}, False),
    ({**OWN, "cli": _cli("rbfcontrol: error: x.toml: link[1].a: must be a number\n")}, False),
    ({**OWN, "cli": _cli("rbfcontrol: warning: kept as given\nrbfcontrol: error: x.toml: link[1].a: must be a "
                         "number\n")}, False),
    ({**OWN, "cli": _cli("rbfcontrol: error: x.toml: link[1].a: must be a number\nsecond line\n")}, True),
    ({**OWN, "cli": _cli("Traceback (most recent call last):\n", status=1)}, True),
    ({**OWN, "cli": _cli("rbfcontrol: error: another message\n")}, True),
    ({"status": "ok", "cli": _cli("", status=0)}, False),
], ids=["foreign exception", "numerical warning", "inertia warning", "one error line", "warning then error",
        "two lines", "traceback", "other message", "accepted"])
def test_the_property_holds_or_breaks_as_it_should(outcome: dict[str, object], broken: bool) -> None:
    assert bool(problems(READERS["dh"], outcome)) == broken


@pytest.mark.parametrize("path", sorted((PACKAGE / "model" / "presets").glob("*.toml"))
                         + sorted((PACKAGE / "scenario" / "scenarios").glob("*.toml")), ids=lambda p: p.name)
def test_the_toml_writer_writes_what_tomllib_reads_back(path: Path) -> None:
    data = tomllib.loads(path.read_text(encoding="utf-8"))
    assert tomllib.loads(dump_toml(data)) == data


def test_the_toml_writer_keeps_the_awkward_values() -> None:
    data = {"a": [math.inf, -math.inf, 1e300, 10**400], "s": "a\0b\x7f\"\\é", "t": {"u": [{"v": 1}, {"v": {}}]},
            "": {"x y": []}}
    back = tomllib.loads(dump_toml(data))
    assert back == data and math.isnan(tomllib.loads(dump_toml({"n": math.nan}))["n"])


def test_the_npz_mutants_are_the_same_bytes_whatever_the_clock_says(monkeypatch: pytest.MonkeyPatch) -> None:
    """Hypothesis replays a case's draws and wants the same mutant from them: the zip members the npz mutations
    write carry fuzzing.ZIP_TIME, not the clock's time as ``ZipFile.writestr`` stamps a member named by a string
    (which this test tells apart)."""
    seed = fuzzing._npz_bytes({"t": np.arange(4.0), "meta": np.array('{"scenario": "paper"}')}, False)
    answers = ([0, "extra member", False], [0, "junk member", True, b"junk"], [0, "header lie", 10**6])
    drawn, stamped = [], []
    for clock_s in (1.0e9, 1.5e9):  # [s] since the epoch: 2001 and 2017
        monkeypatch.setattr(time, "time", lambda clock_s=clock_s: clock_s)
        drawn.append([fuzzing.npz_mutation(_scripted(these), seed) for these in answers])
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as archive:
            archive.writestr("notes.txt", b"not an array")
        stamped.append(buf.getvalue())
    assert stamped[0] != stamped[1]
    assert drawn[0] == drawn[1]
    for mutant, members in zip(drawn[0], (["t.npy", "meta.npy", "notes.txt"], ["t.npy", "meta.npy", "junk.npy"],
                                          ["t.npy"]), strict=True):
        with zipfile.ZipFile(io.BytesIO(mutant)) as archive:
            assert [m.filename for m in archive.infolist()] == members
            assert {m.date_time for m in archive.infolist()} == {fuzzing.ZIP_TIME}


def _scripted(answers: list[object]) -> Callable[[object], object]:
    """A ``draw`` that gives ``answers`` in turn, whatever it is asked to draw."""
    given = iter(answers)
    return lambda _strategy: next(given)
