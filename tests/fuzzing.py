"""Mutation strategies (Hypothesis) for fuzzing the package's readers, shared by the tests and
``benchmarks/bench_fuzz.py``.

Each strategy starts from the valid built-in files of a reader (its seeds) and returns the bytes of one
mutant file:

- byte level (:func:`byte_mutation`): truncation at a random byte, a few bits flipped, junk inserted, a
  line duplicated or deleted, a number replaced by nan, ±inf, ±1e300 or a 400-digit integer, a
  byte-order mark, CRLF line ends; and Hypothesis's own binary, from nothing;
- structured, on the parsed file, so that most mutants get past the file format into the validation:
  TOML (:func:`toml_mutation`): a key removed, renamed or duplicated, a value replaced by one of another
  type, NaN, ±inf, huge, negative or empty, by an awkward file name, a table or an array emptied or
  repeated, ``extends`` pointed at the file itself, at a missing file or at a built-in;
  URDF (:func:`urdf_mutation`): an element removed, duplicated or renamed, an attribute removed or set to
  a bad number, a joint's type changed, joints rewired into loops, names reused, deep nesting;
  npz (:func:`npz_mutation`): an array removed or renamed, its dtype or shape changed, bad numbers in it,
  a time axis that stands still or runs back, the meta JSON broken, members that are not arrays, a
  pickle, an array header that promises more than the file holds.

:func:`mutants` mixes them: one draw in ten is raw binary, four are byte mutations of a seed (sometimes
of a structured mutant), five are structured.
"""

from __future__ import annotations

import copy
import datetime as dt
import io
import json
import math
import pickle
import re
import tomllib
import warnings
import zipfile
from collections.abc import Callable, Sequence
from typing import Any
from xml.etree import ElementTree

import numpy as np
from hypothesis import strategies as st
from numpy.lib import format as npy_format

Draw = Callable[[st.SearchStrategy[Any]], Any]
Structured = Callable[[Draw, bytes], bytes]

BOM = b"\xef\xbb\xbf"
#: Replacements of a number in the text: not-a-numbers, infinities, overflow, underflow, huge integers.
NUMBER_TEXTS = (b"nan", b"inf", b"-inf", b"1e300", b"-1e300", b"1e999", b"1e-320", b"-0.0", b"0", b"-1",
                b"99999999999999999999", b"1" + b"0" * 400, b"0x1F", b"1_000")
_NUMBER = re.compile(rb"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?(?![\w.])")
#: Values that replace a TOML value: non-finite, huge, negative, empty, of another type.
SPECIAL_VALUES: tuple[Any, ...] = (
    math.nan, math.inf, -math.inf, 1e300, -1e300, 10**400, 2**63, -(2**63) - 1, 0, -1, -1.5, 1e-320, "", [],
    {}, True, [math.nan], [1e300, 1e300, 1e300], [[1.0], [2.0, 3.0]], dt.date(1979, 5, 27),
    dt.datetime(1979, 5, 27, 7, 32), dt.time(7, 32))
#: Strings that replace a TOML string or name a file: missing, folders, devices, NUL, too long, odd text.
AWKWARD_STRINGS = ("", " ", "a\0b", "x" * 300, "/", ".", "..", "/dev/zero", "/dev/null", "missing.toml",
                   "missing.urdf", "no-such-name", "paper", "paper-3r", "é", "\n", "\x1b[31m", "💥", "NaN")


# --- byte level -------------------------------------------------------------------------------------
def _truncate(draw: Draw, data: bytes) -> bytes:
    return data[: draw(st.integers(0, max(len(data) - 1, 0)))]


def _flip(draw: Draw, data: bytes) -> bytes:
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        if buf:
            buf[draw(st.integers(0, len(buf) - 1))] ^= 1 << draw(st.integers(0, 7))
    return bytes(buf)


def _junk(draw: Draw, data: bytes) -> bytes:
    at = draw(st.integers(0, len(data)))
    return data[:at] + draw(st.binary(min_size=1, max_size=16)) + data[at:]


def _line(draw: Draw, data: bytes) -> bytes:
    lines = data.splitlines(keepends=True)
    if not lines:
        return data
    i = draw(st.integers(0, len(lines) - 1))
    if draw(st.booleans()):
        lines.insert(i, lines[i])  # duplicated
    else:
        del lines[i]
    return b"".join(lines)


def _number(draw: Draw, data: bytes) -> bytes:
    found = list(_NUMBER.finditer(data))
    if not found:
        return data
    match = found[draw(st.integers(0, len(found) - 1))]
    return data[: match.start()] + draw(st.sampled_from(NUMBER_TEXTS)) + data[match.end():]


def _bom(_draw: Draw, data: bytes) -> bytes:
    return BOM + data


def _crlf(_draw: Draw, data: bytes) -> bytes:
    return data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")


BYTE_OPS: dict[str, Callable[[Draw, bytes], bytes]] = {
    "truncate": _truncate, "flip": _flip, "junk": _junk, "line": _line, "number": _number, "bom": _bom,
    "crlf": _crlf}


def byte_mutation(draw: Draw, data: bytes) -> bytes:
    """One to three byte-level mutations of ``data``."""
    for name in draw(st.lists(st.sampled_from(sorted(BYTE_OPS)), min_size=1, max_size=3)):
        data = BYTE_OPS[name](draw, data)
    return data


# --- TOML -------------------------------------------------------------------------------------------
def _toml_string(text: str) -> str:
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _toml_string(key)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, dt.date | dt.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"no TOML for {value!r}")


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def dump_toml(data: dict[str, Any]) -> str:
    """``data`` as TOML text: tables as ``[a.b]`` sections, lists of tables as ``[[a]]``."""
    lines: list[str] = []

    def table(path: tuple[str, ...], tab: dict[str, Any]) -> None:
        for key, value in tab.items():
            if not isinstance(value, dict) and not _is_table_array(value):
                lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
        for key, value in tab.items():
            name = ".".join(_toml_key(k) for k in (*path, key))
            if isinstance(value, dict):
                lines.extend(("", f"[{name}]"))
                table((*path, key), value)
            elif _is_table_array(value):
                for item in value:
                    lines.extend(("", f"[[{name}]]"))
                    table((*path, key), item)

    table((), data)
    return "\n".join(lines) + "\n"


def _positions(node: Any) -> list[tuple[Any, Any]]:
    """Every (container, key or index) below ``node``, depth first."""
    out: list[tuple[Any, Any]] = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, value in list(items):
        out.append((node, key))
        out.extend(_positions(value))
    return out


def _scaled(draw: Draw, value: Any) -> Any:
    """A number made negative or huge (or the same change on one entry of a list)."""
    if isinstance(value, bool) or not isinstance(value, int | float | list):
        return copy.deepcopy(draw(st.sampled_from(SPECIAL_VALUES)))  # a later mutation may change it in place
    if isinstance(value, list):
        if not value:
            return [-1.0]
        out = list(value)
        i = draw(st.integers(0, len(out) - 1))
        out[i] = _scaled(draw, out[i])
        return out
    if isinstance(value, int):  # Python integers have no bound: scale them as integers
        return draw(st.sampled_from((-value, -abs(value) - 1, value * 10**300, value * 10**30, -(10**300))))
    return draw(st.sampled_from((-value, -abs(value) - 1, value * 1e300, value * 1e30, -1e300)))


_VALUES = st.one_of(st.booleans(), st.integers(), st.floats(), st.text(max_size=12),
                    st.lists(st.floats(), max_size=4), st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
                    st.dates(), st.times())


def toml_mutation(draw: Draw, seed: bytes, *, self_name: str = "mutant.toml",
                  names: Sequence[str] = (), extends: bool = False) -> bytes:
    """One or two structured mutations of the TOML file ``seed`` (``names``: files beside the mutant a
    string may point at; ``extends``: also point ``extends`` at the file itself, a missing file, a built-in)."""
    data = tomllib.loads(seed.decode("utf-8-sig"))
    duplicate: str | None = None
    ops = ["remove", "rename", "duplicate", "retype", "special", "scale", "empty", "repeat", "string"]
    for _ in range(draw(st.integers(1, 2))):
        op = draw(st.sampled_from([*ops, "extends"] if extends else ops))
        if op == "extends":
            data["extends"] = draw(st.sampled_from((self_name, f"./{self_name}", "missing.toml", "paper", "no-such",
                                                    "", "/", *names)))
            continue
        places = _positions(data)
        if not places:
            break
        parent, key = places[draw(st.integers(0, len(places) - 1))]
        value = parent[key]
        if op == "remove":
            del parent[key]
        elif op == "rename" and isinstance(parent, dict):
            new = draw(st.sampled_from((key + "x", key.upper(), key[:-1], f"{key}_deg", "", " ", "extends")))
            parent[new] = parent.pop(key)
        elif op == "duplicate" and isinstance(parent, dict):
            duplicate = key  # written twice below: TOML forbids it
        elif op == "retype":
            parent[key] = draw(_VALUES)
        elif op == "special":
            parent[key] = copy.deepcopy(draw(st.sampled_from(SPECIAL_VALUES)))
        elif op == "scale":
            parent[key] = _scaled(draw, value)
        elif op == "empty":
            parent[key] = {} if isinstance(value, dict) else [] if isinstance(value, list) else ""
        elif op == "repeat":
            times = draw(st.integers(2, 12))
            parent[key] = [copy.deepcopy(value) for _ in range(times)] if isinstance(value, dict) \
                else value * times if isinstance(value, list | str) else [value] * times
        elif op == "string":
            parent[key] = draw(st.sampled_from((*AWKWARD_STRINGS, self_name, *names)))
    text = dump_toml(data)
    if duplicate is not None:
        lines = text.splitlines(keepends=True)
        hits = [i for i, line in enumerate(lines) if line.startswith(f"{_toml_key(duplicate)} =")]
        if hits:
            i = hits[draw(st.integers(0, len(hits) - 1))]
            lines.insert(i, lines[i])
        text = "".join(lines)
    return text.encode("utf-8")


# --- URDF -------------------------------------------------------------------------------------------
BAD_ATTRIBUTES = ("nan", "inf", "-inf", "1e300", "-1e300", "-1", "0", "", " ", "1 2", "0 0 0 0", "nan nan nan",
                  "1e999 0 0", "0 0 0", "2 0 0", "x", "1e-320 0 0", "0 0 1", "1 0 0", "universe", "world", "link1")
JOINT_TYPES = ("continuous", "prismatic", "floating", "planar", "fixed", "revolute", "spherical", "", "REVOLUTE")
_DEEP = "DEEP_NESTING_MARK"


def urdf_mutation(draw: Draw, seed: bytes) -> bytes:
    """One or two structured mutations of the URDF ``seed`` (XML)."""
    root = ElementTree.fromstring(seed.decode("utf-8-sig"))
    depth = 0
    for _ in range(draw(st.integers(1, 2))):
        parents = {child: parent for parent in root.iter() for child in parent}
        elements = list(parents)
        if not elements:
            break
        element = elements[draw(st.integers(0, len(elements) - 1))]
        op = draw(st.sampled_from(("remove", "duplicate", "rename", "attribute", "attribute", "joint_type",
                                   "rewire", "name", "deep", "many")))
        parent = parents[element]
        joints, links = root.findall("joint"), root.findall("link")
        if op == "remove":
            parent.remove(element)
        elif op == "duplicate":
            parent.insert(list(parent).index(element), copy.deepcopy(element))
        elif op == "rename":
            element.tag = draw(st.sampled_from(("link", "joint", "inertial", "mass", "inertia", "robot", "origin",
                                                "axis", "limit", "mimic", "foo")))
        elif op == "attribute":
            target = draw(st.sampled_from([e for e in elements if e.attrib] or [root]))
            if target.attrib:
                name = draw(st.sampled_from(sorted(target.attrib)))
                if draw(st.integers(0, 3)) == 0:
                    del target.attrib[name]
                else:
                    target.set(name, draw(st.sampled_from(BAD_ATTRIBUTES) | st.text(max_size=8)))
        elif op == "joint_type" and joints:
            draw(st.sampled_from(joints)).set("type", draw(st.sampled_from(JOINT_TYPES)))
        elif op == "rewire" and joints and links:
            joint = draw(st.sampled_from(joints))
            end = joint.find(draw(st.sampled_from(("parent", "child"))))
            if end is not None:
                end.set("link", draw(st.sampled_from([link.get("name", "") for link in links] + ["missing"])))
        elif op == "name" and (joints or links):
            named = draw(st.sampled_from(joints + links))
            named.set("name", draw(st.sampled_from([e.get("name", "") for e in joints + links] + ["", "universe"])))
        elif op == "deep":
            depth = draw(st.integers(10, 5000))
            element.append(ElementTree.Element(_DEEP))
        elif op == "many" and joints and links:
            link, joint = draw(st.sampled_from(links)), draw(st.sampled_from(joints))
            for k in range(draw(st.integers(2, 60))):
                new_link, new_joint = copy.deepcopy(link), copy.deepcopy(joint)
                new_link.set("name", f"extra_link{k}")
                new_joint.set("name", f"extra_joint{k}")
                child = new_joint.find("child")
                if child is not None:
                    child.set("link", f"extra_link{k}")
                root.extend((new_link, new_joint))
    text = '<?xml version="1.0" encoding="utf-8"?>\n' + ElementTree.tostring(root, encoding="unicode")
    text = text.replace(f"<{_DEEP} />", "<a>" * depth + "</a>" * depth)
    return text.encode("utf-8")


# --- npz --------------------------------------------------------------------------------------------
NPZ_KEYS = ("t", "x_c", "x_d", "x", "F_e", "q", "meta")  # what the viewer reads, drawn more often
DTYPES: tuple[Any, ...] = (np.int64, np.int8, np.uint8, np.float32, np.float16, np.complex128, np.bool_, "U8",
                           "S8", "datetime64[s]", object)
META_TEXTS = ("not json", "[]", "1", '"text"', "{}", "null", "[" * 100000, "1e400", "9" * 5000)
META_VALUES: tuple[Any, ...] = ("", "no-such", "paper-tuned", 5, None, [1, 2], {"a": 1}, "/", "/dev/zero", "x" * 300,
                                "a\0b", "missing.toml")


#: The time stamp of the zip members written here: ``ZipFile.writestr`` stamps a member named by a string with the
#: clock (``np.savez``'s members carry this one already), so a mutant drawn twice (Hypothesis replays the draws of a
#: case) could differ in those bytes, and a byte mutation that counts the numbers in them draw differently:
#: Hypothesis then stops the run ("Inconsistent data generation": it ended a fuzz run of 10,000 mutants per reader).
ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _member(name: str) -> zipfile.ZipInfo:
    return zipfile.ZipInfo(name, date_time=ZIP_TIME)


def _npz_bytes(arrays: dict[str, Any], compressed: bool) -> bytes:
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        (np.savez_compressed if compressed else np.savez)(buf, **arrays)
    return buf.getvalue()


def _array_mutation(draw: Draw, arr: np.ndarray) -> Any:
    op = draw(st.sampled_from(("dtype", "shape", "shape", "value", "value", "time", "scale")))
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        if op == "dtype":
            kind = draw(st.sampled_from(DTYPES))
            if kind is object:
                return np.array([arr.tolist(), None], dtype=object)
            try:
                return arr.astype(kind)
            except (TypeError, ValueError):  # e.g. the meta text as integers
                return np.zeros(arr.shape, dtype=kind)
        if op == "shape":
            if arr.ndim == 0:
                return arr.reshape(1)
            shapes: list[Callable[[np.ndarray], np.ndarray]] = [
                lambda a: a.T, np.ravel, lambda a: a[..., :-1], lambda a: a[..., None], lambda a: a[:0],
                lambda a: a[:1], lambda a: a[: max(len(a) // 2, 1)] if a.ndim else a,
                lambda a: np.repeat(a, 2, axis=0) if a.ndim else a, lambda a: np.asarray(a.flat[0] if a.size else 0.0)]
            return shapes[draw(st.integers(0, len(shapes) - 1))](arr)
        if op in ("value", "time") and arr.size and arr.dtype.kind == "f":
            out = arr.copy()
            if op == "time" and out.ndim == 1:
                change = draw(st.sampled_from(("still", "back", "tiny", "huge", "one")))
                return {"still": np.zeros_like(out), "back": out[::-1].copy(), "tiny": out * 1e-300,
                        "huge": out + 1e300, "one": np.where(np.arange(out.size) == 1, out[0], out)}[change]
            out.flat[draw(st.integers(0, out.size - 1))] = draw(st.sampled_from((math.nan, math.inf, -math.inf, 1e300,
                                                                                  -1e300, 1e-320)))
            return out
        if arr.dtype.kind not in "biuf":
            return arr.reshape(-1)[::-1]
        return arr * draw(st.sampled_from((1e300, -1.0, 0.0, 1e-300)))


def _header_lie(draw: Draw) -> bytes:
    """A one-member npz whose .npy header declares far more data than it holds."""
    member = io.BytesIO()
    npy_format.write_array_header_1_0(member, {"descr": "<f8", "fortran_order": False,
                                               "shape": (draw(st.sampled_from((10**6, 10**9, 10**12))),)})
    member.write(b"\0" * 64)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as archive:
        archive.writestr(_member("t.npy"), member.getvalue())
    return buf.getvalue()


def npz_mutation(draw: Draw, seed: bytes) -> bytes:
    """One or two structured mutations of the npz ``seed`` (a run log or a model file), or a file that is an
    npz only in name."""
    arrays: dict[str, Any] = dict(np.load(io.BytesIO(seed), allow_pickle=False))
    whole = draw(st.integers(0, 9))
    if whole == 0:
        kind = draw(st.sampled_from(("npy", "pickle", "empty zip", "extra member", "junk member", "header lie")))
        if kind == "npy":
            buf = io.BytesIO()
            np.save(buf, arrays[sorted(arrays)[0]])
            return buf.getvalue()
        if kind == "pickle":
            return pickle.dumps(arrays)
        if kind == "header lie":
            return _header_lie(draw)
        buf = io.BytesIO()
        if kind != "empty zip":
            buf.write(_npz_bytes(arrays, draw(st.booleans())))
        with zipfile.ZipFile(buf, "a" if kind != "empty zip" else "w") as archive:
            if kind == "extra member":
                archive.writestr(_member("notes.txt"), b"not an array")
            elif kind == "junk member":
                archive.writestr(_member("junk.npy"), draw(st.binary(max_size=64)))
        return buf.getvalue()
    for _ in range(draw(st.integers(1, 2))):
        keys = sorted(arrays)
        if not keys:
            break
        key = draw(st.sampled_from(NPZ_KEYS) | st.sampled_from(keys))
        op = draw(st.sampled_from(("remove", "rename", "array", "array", "array", "meta", "meta")))
        if key not in arrays or op == "remove":
            arrays.pop(key, None)
        elif op == "rename":
            arrays[draw(st.sampled_from((key + "_", key.upper(), "T", "arr_0")))] = arrays.pop(key)
        elif op == "meta" and "meta" in arrays:
            try:
                meta = json.loads(str(arrays["meta"]))
            except (ValueError, RecursionError):  # broken by the first mutation
                meta = {}
            meta = meta if isinstance(meta, dict) else {}
            field = draw(st.sampled_from(("scenario", "scenario_source", "controller", "text", "array")))
            if field == "text":
                arrays["meta"] = np.array(draw(st.sampled_from(META_TEXTS)))
            elif field == "array":
                arrays["meta"] = draw(st.sampled_from((np.array([str(arrays["meta"])] * 2), np.array(3.0),
                                                       np.frombuffer(str(arrays["meta"]).encode(), dtype=np.uint8))))
            else:
                meta[field] = draw(st.sampled_from(META_VALUES))
                arrays["meta"] = np.array(json.dumps(meta))
        else:
            arrays[key] = _array_mutation(draw, np.asarray(arrays[key]))
    return _npz_bytes(arrays, draw(st.booleans()))


# --- the mix ----------------------------------------------------------------------------------------
def mutants(seeds: Sequence[bytes], structured: Structured) -> st.SearchStrategy[bytes]:
    """Mutants of ``seeds``: raw binary (1 in 10), byte-level mutations of a seed (4 in 10, a quarter of
    them on top of a structured mutant) and structured mutations (5 in 10)."""

    @st.composite
    def build(draw: Draw) -> bytes:
        roll = draw(st.integers(0, 9))
        if roll == 0:
            return bytes(draw(st.binary(max_size=512)))
        seed = seeds[draw(st.integers(0, len(seeds) - 1))]
        if roll <= 4:
            base = structured(draw, seed) if roll == 4 else seed
            return byte_mutation(draw, base)
        return structured(draw, seed)

    return build()
