"""rbfcontrol: adaptive RBF neural-network impedance control of robot arms in the workspace.

The public names (DESIGN.md) are importable from here. Heavy parts (Pinocchio, the simulator) load on
first use, and the meshcat viewer only from :mod:`rbfcontrol.viewer`, so ``import rbfcontrol`` is cheap.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

from .errors import RbfControlError

__version__ = "0.1.0"

_LAZY = {
    "DHTable": "dh",
    "dh_to_urdf": "urdf",
    "Robot": "robot",
    "Scenario": "scenario",
    "simulate": "simulation",
    "Result": "simulation",
}
__all__ = ["DHTable", "RbfControlError", "Result", "Robot", "Scenario", "__version__", "dh_to_urdf", "simulate"]

if TYPE_CHECKING:
    from .dh import DHTable
    from .robot import Robot
    from .scenario import Scenario
    from .simulation import Result, simulate
    from .urdf import dh_to_urdf


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'rbfcontrol' has no attribute {name!r}")
