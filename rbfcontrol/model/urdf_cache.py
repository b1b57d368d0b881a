"""A cache of the URDFs generated from DH tables, so that a run of a preset does not import yourdfpy (and
trimesh, networkx and scipy with it: about 0.7 s) to write the same text again.

The key is the SHA-256 of every value of the table (floats in hexadecimal, so two tables share a key only
when they are equal to the last bit) and of the generator's own source (``urdf.py`` and ``dh.py``), so that a
changed generator never serves a stale file. The folder is ``$RBFCONTROL_CACHE_DIR``, else
``$XDG_CACHE_HOME/rbfcontrol/urdf``, else ``~/.cache/rbfcontrol/urdf``; when it cannot be written the URDF is
generated every time (nothing fails for the want of a cache).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

from .._version import __version__
from .dh import DHTable

_SOURCES = (Path(__file__).with_name("urdf.py"), Path(__file__).with_name("dh.py"))


def cache_dir() -> Path:
    """The cache folder (module docstring)."""
    if os.environ.get("RBFCONTROL_CACHE_DIR"):
        return Path(os.environ["RBFCONTROL_CACHE_DIR"])
    base = Path(os.environ["XDG_CACHE_HOME"]) if os.environ.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    return base / "rbfcontrol" / "urdf"


def table_key(table: DHTable) -> str:
    """The SHA-256 of the table's values and the generator's source."""
    digest = hashlib.sha256(f"rbfcontrol {__version__}\n".encode())
    for path in _SOURCES:
        digest.update(path.read_bytes())

    def put(*values: object) -> None:
        for value in values:
            if value is None:
                digest.update(b"none;")
            elif isinstance(value, str):
                digest.update(value.encode() + b";")
            else:
                digest.update(",".join(float(v).hex() for v in np.ravel(np.asarray(value, dtype=float))).encode()
                              + b";")

    put(table.name, table.convention, table.gravity_m_s2, table.base, table.tool)
    for link in table.links:
        put(link.a_m, link.alpha_rad, link.d_m, link.offset_rad, link.qlim_rad, link.mass_kg, link.com_m,
            link.inertia_kg_m2)
    return digest.hexdigest()


def cached_dh_urdf(table: DHTable) -> str:
    """The URDF text of ``table`` (:func:`rbfcontrol.model.urdf.dh_to_urdf`), from the cache when it is there."""
    path = cache_dir() / f"{table.name}-{table_key(table)[:32]}.urdf"
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        pass
    from .urdf import dh_to_urdf  # yourdfpy and lxml: only when a URDF is written

    text = dh_to_urdf(table)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=path.parent, delete=False, suffix=".tmp") as tmp:
            tmp.write(text)
        os.replace(tmp.name, path)  # atomic: a reader never sees half a file
    except OSError:
        pass
    return text
