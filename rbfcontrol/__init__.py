"""rbfcontrol: adaptive RBF neural-network impedance control of robot arms in the workspace.

The public names (``DHTable``, ``Robot``, ``Scenario``, ``simulate``, ``simulate_batch``, ``Result``,
``dh_to_urdf``, ``RbfControlError``) are importable from here. Heavy parts (Pinocchio, the simulator) load on first
use, and the meshcat viewer only from :mod:`rbfcontrol.viewer`, so ``import rbfcontrol`` is cheap. The
package is laid out by concept (``docs/architecture.md``): ``model`` (arms and their dynamics),
``control`` (networks, laws, controllers, impedance model, wall), ``sim`` (reference, plant, closed
loop), ``scenario`` (the file schema and ``build``), ``app`` (command line, outputs, figures) and
``viewer``.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from ._version import __version__
from .errors import RbfControlError

_LAZY = {
    "DHTable": "model.dh",
    "dh_to_urdf": "model.urdf",
    "Robot": "model.robot",
    "Scenario": "scenario.scenario",
    "simulate": "scenario.simulation",
    "Result": "scenario.simulation",
    "simulate_batch": "scenario.batch",
}
__all__ = ["DHTable", "RbfControlError", "Result", "Robot", "Scenario", "__version__", "dh_to_urdf", "simulate",
           "simulate_batch"]

if TYPE_CHECKING:
    from .model.dh import DHTable
    from .model.robot import Robot
    from .model.urdf import dh_to_urdf
    from .scenario.batch import simulate_batch
    from .scenario.scenario import Scenario
    from .scenario.simulation import Result, simulate


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'rbfcontrol' has no attribute {name!r}")
