"""A controller of one's own, named in the scenario file: ``[controller] kind = "python"`` with
``class = "module:Class"`` (docs/user-controller.md).

- **Where the module is found.** First relative to the scenario file's folder (a dotted name as a path of
  folders to a Python file of the last part's name, or to a package folder), then on ``sys.path``. Sweep and
  Dask workers build their runs from the same scenario files, so they import it the same way.
- **The interface.** ``Class(scenario, robot)`` (the :class:`~rbfcontrol.scenario.scenario.Scenario` and the
  controllers' model, a :class:`~rbfcontrol.model.robot.Robot`) returns a task-space force law: an instance of
  :class:`rbfcontrol.control.controllers.Controller` (subclass it; override ``model_terms``, or ``force`` and
  ``advance``). Any callable returning one will do.
- **Refused before the run**, naming ``controller.class``: a spec not of the form ``module:Class``, a module
  that does not import (with the import's own message), a name the module lacks, and an object that is not
  such a controller.
- **How it runs.** On the reference path (the engine's declaration does not know the class; ``run.json`` and
  ``Result.meta["engine"]`` say so), named by its class's own ``name`` or else by the class's name. A run
  folder keeps a copy of a single-file module found beside the scenario, so that it runs again from there.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import re
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from ..control.controllers import Controller
from ..errors import ScenarioError
from ..model.robot import Robot

KEY = "controller.class"
_SPEC = re.compile(r"^([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*):([A-Za-z_]\w*(?:\.[A-Za-z_]\w*)*)$")


def check_spec(value: Any, source: str) -> str:
    """``module:Class`` as given, or the error naming the key."""
    if not isinstance(value, str) or not _SPEC.match(value):
        raise ScenarioError(f"must be 'module:Class' (a module's dotted name, a colon, a name in it), got "
                            f"{value!r}", source=source, key=KEY)
    return value


def module_file(module: str, folder: Path | None) -> Path | None:
    """The file of the dotted ``module`` under ``folder`` (the module's file, or its package's initialiser), or
    None."""
    if folder is None:
        return None
    base = folder.joinpath(*module.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


def _import(module: str, folder: Path | None, source: str) -> ModuleType:
    path = module_file(module, folder)
    try:
        if path is None:
            return importlib.import_module(module)
        # a private name per file: two scenarios' modules of one name, in two folders, stay apart
        name = f"_rbfcontrol_user_{hashlib.sha1(str(path.resolve()).encode()).hexdigest()[:10]}_{module}"
        if name in sys.modules:
            return sys.modules[name]
        spec = importlib.util.spec_from_file_location(name, path)
        assert spec is not None and spec.loader is not None
        loaded = importlib.util.module_from_spec(spec)
        sys.modules[name] = loaded
        added = str(path.parent) not in sys.path  # the module's own imports of its neighbours
        if added:
            sys.path.insert(0, str(path.parent))
        try:
            spec.loader.exec_module(loaded)
        except BaseException:
            del sys.modules[name]
            raise
        finally:
            if added:
                sys.path.remove(str(path.parent))
        return loaded
    except Exception as err:  # any error of the user's module is this input's error
        where = f" ({path})" if path is not None else " (not beside the scenario file; looked up on sys.path)"
        raise ScenarioError(f"module {module!r}{where} does not import: {type(err).__name__}: {err}", source=source,
                            key=KEY) from err


def make_user_controller(spec: str, scenario: Any, robot: Robot) -> Controller:
    """The controller ``spec`` names (module docstring), built for ``scenario`` on ``robot``."""
    source = scenario.source
    module_name, _, attribute = check_spec(spec, source).partition(":")
    origin = Path(source)
    module = _import(module_name, origin.parent if origin.is_file() else None, source)
    target: Any = module
    for part in attribute.split("."):
        if not hasattr(target, part):
            raise ScenarioError(f"module {module_name!r} has no {attribute!r}", source=source, key=KEY)
        target = getattr(target, part)
    if not callable(target):
        raise ScenarioError(f"{spec} is a {type(target).__name__}, not a class", source=source, key=KEY)
    try:
        controller = target(scenario, robot)
    except Exception as err:  # the user's constructor refusing this scenario or arm
        raise ScenarioError(f"{spec}(scenario, robot) failed: {type(err).__name__}: {err}", source=source,
                            key=KEY) from err
    if not isinstance(controller, Controller):
        raise ScenarioError(f"{spec}(scenario, robot) gave a {type(controller).__name__}, not a task-space force "
                            "law (a subclass of rbfcontrol.control.controllers.Controller)", source=source, key=KEY)
    if "name" not in _own_attributes(type(controller)):  # the base's "pd" would misname it
        controller.name = type(controller).__name__
    return controller


def _own_attributes(cls: type) -> set[str]:
    """The attribute names ``cls`` and its bases below :class:`Controller` define."""
    names: set[str] = set()
    for klass in cls.__mro__:
        if klass is Controller:
            break
        names |= set(vars(klass))
    return names
