"""The one way in for files (:mod:`rbfcontrol.files`): what every reader checks before it parses.

Each refusal is the caller's own error class naming the file: a missing file, a folder, a file above its
format's bound, text that is not UTF-8 (with the offset of the first bad byte) or holds a NUL, TOML that
Python cannot hold (a 5000-digit integer, arrays nested 5000 deep), an npz with pickles, with a member that
is not an array, that is a bare .npy or a pickle, or whose array header promises more than it holds.
"""

from __future__ import annotations

import io
import json
import pickle
import tomllib
import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.lib import format as npy_format

from rbfcontrol import files
from rbfcontrol.errors import DHTableError, InputError, ScenarioError, URDFError
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.scenario import Scenario

PAPER = Path(files.__file__).parent / "scenario" / "scenarios" / "paper.toml"
PRESET = Path(files.__file__).parent / "model" / "presets" / "paper-3r.toml"


def test_a_missing_file_is_refused_naming_it(tmp_path: Path) -> None:
    with pytest.raises(DHTableError, match=r"no_such\.toml: file not found"):
        DHTable.from_toml(tmp_path / "no_such.toml")


def test_a_folder_is_refused_as_not_a_file(tmp_path: Path) -> None:
    (tmp_path / "arm.urdf").mkdir()
    with pytest.raises(URDFError, match=r"arm\.urdf: is a folder, not a URDF file"):
        Robot.from_urdf(tmp_path / "arm.urdf")


def test_a_device_is_refused_as_not_a_regular_file() -> None:
    with pytest.raises(ScenarioError, match=r"/dev/null: is not a regular file"):
        files.read_toml("/dev/null", ScenarioError)


def test_a_toml_file_above_its_size_bound_is_refused_with_the_bound(tmp_path: Path) -> None:
    path = tmp_path / "big.toml"
    with path.open("wb") as fh:
        fh.truncate(files.MAX_TOML_BYTES + 1)  # sparse: nothing is written
    with pytest.raises(ScenarioError, match=f"is {files.MAX_TOML_BYTES + 1:,} bytes; a TOML file may have at most "
                                            f"{files.MAX_TOML_BYTES:,}"):
        files.read_toml(path, ScenarioError)


def test_a_byte_order_mark_and_crlf_line_ends_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "paper.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PAPER.read_bytes().replace(b"\n", b"\r\n"))
    assert files.read_toml(path, ScenarioError) == tomllib.loads(PAPER.read_text(encoding="utf-8"))


def test_a_scenario_that_is_not_utf8_is_refused_with_the_offset_of_the_bad_byte(tmp_path: Path) -> None:
    text = PAPER.read_bytes()
    at = text.index(b"[trajectory]")
    path = tmp_path / "paper.toml"
    path.write_bytes(text[:at] + b"\xff" + text[at:])
    with pytest.raises(ScenarioError, match=f"paper.toml: is not UTF-8 text: byte 0xff at offset {at} "):
        Scenario.load(path)


def test_a_nul_character_is_refused_with_its_offset(tmp_path: Path) -> None:
    path = tmp_path / "arm.toml"
    path.write_bytes(b'name = "x"\n\0')
    with pytest.raises(DHTableError, match="holds a NUL character at offset 11: a binary file, not text"):
        DHTable.from_toml(path)


def test_an_integer_beyond_pythons_digit_limit_is_refused_as_toml(tmp_path: Path) -> None:
    path = tmp_path / "arm.toml"
    path.write_text("name = " + "9" * 5000 + "\n")
    with pytest.raises(DHTableError, match="not valid TOML: Exceeds the limit"):
        DHTable.from_toml(path)


def test_arrays_nested_too_deeply_are_refused_as_toml(tmp_path: Path) -> None:
    path = tmp_path / "arm.toml"
    path.write_text("name = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(DHTableError, match="nested too deeply"):
        DHTable.from_toml(path)


def test_urdf_text_with_a_lone_surrogate_is_refused() -> None:
    with pytest.raises(URDFError, match="not valid Unicode at character 13"):
        Robot.from_urdf('<robot name="\udc80"/>')


def test_urdf_text_above_the_size_bound_is_refused() -> None:
    text = "<robot>" + " " * files.MAX_URDF_BYTES + "</robot>"
    with pytest.raises(URDFError, match=f"bytes of text; at most {files.MAX_URDF_BYTES:,}"):
        Robot.from_urdf(text)


def test_urdf_text_with_a_byte_order_mark_is_read_as_text() -> None:
    text = (Path(files.__file__).parent.parent / "urdf" / "paper-3r.urdf").read_text(encoding="utf-8")
    assert Robot.from_urdf("\ufeff" + text).n == 3


def test_a_long_file_name_is_cut_and_quoted_in_the_message() -> None:
    name = "a\nb" + "x" * 500 + ".toml"
    shown = files.describe(name)
    assert shown.startswith("'a\\nb") and shown.endswith("…") and len(shown) < files.MAX_SHOWN_NAME + 5


def _npz(tmp_path: Path, **arrays: object) -> Path:
    path = tmp_path / "data.npz"
    np.savez(path, **arrays)  # pickles object arrays: what the reader must refuse
    return path


def test_an_npz_of_plain_arrays_is_read_whole(tmp_path: Path) -> None:
    out = files.read_npz(_npz(tmp_path, t=np.arange(3.0), meta=np.array("{}")), error=InputError)
    assert out["t"].tolist() == [0.0, 1.0, 2.0] and str(out["meta"]) == "{}"


def test_an_npz_with_an_object_array_is_refused_without_unpickling(tmp_path: Path) -> None:
    path = _npz(tmp_path, t=np.array([1, None], dtype=object))
    with pytest.raises(InputError, match=r"member 't\.npy' holds Python objects \(a pickle\), refused"):
        files.read_npz(path, error=InputError)


def test_a_zip_that_is_not_an_npz_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "data.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("notes.txt", "hello")
    with pytest.raises(InputError, match=r"holds 'notes\.txt', which is not a \.npy array: not an npz file"):
        files.read_npz(path, error=InputError)


@pytest.mark.parametrize("blob", [pickle.dumps({"t": [1.0]}), b"\x93NUMPY junk", b""], ids=["pickle", "npy", "empty"])
def test_a_file_that_is_not_a_zip_is_refused_as_not_an_npz(tmp_path: Path, blob: bytes) -> None:
    path = tmp_path / "data.npz"
    path.write_bytes(blob)
    with pytest.raises(InputError, match="is not an npz file"):
        files.read_npz(path, error=InputError)


def test_an_array_header_promising_more_than_the_member_holds_is_refused_before_allocating(tmp_path: Path) -> None:
    member = io.BytesIO()
    npy_format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False, "shape": (10**12,)})
    path = tmp_path / "data.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("t.npy", member.getvalue() + b"\0" * 64)
    with pytest.raises(InputError, match=r"declares 8,000,000,000,000 bytes of data but holds"):
        files.read_npz(path, error=InputError)


def test_a_corrupt_member_is_refused_as_unreadable(tmp_path: Path) -> None:
    path = _npz(tmp_path, t=np.arange(100.0))
    data = bytearray(path.read_bytes())
    data[200] ^= 0xFF  # inside t's data: the CRC no longer matches
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="is not a readable npz archive"):
        files.read_npz(path, error=InputError)


@pytest.mark.parametrize(("meta", "match"), [("not json", "meta is not valid JSON"),
                                             ("[1, 2]", "meta must be a JSON object, got list")])
def test_a_run_log_whose_meta_is_not_a_json_object_is_refused(tmp_path: Path, meta: str, match: str) -> None:
    np.savez(tmp_path / "log.npz", t=np.arange(3.0), meta=np.array(meta))
    with pytest.raises(InputError, match=match):
        files.read_run_log(tmp_path)


def test_a_folder_without_a_run_log_is_refused_naming_the_command_that_writes_one(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"no log\.npz here \(run `rbfcontrol simulate` first\)"):
        files.read_run_log(tmp_path)


def test_a_run_log_meta_round_trips(tmp_path: Path) -> None:
    np.savez(tmp_path / "log.npz", t=np.arange(3.0), meta=np.array(json.dumps({"scenario": "paper"})))
    arrays, meta = files.read_run_log(tmp_path)
    assert meta == {"scenario": "paper"} and list(arrays) == ["t"]


def test_a_scenario_name_too_long_for_the_system_is_an_unknown_name() -> None:
    from rbfcontrol.errors import UnknownNameError

    with pytest.raises(UnknownNameError, match="unknown scenario 'xxx"):
        Scenario.load("x" * 300)  # Path.exists() raises OSError (name too long) on such a name
