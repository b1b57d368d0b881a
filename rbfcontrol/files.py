"""Reading the files the package takes in: one place for the checks every reader needs.

``read_run_log`` reads a run folder's ``log.npz`` (``docs/outputs.md``: one row per control step, and
``meta``, a JSON string) without unpickling anything.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError


def read_run_log(out_dir: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """A run folder's ``log.npz``: its arrays and its meta dictionary."""
    folder = Path(out_dir)
    if folder.is_file():
        raise InputError(f"give the run's folder ({folder.parent}), not its {folder.name}", source=str(out_dir))
    if not folder.exists():
        raise InputError("no such folder (run `rbfcontrol simulate` first)", source=str(out_dir))
    path = folder / "log.npz"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k != "meta"}
            meta = json.loads(str(data["meta"])) if "meta" in data.files else {}
    except FileNotFoundError as err:
        raise InputError("no log.npz here (run `rbfcontrol simulate` first)", source=str(out_dir)) from err
    except OSError as err:
        raise InputError(f"log.npz is unreadable ({err.strerror or err})", source=str(out_dir)) from err
    except (ValueError, KeyError) as err:
        raise InputError(f"log.npz is unreadable ({err})", source=str(out_dir)) from err
    return arrays, meta
