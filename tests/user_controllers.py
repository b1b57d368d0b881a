"""Controllers of one's own for the tests of ``[controller] kind = "python"`` (tests/test_user_controller.py),
importable from ``sys.path`` (pytest puts tests/ on it)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rbfcontrol.control.controllers import Controller, Measurement
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.scenario import Scenario

FloatArray = npt.NDArray[np.float64]


class GravityOnly(Controller):
    """Eq. (21) with the controllers' model's G_x alone, no ``name`` of its own (so it is named by its class)."""

    def __init__(self, scenario: Scenario, robot: Robot) -> None:
        super().__init__(scenario.gains)
        self.robot = robot

    def model_terms(self, meas: Measurement, ddx_r: FloatArray, dx_r: FloatArray, out: FloatArray) -> None:
        out[:] = self.robot.workspace_dynamics(meas.q_rad, meas.dq_rad_s)[2]


class NotAController:
    """Has a constructor of the right shape, but is no force law."""

    def __init__(self, scenario: Scenario, robot: Robot) -> None:
        self.scenario, self.robot = scenario, robot


def refuses(scenario: Scenario, robot: Robot) -> Controller:
    """A factory that refuses the arm, as a user's might."""
    raise ValueError(f"this controller is for 7-joint arms, not {robot.n}")
