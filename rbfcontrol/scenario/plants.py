"""The plant a scenario names: its arm (the controllers' model with the ``[plant]`` changes) and its engine,
Pinocchio's (:class:`rbfcontrol.sim.plant.Plant`) or MuJoCo's (:mod:`rbfcontrol.sim.mujoco_plant`), with the
refusals of the combinations that do not go together."""

from __future__ import annotations

from ..errors import ScenarioError
from ..model.robot import Robot
from ..sim.plant import INTEGRATORS, Plant, PlantLike
from ..sim.plant_arm import plant_arm, plant_urdf
from . import plant_table
from .scenario import Scenario


def make_plant(scenario: Scenario, truth: Robot, robot: Robot, *, native: bool = True) -> PlantLike:
    """The plant of ``scenario`` on the plant's arm ``truth``: Pinocchio's (:class:`~rbfcontrol.sim.plant.Plant`) or
    MuJoCo's (``plant.engine``: :class:`~rbfcontrol.sim.mujoco_plant.MujocoPlant`, from the plant's URDF, the
    controllers' arm ``robot`` with the ``[plant]`` changes)."""
    if scenario.plant_engine == "pinocchio":
        if scenario.wall is not None and scenario.wall.contact == "mujoco":
            raise ScenarioError("MuJoCo's contact needs MuJoCo's plant: plant.engine = 'mujoco', or contact = "
                                "'spring'", source=scenario.source, key="environment.contact")
        if scenario.integrator not in INTEGRATORS:
            raise ScenarioError(f"{scenario.integrator!r} is MuJoCo's integrator: plant.engine = 'mujoco', or "
                                f"integrator = {' or '.join(map(repr, INTEGRATORS))}", source=scenario.source,
                                key="simulation.integrator")
        return Plant(truth, scenario.wall, scenario.integrator, native=native, friction=scenario.friction)
    from ..sim.mujoco_plant import MUJOCO_INTEGRATORS, MujocoPlant

    if scenario.payload is not None:
        raise ScenarioError("a payload changes the plant's model mid-run, which the MuJoCo plant does not follow: "
                            "engine = 'pinocchio'", source=scenario.source, key="plant.engine")
    if scenario.integrator not in MUJOCO_INTEGRATORS:
        raise ScenarioError(f"the MuJoCo plant steps {' or '.join(map(repr, MUJOCO_INTEGRATORS))}, not "
                            f"{scenario.integrator!r}", source=scenario.source, key="simulation.integrator")
    urdf = plant_urdf(robot, scenario.plant)
    if scenario.wall is not None and scenario.wall.contact == "mujoco":
        from ..sim.mujoco_contact import MujocoContactPlant

        return MujocoContactPlant(truth, urdf, scenario.wall, scenario.friction, scenario.integrator, native=native)
    return MujocoPlant(truth, urdf, scenario.wall, scenario.friction, scenario.integrator, native=native)


def plant_robot(scenario: Scenario, robot: Robot) -> Robot:
    """The plant's arm (:func:`rbfcontrol.sim.plant_arm.plant_arm`): ``robot``, the controllers' model, with the
    scenario's ``[plant]`` changes; a copy of it where a payload will change the plant mid-run, so that only the
    plant (and exact, the oracle) carries it."""
    plant_table.check_arm(scenario.plant, scenario.friction, scenario.drives, robot.n, scenario.source,
                          scenario.encoders)
    return plant_arm(robot, scenario.plant, copy=scenario.payload is not None)
