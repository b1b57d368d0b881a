"""What a run ran, written into its folder, resolved, so that the folder stands on its own.

- ``scenario.toml``: the scenario as run: ``extends`` merged, the command line's ``--controller`` and
  ``--duration`` applied, its ``name`` set, and every file it names either copied into the folder (a DH
  table becomes ``robot_dh.toml``, a learned model to start from ``initial_model.npz``; a URDF that names
  no mesh file is the folder's ``robot.urdf``) or given
  by its absolute path (a URDF whose meshes resolve against its own folder), the tool frame a URDF's arm chose
  by default written as its ``robot.ee_frame``, and the module of a controller of
  one's own (``controller.class``, a single file beside the scenario) copied too. A built-in preset or an
  example-robot-data name stays a name: it resolves from any working folder.
  ``rbfcontrol simulate --scenario DIR/scenario.toml`` runs the same loop again, bit for bit (the seed is
  in it), and ``rbfcontrol view DIR`` rebuilds the arm from it, from any working folder.
- ``robot.urdf``: the URDF of the arm the run used (generated from the DH table, or the arm's own file): the
  controllers' model.
- ``plant.urdf``, where the ``[plant]`` table changes the arm: the plant's arm, the same URDF with its links'
  masses, inertias and centres of mass changed (:func:`rbfcontrol.sim.plant_arm.plant_urdf`).
- in ``log.npz``'s ``meta`` (and ``metrics.json``): ``run_files`` (these names, and the package folders
  the URDF's ``package://`` meshes resolve against), beside the versions and the seed.

A Scenario changed in Python after it was loaded (``dataclasses.replace``) no longer matches its tables:
its ``scenario.toml`` is then written from the tables and a warning says which fields differ.
"""

from __future__ import annotations

import copy
import shutil
import warnings
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import RbfControlError, UnitWarning
from ..model.robot import Robot
from ..scenario.dump import dumps
from ..scenario.scenario import Scenario
from ..scenario.user_controller import module_file
from ..sim.plant_arm import plant_urdf

SCENARIO_FILE = "scenario.toml"  #: the resolved scenario of the run
URDF_FILE = "robot.urdf"  #: the arm's URDF (the controllers' model)
PLANT_URDF_FILE = "plant.urdf"  #: the plant's arm, where the [plant] table changes it
DH_FILE = "robot_dh.toml"  #: the DH table a scenario's ``robot.dh`` named, copied
#: the learned model ``controller.rbf.weights`` (initial = "file") or ``controller.theta_file`` named, copied
MODEL_FILE = "initial_model.npz"
RUN_FILES = (SCENARIO_FILE, URDF_FILE, DH_FILE, MODEL_FILE)


def resolved_tables(scenario: Scenario, robot: Robot) -> tuple[dict[str, Any], dict[str, Path]]:
    """The tables of ``scenario.toml`` and the files to copy beside it ({name in the folder: source})."""
    data: dict[str, Any] = copy.deepcopy({k: _plain(v) for k, v in scenario.raw.items()})
    data.pop("extends", None)
    data = {"name": scenario.name, **{k: v for k, v in data.items() if k != "name"}}
    data.setdefault("controller", {})["kind"] = scenario.controller
    data.setdefault("simulation", {})["duration"] = scenario.duration_s
    data["simulation"]["seed"] = scenario.seed
    copies: dict[str, Path] = {}
    table = data.setdefault("robot", {})
    if "dh" in scenario.robot:
        copies[DH_FILE] = Path(scenario.robot["dh"])
        table["dh"] = DH_FILE
    if scenario.rbf.weights is not None:  # a learned model file to start from: copied beside it
        copies[MODEL_FILE] = Path(scenario.rbf.weights)
        data["controller"].setdefault("rbf", {})["weights"] = MODEL_FILE
    if scenario.adaptation.theta_file is not None:  # the parametric controller's, likewise
        copies[MODEL_FILE] = Path(scenario.adaptation.theta_file)
        data["controller"]["theta_file"] = MODEL_FILE
    if ("urdf" in scenario.robot or "example_robot_data" in scenario.robot) and "ee_frame" not in table:
        table["ee_frame"] = robot.ee_frame  # the frame the run chose: the same again, whatever a later default
    if "urdf" in scenario.robot:
        table["urdf"] = URDF_FILE if "filename=" not in robot.urdf_xml else str(Path(scenario.robot["urdf"]))
    module = _user_module(scenario)
    if module is not None and module.name != "__init__.py":  # a single-file module of one's own: copied beside it
        copies[module.name] = module
    return data, copies


def _user_module(scenario: Scenario) -> Path | None:
    """The file of ``controller.class``'s module beside the scenario file, if there is one."""
    if scenario.python_class is None or not Path(scenario.source).is_file():
        return None
    name = scenario.python_class.partition(":")[0]
    return module_file(name, Path(scenario.source).parent) if "." not in name else None


def write_run_files(scenario: Scenario, robot: Robot, out_dir: Path) -> tuple[list[Path], dict[str, Any]]:
    """Write ``scenario.toml``, ``robot.urdf`` (and ``robot_dh.toml``) into ``out_dir``; return their paths
    and the ``run_files`` entry of the run's meta."""
    out_dir.mkdir(parents=True, exist_ok=True)
    data, copies = resolved_tables(scenario, robot)
    paths = []
    for name, source in copies.items():
        target = out_dir / name
        if name.endswith(".py") and target.exists() and source.resolve() != target.resolve() \
                and target.read_bytes() != source.read_bytes():  # a file of the user's own there: kept
            warnings.warn(f"{target} is not the controller's module {source}, and is left as it is: the run folder "
                          "does not run again on its own", RuntimeWarning, stacklevel=2)
            continue
        if source.resolve() != target.resolve():  # a run again from its own folder: already there
            shutil.copyfile(source, out_dir / name)
        paths.append(out_dir / name)
    urdf = out_dir / URDF_FILE
    urdf.write_text(robot.urdf_xml, encoding="utf-8")
    if not scenario.plant.none or scenario.plant_engine == "mujoco":  # the plant's arm beside the controllers'
        # (its changes, or the URDF MuJoCo's importer read)
        (out_dir / PLANT_URDF_FILE).write_text(plant_urdf(robot, scenario.plant), encoding="utf-8")
        paths.append(out_dir / PLANT_URDF_FILE)
    path = out_dir / SCENARIO_FILE
    path.write_text(f"# The scenario of this run, resolved (extends merged, the command line's overrides applied),\n"
                    f"# written by rbfcontrol simulate: `rbfcontrol simulate --scenario {SCENARIO_FILE}` runs it "
                    f"again.\n{dumps(data)}", encoding="utf-8")
    paths = [path, urdf, *paths]
    try:
        with warnings.catch_warnings():  # its unit warnings were the user's file's, said once already
            warnings.simplefilter("ignore", UnitWarning)
            differ = differences(scenario, Scenario.load(path))
    except RbfControlError as err:  # never lose the run over its record: say so, write the rest
        differ = [f"it does not load ({err})"]
    if differ:
        warnings.warn(f"{path} may not reproduce this run: the Scenario was changed after loading "
                      f"({', '.join(differ)} differ from its tables)", RuntimeWarning, stacklevel=2)
    meta = {"scenario": SCENARIO_FILE, "urdf": URDF_FILE, "package_dirs": list(robot.package_dirs),
            **({"plant_urdf": PLANT_URDF_FILE} if PLANT_URDF_FILE in (p.name for p in paths) else {}),
            **({"dh": DH_FILE} if DH_FILE in copies else {}),
            **({"initial_model": MODEL_FILE} if MODEL_FILE in copies else {})}
    return paths, meta


def input_files(scenario: Scenario) -> set[Path]:
    """The files a run reads: its scenario file and the arm's file, if any."""
    files = {Path(scenario.source)}
    files |= {Path(scenario.robot[k]) for k in ("dh", "urdf") if k in scenario.robot}
    files |= {Path(name) for name in (scenario.rbf.weights, scenario.adaptation.theta_file) if name is not None}
    module = _user_module(scenario)
    if module is not None:
        files.add(module)
    return files


def differences(a: Scenario, b: Scenario) -> list[str]:
    """The fields in which two scenarios differ (beyond their source, tables and the arm's file paths)."""
    out = []
    for f in fields(Scenario):
        if f.name in ("source", "raw"):
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "robot":  # (and the ee_frame a run chose, written into its scenario.toml)
            chosen = () if "ee_frame" in x else ("ee_frame",)
            x, y = ({k: v for k, v in r.items() if k not in ("dh", "urdf", *chosen)} for r in (x, y))
        if not _equal(x, y):
            out.append(f.name)
    return out


def _equal(x: Any, y: Any) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return bool(np.array_equal(np.asarray(x), np.asarray(y)))
    if isinstance(x, Mapping) and isinstance(y, Mapping):
        return x.keys() == y.keys() and all(_equal(x[k], y[k]) for k in x)
    if hasattr(x, "__dataclass_fields__") and type(x) is type(y):
        return all(_equal(getattr(x, f.name), getattr(y, f.name)) for f in fields(x))
    if isinstance(x, list | tuple) and isinstance(y, list | tuple):
        return len(x) == len(y) and all(_equal(p, q) for p, q in zip(x, y, strict=True))
    return bool(x == y)


def _plain(value: Any) -> Any:
    """Mappings as dicts (the scenario's tables may be read-only mappings)."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    return value
