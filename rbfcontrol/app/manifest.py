"""Which run a results folder holds: its manifest ``run.json``, and the rules for writing into a folder.

``run.json`` names the run (scenario, controller) and every file it wrote, relative to the folder.
Before a run writes into a folder (:func:`claim`, checked before the simulation starts):

- an empty or new folder is taken;
- a folder holding the outputs of the same scenario and controller is taken, and that run's files (those
  its manifest lists, and only those) are deleted just before the new ones are written: a run again
  replaces its own files, never leaving a mix of two runs (a figure of the old one beside the new log);
- a folder holding another run's outputs is refused, with one line naming that run; ``--force`` takes it,
  deleting that run's files, and only those;
- a file at a path the run would write that no run wrote (a user's own ``scenario.toml``, say) is never
  deleted or overwritten: the folder is refused, with ``--force`` too.

A folder written before manifests existed (a ``log.npz`` without ``run.json``) is recognised by the
scenario and controller in its log's meta, and its files by the names a run writes (:data:`OUTPUT_NAMES`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._version import __version__
from ..errors import InputError
from ..files import FORMAT_VERSIONS, check_format_version, read_run_log, read_text

MANIFEST = "run.json"
#: Size bound [bytes] of a manifest: a run's dozen file names take a few hundred bytes.
MAX_MANIFEST_BYTES = 2**20
#: Every file a run may write, relative to its folder (``figures/*.png`` as a pattern).
OUTPUT_NAMES = ("scenario.toml", "robot.urdf", "plant.urdf", "robot_dh.toml", "initial_model.npz", "log.npz",
                "metrics.json", "model.npz", "viewer.html", "figures/*.png")


@dataclass
class Claim:
    """A folder a run may write into: ``previous`` are the files (relative paths) of the run it replaces."""

    folder: Path
    scenario: str
    controller: str
    previous: list[str] = field(default_factory=list)

    def clear_previous(self, keep: set[Path] | None = None) -> None:
        """Delete the replaced run's files (only those, and none of ``keep``: the files this run reads, when
        it runs again from its own folder's ``scenario.toml``) and its emptied ``figures/`` folder."""
        kept = {p.resolve() for p in keep or set()}
        for name in self.previous:
            path = self.folder / name
            if (path.is_file() or path.is_symlink()) and path.resolve() not in kept:
                path.unlink()
        figures = self.folder / "figures"
        if figures.is_dir() and not any(figures.iterdir()):
            figures.rmdir()
        self.previous = []

    def write_manifest(self, paths: list[Path], *, complete: bool = True,
                       engine: Mapping[str, Any] | None = None, arm: Mapping[str, Any] | None = None) -> Path:
        """Write ``run.json`` listing ``paths`` (the run's files), the path the run took (``engine``:
        :meth:`rbfcontrol.sim.engine.declaration.Engine.meta`) and what it chose about its arm (``arm``:
        :func:`rbfcontrol.scenario.simulation.arm_meta`); returns its path."""
        self.folder.mkdir(parents=True, exist_ok=True)
        names = sorted({p.relative_to(self.folder).as_posix() for p in paths} - {MANIFEST})
        path = self.folder / MANIFEST
        data: dict[str, Any] = {"format_version": FORMAT_VERSIONS[MANIFEST], "scenario": self.scenario,
                                "controller": self.controller, "files": names, "complete": complete,
                                "rbfcontrol": __version__}
        if engine is not None:
            data["engine"] = dict(engine)
        if arm is not None:
            data["arm"] = dict(arm)
        path.write_text(json.dumps(data, indent=2) + "\n")
        return path


def _expected(folder: Path) -> list[str]:
    """The files of :data:`OUTPUT_NAMES` that exist in ``folder`` (relative paths)."""
    found = []
    for pattern in OUTPUT_NAMES:
        found += [p.relative_to(folder).as_posix() for p in sorted(folder.glob(pattern)) if p.is_file()]
    return found


def _previous_run(folder: Path, where: str) -> tuple[str | None, str | None, list[str]]:
    """(scenario, controller, files) of the run that wrote ``folder``, or (None, None, []) if none did."""
    manifest = folder / MANIFEST
    if manifest.exists():
        try:
            data: Any = json.loads(read_text(manifest, error=InputError, max_bytes=MAX_MANIFEST_BYTES,
                                             what="run manifest"))
        except (ValueError, RecursionError) as err:  # InputError is a ValueError
            raise InputError(f"its {MANIFEST} is unreadable ({err}); nothing was written", source=where) from err
        if isinstance(data, dict):  # a newer rbfcontrol's run: which files are its is for that version to say
            check_format_version(data, MANIFEST, source=f"{where}/{MANIFEST}", error=InputError)
        try:
            # an interrupted write (``complete`` false) is cleaned by the names a run writes
            files = [str(f) for f in data["files"]] if data.get("complete", True) else _expected(folder)
            return str(data["scenario"]), str(data["controller"]), [*files, MANIFEST]
        except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:  # InputError is a ValueError
            raise InputError(f"its {MANIFEST} is unreadable ({err}); nothing was written", source=where) from err
    if (folder / "log.npz").is_file():  # written before manifests: the log's meta names the run
        try:
            _, meta = read_run_log(folder)
        except InputError:
            meta = {}
        return str(meta.get("scenario", "?")), str(meta.get("controller", "?")), _expected(folder)
    return None, None, []


def claim(folder: Path, scenario: str, controller: str, *, force: bool = False, where: str | None = None) -> Claim:
    """Check that the run (``scenario``, ``controller``) may write into ``folder`` (module docstring);
    ``where`` names the folder in messages. Deletes nothing: :meth:`Claim.clear_previous` does, later."""
    where = where or str(folder)
    if not folder.is_dir():
        return Claim(folder, scenario, controller)
    old_scenario, old_controller, files = _previous_run(folder, where)
    if old_scenario is not None and (old_scenario, old_controller) != (scenario, controller) and not force:
        raise InputError(f"holds the outputs of another run (scenario {old_scenario!r}, controller "
                         f"{old_controller!r}); choose another --out, or give --force to replace that run's files",
                         source=where)
    others = sorted(set(_expected(folder)) - set(files))
    if others:
        raise InputError(f"holds {', '.join(others)}, which no run of rbfcontrol wrote and this run would "
                         "overwrite; move them or choose another --out", source=where)
    return Claim(folder, scenario, controller, previous=files)
