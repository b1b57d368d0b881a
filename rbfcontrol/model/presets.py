"""Built-in arms: DH table files shipped inside the package (``rbfcontrol/model/presets/*.toml``).

Each file cites its source in its header. They are ordinary DH files, so a user can copy one and
edit it. The generated URDFs of all presets are committed in the repository's ``urdf/`` folder.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import UnknownNameError

_PRESET_DIR = Path(__file__).with_name("presets")


def preset_names() -> list[str]:
    """Names of the built-in arms, e.g. ``["panda", "paper-3r", ...]``."""
    return sorted(p.name.removesuffix(".toml") for p in _PRESET_DIR.iterdir() if p.name.endswith(".toml"))


def preset_path(name: str) -> Path:
    """Path of the DH file of preset ``name``; :class:`UnknownNameError` lists the known ones."""
    names = preset_names()
    if name not in names:
        raise UnknownNameError("preset", name, names)
    return _PRESET_DIR / f"{name}.toml"
