"""A controller of one's own for `user_controller.toml` (docs/user-controller.md): a PD in the workspace with
the controllers' model's gravity, eq. (21) with G_x alone,

    F_x = G_x(q) + F_e + K r + k_s sgn(r),

the classic "PD plus gravity compensation". The scenario names it as `class = "gravity_pd:GravityPD"`; the
simulator finds this file beside the scenario, builds `GravityPD(scenario, robot)` and steps it on the reference
path, as it would a built-in controller.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from rbfcontrol.control.controllers import Controller, Measurement
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.scenario import Scenario

FloatArray = npt.NDArray[np.float64]


class GravityPD(Controller):
    """Eq. (21) with the model terms G_x(q) [N] alone (Pinocchio's, on the controllers' model)."""

    name = "gravity-pd"

    def __init__(self, scenario: Scenario, robot: Robot) -> None:
        super().__init__(scenario.gains)  # Λ, K, k_s and the boundary layer of the scenario's [controller]
        self.robot = robot

    def model_terms(self, meas: Measurement, ddx_r: FloatArray, dx_r: FloatArray, out: FloatArray) -> None:
        out[:] = self.robot.workspace_dynamics(meas.q_rad, meas.dq_rad_s)[2]  # G_x [N] at the measured q
