"""One way in for every file the package reads: DH tables, scenarios (and their ``extends`` bases), URDFs,
run logs (``log.npz``) and, as they come, the learned model file and sweep specs.

Every reader goes through :func:`read_bytes`, which checks that the path exists, is a regular file (not a
folder, a pipe or a device) and is no larger than its format's bound, then, by format:

- text (:func:`read_text`): decoded as strict UTF-8, a leading byte-order mark accepted and dropped; a
  bad byte is refused with its offset, a NUL character too (a binary file, and C parsers would stop at
  it). URDF text given as a string passes the same checks (:func:`check_text`);
- TOML (:func:`read_toml`): the text through ``tomllib``; syntax errors, numbers Python refuses (an
  integer of more than 4300 digits) and nesting too deep to parse are refused naming the file;
- npz (:func:`read_npz`): opened with ``allow_pickle=False``; object arrays (pickles), a zip that is not
  an npz (a member that is not a ``.npy``) and arrays larger than the file says are refused, before any
  array is allocated.

Each failure is the caller's own :class:`~rbfcontrol.errors.InputError` subclass (``DHTableError``,
``ScenarioError``, ``URDFError``, ...) naming the file. ``read_run_log`` reads a run folder's ``log.npz``
on top (``docs/outputs.md``: one row per control step, and ``meta``, a JSON string).
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
import zipfile
import zlib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib import format as npy_format

from .errors import InputError

#: Size bound [bytes] of a TOML file (DH table, scenario, sweep spec): these are a few kB; 2000 given RBF
#: centres of a 6-input layer are ~200 kB.
MAX_TOML_BYTES = 4 * 2**20
#: Size bound [bytes] of a URDF (file or text): the largest of example-robot-data's (TIAGo dual) is 0.2 MB.
MAX_URDF_BYTES = 8 * 2**20
#: Size bound [bytes] of an npz file on disk, and of the arrays it unpacks to: the log of the longest run
#: a scenario may ask for (5,000,000 control periods at ~600 B a step) is 3 GB.
MAX_NPZ_BYTES = 4 * 2**30
#: Longest file name [characters] shown in a message; a longer one is cut (it stays one readable line).
MAX_SHOWN_NAME = 160
_BOM = b"\xef\xbb\xbf"
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first member, or an empty zip


def describe(path: str | Path) -> str:
    """A file name as it appears in a message: as given, or quoted and cut when it is very long or holds
    characters a terminal would not show on one line."""
    text = str(path)
    if len(text) <= MAX_SHOWN_NAME and text.isprintable():
        return text
    return repr(text[:MAX_SHOWN_NAME]) + ("…" if len(text) > MAX_SHOWN_NAME else "")


def kind(path: str | Path) -> str | None:
    """``"file"`` (a regular file), ``"folder"`` or ``"other"`` (a device, a pipe) for an existing path; None
    when it does not exist or the system refuses its name (too long, a NUL). Never raises."""
    try:
        mode = Path(path).stat().st_mode
    except (OSError, ValueError):
        return None
    return "file" if stat.S_ISREG(mode) else "folder" if stat.S_ISDIR(mode) else "other"


def resolved(path: str | Path) -> Path:
    """``path`` made absolute, its links resolved where the system allows; never raises (a name it refuses
    stays as given, for the reader to refuse)."""
    try:
        return Path(path).resolve()
    except (OSError, ValueError):
        return Path(os.path.abspath(path))


def _check_file(path: str | Path, *, error: type[InputError], max_bytes: int, what: str,
                missing: str | None = None, source: str | None = None) -> Path:
    """``path`` as a :class:`Path` if it is an existing regular file (not a folder, a pipe or a device) of
    at most ``max_bytes``; otherwise ``error`` naming it (``missing``: the message when it does not exist)."""
    source = source or describe(path)
    try:
        path = Path(path)
        info = path.stat()
    except FileNotFoundError as err:
        raise error(missing or "file not found", source=source) from err
    except OSError as err:
        raise error(f"cannot read ({err.strerror or err})", source=source) from err
    except ValueError as err:  # an embedded NUL in the name
        raise error(f"not a valid file name ({err})", source=source) from err
    if not stat.S_ISREG(info.st_mode):
        kind = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise error(f"is {kind}, not a {what}", source=source)
    if info.st_size > max_bytes:
        raise error(f"is {info.st_size:,} bytes; a {what} may have at most {max_bytes:,}", source=source)
    return path


def read_bytes(path: str | Path, *, error: type[InputError], max_bytes: int, what: str = "file") -> bytes:
    """The bytes of the regular file ``path`` of at most ``max_bytes``; otherwise ``error`` naming it."""
    source = describe(path)
    checked = _check_file(path, error=error, max_bytes=max_bytes, what=what)
    try:
        with checked.open("rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as err:
        raise error(f"cannot read ({err.strerror or err})", source=source) from err
    if len(data) > max_bytes:  # grew while being read
        raise error(f"is more than {max_bytes:,} bytes, the bound of a {what}", source=source)
    return data


def decode_text(data: bytes, *, source: str, error: type[InputError]) -> str:
    """UTF-8 bytes as text (a leading byte-order mark dropped); a bad byte or a NUL is refused with its
    offset [bytes from the start of the file]."""
    skip = len(_BOM) if data.startswith(_BOM) else 0
    try:
        text = data[skip:].decode("utf-8")
    except UnicodeDecodeError as err:
        raise error(f"is not UTF-8 text: byte 0x{data[skip + err.start]:02x} at offset {skip + err.start} "
                    f"({err.reason})", source=source) from err
    return check_text(text, source=source, error=error, offset=skip)


def check_text(text: str, *, source: str, error: type[InputError], max_bytes: int | None = None,
               offset: int = 0) -> str:
    """Text given as a string (e.g. URDF text): no NUL, encodable as UTF-8, at most ``max_bytes``."""
    try:
        size = len(text.encode("utf-8"))
    except UnicodeEncodeError as err:  # a lone surrogate
        raise error(f"holds a character that is not valid Unicode at character {err.start}", source=source) from err
    if max_bytes is not None and size > max_bytes:
        raise error(f"is {size:,} bytes of text; at most {max_bytes:,}", source=source)
    nul = text.find("\0")
    if nul >= 0:
        at = offset + len(text[:nul].encode("utf-8"))
        raise error(f"holds a NUL character at offset {at}: a binary file, not text", source=source)
    return text


def read_text(path: str | Path, *, error: type[InputError], max_bytes: int, what: str = "file") -> str:
    """A UTF-8 text file (:func:`read_bytes`, then :func:`decode_text`)."""
    data = read_bytes(path, error=error, max_bytes=max_bytes, what=what)
    return decode_text(data, source=describe(path), error=error)


def read_toml(path: str | Path, error: type[InputError]) -> dict[str, Any]:
    """A TOML file's tables; a missing file, bad text or a syntax error becomes ``error`` naming the file.
    ``tomllib`` accepts ``nan`` and ``inf``: the values are validated by the caller."""
    text = read_text(path, error=error, max_bytes=MAX_TOML_BYTES, what="TOML file")
    source = describe(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise error(f"not valid TOML ({err})", source=source) from err
    except ValueError as err:  # an integer beyond Python's 4300-digit conversion limit
        raise error(f"not valid TOML: {err}", source=source) from err
    except RecursionError as err:
        raise error("not valid TOML: arrays or tables nested too deeply", source=source) from err


def read_npz(path: str | Path, *, error: type[InputError], what: str = "npz file",
             max_bytes: int = MAX_NPZ_BYTES, missing: str | None = None, source: str | None = None
             ) -> dict[str, np.ndarray]:
    """Every array of an npz file, read without unpickling: object arrays, members that are not ``.npy``
    arrays and arrays larger than the file declares are refused (``error`` naming the file, or ``source``)."""
    source = source or describe(path)
    checked = _check_file(path, error=error, max_bytes=max_bytes, what=what, missing=missing, source=source)
    try:
        with checked.open("rb") as fh:
            magic = fh.read(4)
        if magic not in _ZIP_MAGIC:  # np.load would read it as a .npy or a pickle instead
            raise error(f"is not an npz file (a zip archive of .npy arrays): it starts with {magic!r}",
                        source=source)
        with zipfile.ZipFile(checked) as archive:
            infos = archive.infolist()
            declared = sum(info.file_size for info in infos)
            if declared > max_bytes:
                raise error(f"unpacks to {declared:,} bytes; at most {max_bytes:,}", source=source)
            for info in infos:
                _check_member(archive, info, source=source, error=error)
        with np.load(checked, allow_pickle=False) as data:
            return {name: data[name] for name in data.files}
    except InputError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, zlib.error) as err:
        raise error(f"is not a readable npz archive ({err})", source=source) from err
    except NotImplementedError as err:  # a compression method zipfile lacks
        raise error(f"uses an unsupported zip feature ({err})", source=source) from err
    except OSError as err:
        raise error(f"cannot read ({err.strerror or err})", source=source) from err
    except (ValueError, KeyError, TypeError) as err:  # numpy's refusal of a bad .npy header or member
        raise error(f"is not a valid npz archive ({err})", source=source) from err


def _check_member(archive: zipfile.ZipFile, info: zipfile.ZipInfo, *, source: str, error: type[InputError]) -> None:
    """One member of an npz: a ``.npy`` array of plain data whose header promises no more bytes than the
    member holds (so that no huge array is allocated on a header's word)."""
    if not info.filename.endswith(".npy"):
        raise error(f"holds {info.filename!r}, which is not a .npy array: not an npz file", source=source)
    with archive.open(info) as fh:
        version = npy_format.read_magic(fh)
        if version == (1, 0):
            shape, _, dtype = npy_format.read_array_header_1_0(fh)
        elif version == (2, 0):
            shape, _, dtype = npy_format.read_array_header_2_0(fh)
        else:
            raise error(f"member {info.filename!r} has .npy version {version}, not 1.0 or 2.0", source=source)
    if dtype.hasobject:
        raise error(f"member {info.filename!r} holds Python objects (a pickle), refused", source=source)
    nbytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if nbytes > info.file_size:
        raise error(f"member {info.filename!r} declares {nbytes:,} bytes of data but holds {info.file_size:,}",
                    source=source)


#: The format version of each file the package writes, in its meta as ``format_version``. A change a reader of
#: the previous version would misread raises it; a reader refuses a version newer than its own in one line. A
#: file written before versions existed counts as version 1.
FORMAT_VERSIONS = {"log.npz": 1, "model.npz": 1, "run.json": 1}


def check_format_version(meta: Mapping[str, Any], name: str, *, source: str, error: type[InputError]) -> None:
    """Refuse the meta of a ``name`` file (a key of :data:`FORMAT_VERSIONS`) whose ``format_version`` is newer
    than this package's, or not a version at all."""
    ours = FORMAT_VERSIONS[name]
    version = meta.get("format_version", 1)
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise error(f"{name}: format_version must be a whole number of at least 1, got {version!r}", source=source)
    if version > ours:
        raise error(f"{name} is of format version {version}, newer than this rbfcontrol reads ({ours}): upgrade "
                    f"rbfcontrol to read it", source=source)


def read_run_log(out_dir: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A run folder's ``log.npz`` (``docs/outputs.md``): its arrays and its meta dictionary, or
    :class:`InputError` naming the folder (a file given for its folder, a folder that does not exist)."""
    source = describe(out_dir)
    folder_kind = kind(out_dir)
    if folder_kind == "file":
        folder = Path(out_dir)
        raise InputError(f"give the run's folder ({folder.parent}), not its {folder.name}", source=source)
    if folder_kind is None:
        raise InputError("no such folder (run `rbfcontrol simulate` first)", source=source)
    arrays = read_npz(Path(out_dir) / "log.npz", error=InputError, what="run log", source=source,
                      missing="no log.npz here (run `rbfcontrol simulate` first)")
    meta: Any = {}
    if "meta" in arrays:
        raw = arrays.pop("meta")
        if raw.shape != () or raw.dtype.kind != "U":
            raise InputError(f"log.npz: meta must be one JSON string, got a {raw.dtype} array of shape {raw.shape}",
                             source=source)
        try:
            meta = json.loads(str(raw))
        except (ValueError, RecursionError) as err:
            raise InputError(f"log.npz: meta is not valid JSON ({err})", source=source) from err
        if not isinstance(meta, dict):
            raise InputError(f"log.npz: meta must be a JSON object, got {type(meta).__name__}", source=source)
        check_format_version(meta, "log.npz", source=source, error=InputError)
    return arrays, meta
