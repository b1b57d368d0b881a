"""A sweep's output folder and what it holds: ``sweep.json`` names the sweep whose results are there (its
fingerprint: the scenario's tables, the spec's overrides and what defines its runs), so that a folder holding
one sweep's results is never filled with another's. Without ``--resume`` a folder that holds a sweep's
results is refused; with it, only the same sweep may continue there.

The number of samples or trials is not part of the fingerprint: a sweep resumed with more of them keeps
its runs and adds the new ones (the first N random samples of a larger sample are the same N points).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from .journal import JOURNAL
from .spec import SweepSpec

MANIFEST = "sweep.json"
#: Files whose presence means a folder holds a sweep's results (a manifest alone, left by a sweep that
#: stopped before its first run, does not).
SWEEP_FILES = (JOURNAL, "results.parquet", "results.csv")


def definition(spec: SweepSpec) -> dict[str, Any]:
    """What defines the sweep's runs (the fingerprint's content)."""
    out: dict[str, Any] = {"scenario": spec.base.raw, "fixed": spec.fixed(), "kind": spec.kind}
    if spec.kind == "grid":
        out["keys"] = list(spec.grid)  # values may be added: a run is known by its parameter values
    else:
        out["ranges"] = {key: asdict(r) for key, r in spec.ranges.items()}
        out["seed"] = spec.sampler_seed
    if spec.kind == "search":
        out.update(minimize=spec.minimize, constraints=dict(spec.constraints), sampler=spec.sampler)
    return out


def fingerprint(spec: SweepSpec) -> str:
    text = json.dumps(definition(spec), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def prepare_out(out: Path, spec: SweepSpec, *, resume: bool) -> bool:
    """Make ``out`` ready for the sweep; returns True when it continues a sweep found there.

    Raises:
        InputError: ``out`` holds a sweep's results and ``resume`` is not set, or holds another sweep's.
    """
    source = f"--out {out}"
    if out.exists() and not out.is_dir():
        raise InputError("exists and is not a folder", source=source)
    found = [name for name in SWEEP_FILES if (out / name).exists()]
    manifest = _read_manifest(out / MANIFEST, source) if found and (out / MANIFEST).exists() else None
    if found and not resume:
        what = f"the results of sweep {manifest['spec']!r}" if manifest else f"a sweep's results ({', '.join(found)})"
        raise InputError(f"holds {what}; add --resume to continue that sweep, or give another --out", source=source)
    if found and (manifest is None or manifest.get("fingerprint") != fingerprint(spec)):
        other = f"of {manifest['spec']!r} " if manifest else ""
        raise InputError(f"holds the results of another sweep {other}(its scenario, overrides or swept keys differ); "
                         "--resume continues only the same sweep: give another --out", source=source)
    out.mkdir(parents=True, exist_ok=True)
    if not found:
        payload = {"spec": str(spec.path), "fingerprint": fingerprint(spec), "rbfcontrol": __version__,
                   "definition": definition(spec)}
        (out / MANIFEST).write_text(json.dumps(payload, indent=2, sort_keys=True, default=repr) + "\n")
    return bool(found)


def _read_manifest(path: Path, source: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise InputError(f"its {MANIFEST} is unreadable ({err})", source=source) from err
    if not isinstance(data, dict):
        raise InputError(f"its {MANIFEST} is not a sweep's", source=source)
    return data
