"""The scenario's controller, built: gains, RBF layers (centre and width rules), initial weights."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from .controllers import Controller, ExactController, PDController, RBFAdaptiveController, RBFNetworks
from .errors import ScenarioError, UnknownNameError
from .rbf import GaussianLayer, centres, widths
from .robot import Robot
from .scenario import CONTROLLERS, Scenario

FloatArray = npt.NDArray[np.float64]


def make_controller(scenario: Scenario, kind: str, robot: Robot, q_path: FloatArray, dq_path: FloatArray
                    ) -> Controller:
    """The controller ``kind`` with the scenario's gains and, for ``rbf``, its networks."""
    if kind == "pd":
        return PDController(scenario.gains)
    if kind == "exact":
        return ExactController(scenario.gains)
    if kind != "rbf":
        raise UnknownNameError("controller", kind, CONTROLLERS)
    opt = scenario.rbf
    n = robot.n
    z_path = np.hstack((q_path, dq_path))
    layers = []
    for dim, box, path, given, key in ((n, opt.q_box_rad, q_path, opt.centres_q, "centres_q"),
                                       (2 * n, None, z_path, opt.centres_z, "centres_z")):
        if box is None:  # z = [q; q̇]: q box for the angles, dq box for the rates
            low = np.r_[np.full(n, opt.q_box_rad[0]), np.full(n, opt.dq_box_rad_s[0])]
            high = np.r_[np.full(n, opt.q_box_rad[1]), np.full(n, opt.dq_box_rad_s[1])]
        else:
            low, high = np.full(dim, box[0]), np.full(dim, box[1])
        c = centres(opt.centres, nodes=opt.nodes, low=low, high=high, samples=path, given=given)
        if c.shape[1] != dim:
            raise ScenarioError(f"centres must have {dim} columns, got {c.shape[1]}", source=scenario.source,
                                key=f"controller.rbf.{key}")
        layers.append(GaussianLayer(c, widths(opt.width_rule, c, width=opt.width, factor=opt.width_factor)))
    networks = RBFNetworks(layers[0], layers[1])
    if opt.initial == "fit":  # warm start: least squares to Pinocchio's matrices around the path
        from .fitting import fit, tube_samples

        fit(networks, tube_samples(scenario, robot, opt.fit_samples, seed=scenario.seed, q_path=q_path))
    return RBFAdaptiveController(gains=scenario.gains, adaptation=scenario.adaptation, networks=networks)
