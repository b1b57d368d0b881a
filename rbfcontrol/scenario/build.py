"""``build``: a scenario's objects, ready for the closed loop (scenario → robot, plan, controller, plant,
sensor, timing), the only place where the scenario schema meets the simulator.

:func:`build` returns :class:`Parts`; ``Parts.loop()`` is a :class:`rbfcontrol.sim.loop.ClosedLoop`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..control.controllers import Controller, ExactController, NominalController, PDController, RBFAdaptiveController
from ..control.fitting import fit
from ..control.laws import make_law
from ..control.learned_model import LearnedModel
from ..control.networks import RBFNetworks
from ..control.posture import PostureTask
from ..control.rbf import GaussianLayer, centres, widths
from ..errors import ExcitationRangeError, ScenarioError, UnknownNameError, UnreachableTrajectoryError
from ..model.dh import DHTable
from ..model.robot import MAX_CONDITION, Robot
from ..sim.engine.declaration import Engine
from ..sim.friction import MAX_DAMPING_STEP, friction_step
from ..sim.loop import ClosedLoop, SampledReference, StartState, Timing
from ..sim.overlap import Forked, kernels_loaded, load_loop_kernels
from ..sim.planning import Plan, plan
from ..sim.plant import ForceSensor, PlantLike, contact_step
from ..sim.sampling import tube_samples
from ..sim.trajectories import MultiSine
from .plants import make_plant, plant_robot
from .scenario import Scenario
from .schema import CONTROLLERS, MAX_GRID_NODES
from .stability import check_control_period
from .user_controller import make_user_controller

FloatArray = npt.NDArray[np.float64]
#: How long [s] a run waits for its plan from the forked child before planning itself: a base, and per
#: simulated second (planning costs 0.07-0.2 s per simulated second on the built-in scenarios: a margin of 10×).
PLAN_WAIT_S, PLAN_WAIT_PER_SIM_S = 60.0, 2.0


#: The scenario key that sets each feature of the engine's declaration
#: (:data:`rbfcontrol.sim.engine.declaration.FEATURES`) a run may need beyond it; the arm's features are named by
#: the ``[robot]`` key that names the arm.
ENGINE_FEATURE_KEYS = {"controller": "controller.kind", "law": "controller.law", "integrator": "simulation.integrator",
                       "plant_engine": "plant.engine", "wall": "environment.damping",
                       "theta_projection": "controller.theta_projection"}
_ARM_KEYS = ("preset", "dh", "urdf", "example_robot_data")


def engine_key(scenario: Scenario, engine: Engine) -> Engine:
    """``engine`` with the dotted scenario key of the feature that made it fall back (None where no key of the
    scenario sets it: an object passed in Python, the machine)."""
    if engine.feature in ENGINE_FEATURE_KEYS:
        return engine.with_key(ENGINE_FEATURE_KEYS[engine.feature])
    if engine.feature == "controller_object" and scenario.controller == "python":  # the scenario named the class
        return engine.with_key("controller.class")
    if engine.feature in ("posture", "joints"):
        arm = next((key for key in _ARM_KEYS if key in scenario.robot), None)
        return engine.with_key(f"robot.{arm}" if arm else None)
    return engine


def make_robot(scenario: Scenario) -> Robot:
    """The true plant of the scenario's ``[robot]`` table."""
    spec = scenario.robot
    max_condition = float(spec.get("max_condition", MAX_CONDITION))
    if "preset" in spec:
        return Robot.from_dh(DHTable.from_preset(str(spec["preset"])), max_condition=max_condition)
    if "dh" in spec:
        return Robot.from_dh(DHTable.from_toml(str(spec["dh"])), max_condition=max_condition)
    locked = spec.get("locked_joints")
    ee_frame = str(spec["ee_frame"]) if "ee_frame" in spec else None  # None: the chain's last frame (arm_tree.py)
    if "example_robot_data" in spec:
        return Robot.from_example_robot_data(str(spec["example_robot_data"]), ee_frame, locked_joints=locked,
                                             max_condition=max_condition)
    return Robot.from_urdf(str(spec["urdf"]), ee_frame=ee_frame, locked_joints=locked, max_condition=max_condition)


def plan_run(scenario: Scenario, robot: Robot) -> Plan:
    """The run's :class:`~rbfcontrol.sim.planning.Plan` (start state, joint path), from the scenario's
    reference, wall, impedance model, duration, start mode and IK seed."""
    seed = None
    if "ik_seed_deg" in scenario.robot:
        seed = np.radians(np.asarray(scenario.robot["ik_seed_deg"], dtype=float))
        if seed.shape != (robot.n,):
            raise ScenarioError(f"must hold {robot.n} angles (one per joint of {robot.name!r}), got {seed.size}",
                                source=scenario.source, key="robot.ik_seed_deg")
    rest = scenario.posture.rest_rad
    if rest is not None and rest.shape != (robot.n,):
        raise ScenarioError(f"must hold {robot.n} angles (one per joint of {robot.name!r}), got {rest.size}",
                            source=scenario.source, key="posture.rest_deg")
    try:
        return plan(robot, scenario.trajectory, scenario.wall, scenario.impedance, scenario.duration_s,
                    start=scenario.start, ik_seed_rad=seed, rest_rad=rest)
    except UnreachableTrajectoryError as err:  # an excitation too large: the input to change is its amplitudes
        if not isinstance(scenario.trajectory, MultiSine) or isinstance(err, ExcitationRangeError):
            raise
        raise ExcitationRangeError(f"the multisine is too large for {robot.name!r}: {err}", time_s=err.time_s,
                                   source=scenario.source, key="trajectory.amplitudes") from err


def _plan_beside_kernels(scenario: Scenario, robot: Robot) -> Plan:
    """:func:`plan_run`; in a process that has not loaded the loop's kernels yet, in a forked child while this
    process loads them (:mod:`rbfcontrol.sim.overlap`: the same plan, in the time of the longer of the two)."""
    if kernels_loaded():
        return plan_run(scenario, robot)
    timeout_s = PLAN_WAIT_S + PLAN_WAIT_PER_SIM_S * scenario.duration_s
    with Forked(lambda: plan_run(scenario, robot), timeout_s) as aside:
        load_loop_kernels()
        answer = aside.result()
    return answer[0] if answer is not None else plan_run(scenario, robot)


def make_controller(scenario: Scenario, kind: str, robot: Robot, run_plan: Plan) -> Controller:
    """The controller ``kind`` with the scenario's gains and, for ``rbf``, its networks (:func:`make_networks`)
    and adaptive law (``controller.law``)."""
    if kind == "pd":
        return PDController(scenario.gains)
    if kind == "exact":
        return ExactController(scenario.gains)
    if kind == "nominal":
        return NominalController(scenario.gains)
    if kind == "python":
        if scenario.python_class is None:
            raise ScenarioError("the controller 'python' needs the scenario's class = \"module:Class\"",
                                source=scenario.source, key="controller.class")
        return make_user_controller(scenario.python_class, scenario, robot)
    if kind == "parametric":
        from ..control.parametric import ParametricController

        a = scenario.adaptation
        start = None
        if a.theta_file is not None:
            from ..control.parameter_file import LearnedParameters

            where = f"{scenario.source}: controller.theta_file"
            start = LearnedParameters.load(a.theta_file, source=f"{where} ({a.theta_file})")
            start.check_fits(robot, source=where)
        return ParametricController(scenario.gains, robot, a.gamma_theta, a.theta_initial, start=start,
                                    friction=a.theta_friction, friction_velocity_rad_s=a.theta_friction_velocity_rad_s,
                                    law=scenario.law, prediction=scenario.prediction, projection=a.theta_projection,
                                    base=a.theta_base)
    if kind != "rbf":
        raise UnknownNameError("controller", kind, CONTROLLERS)
    networks = make_networks(scenario, robot, run_plan)
    return RBFAdaptiveController(gains=scenario.gains, adaptation=scenario.adaptation, networks=networks,
                                 law=make_law(scenario.law, networks, scenario.prediction))


def make_networks(scenario: Scenario, robot: Robot, run_plan: Plan) -> RBFNetworks:
    """The rbf controller's networks: the layers by the centre and width rules (centres from the planned
    path for ``path`` and ``path_grid``), the initial weights zero, a least-squares warm start
    (``initial = "fit"``), or layers and weights from a learned model file (``initial = "file"``)."""
    opt = scenario.rbf
    n = robot.n
    if opt.initial == "file" and opt.weights is not None:
        model = LearnedModel.load(opt.weights, source=f"{scenario.source}: controller.rbf.weights ({opt.weights})")
        model.check_fits(robot.name, n, robot.ee_frame, source=f"{scenario.source}: controller.rbf.weights")
        return model.networks
    q_path, dq_path = run_plan.q_path_rad, run_plan.dq_path_rad_s
    z_path = np.hstack((q_path, dq_path))
    c_on_z = opt.c_form == "z"
    specs = [(n, opt.nodes, False, q_path, opt.centres_q, "centres_q"),
             (2 * n if c_on_z else n, opt.nodes if c_on_z else opt.c_nodes, c_on_z, z_path if c_on_z else q_path,
              opt.centres_z, "centres_z")]
    layers = []
    for dim, nodes, on_z, path, given, key in specs:
        grid_nodes = nodes**dim
        if opt.centres in ("grid", "path_grid") and grid_nodes > MAX_GRID_NODES:
            raise ScenarioError(f"a grid of {nodes} per input on {dim} inputs is {grid_nodes:,} nodes; at most "
                                f"{MAX_GRID_NODES:,}: use 'path' centres", source=scenario.source,
                                key="controller.rbf.nodes" if nodes == opt.nodes else "controller.rbf.c_nodes")
        low, high = np.full(n, opt.q_box_rad[0]), np.full(n, opt.q_box_rad[1])
        if on_z:  # z = [q; q̇]: q box for the angles, dq box for the rates
            low = np.r_[low, np.full(n, opt.dq_box_rad_s[0])]
            high = np.r_[high, np.full(n, opt.dq_box_rad_s[1])]
        c = centres(opt.centres, nodes=nodes, low=low, high=high, samples=path, given=given, margin=opt.box_margin,
                    nodes_key="controller.rbf.c_nodes" if key == "centres_z" and not c_on_z else "controller.rbf.nodes")
        if c.shape[1] != dim:
            raise ScenarioError(f"centres must have {dim} columns, got {c.shape[1]}", source=scenario.source,
                                key=f"controller.rbf.{key}")
        layers.append(GaussianLayer(c, widths(opt.width_rule, c, width=opt.width, factor=opt.width_factor)))
    networks = RBFNetworks(layers[0], layers[1], c_form=opt.c_form)
    if opt.initial == "fit":  # warm start: least squares to Pinocchio's matrices around the path
        fit(networks, tube_samples(robot, run_plan, opt.fit_samples, seed=scenario.seed))
    return networks


def plant_substeps(scenario: Scenario, robot: Robot, q_path: FloatArray) -> int:
    """Plant steps per control period: ``simulation.substeps``, or with 'auto' the fewest that the wall's
    stiffness (:func:`rbfcontrol.sim.plant.contact_step`) and the joints' friction
    (:func:`rbfcontrol.sim.friction.friction_step`) need. An explicit count that is too coarse is refused before the
    run, with the count it would need."""
    bounds = []
    need = contact_step(robot, scenario.wall, q_path)
    if need is not None:
        wall_k = scenario.wall.stiffness_n_m if scenario.wall is not None else 0.0
        bounds.append((need.h_max_s, f"the wall (K_e = {wall_k:g} N/m against a tip mass of {need.tip_mass_kg:.3g} "
                                     f"kg, ω = {need.omega_rad_s:.3g} rad/s)"))
    h_friction = friction_step(robot, scenario.friction, q_path, scenario.integrator)
    if h_friction is not None:
        bounds.append((h_friction, "the joints' friction (its steepest slope against the arm's inertia, "
                                   f"{MAX_DAMPING_STEP[scenario.integrator] / h_friction:.3g} 1/s)"))
    if not bounds:
        return scenario.substeps or 1
    h_max, why = min(bounds)
    needed = max(1, math.ceil(scenario.dt_s / h_max - 1e-9))
    if scenario.substeps is None:
        return needed
    if scenario.substeps < needed:
        raise ScenarioError(
            f"{scenario.substeps} plant step(s) per period give h = {scenario.dt_s / scenario.substeps:.3g} s, "
            f"but {why} needs h <= {h_max:.3g} s: use substeps >= {needed} or 'auto'",
            source=scenario.source, key="simulation.substeps")
    return scenario.substeps


@dataclass
class Parts:
    """The closed loop's parts for one scenario (``build``): plain objects, each usable alone."""

    scenario: Scenario
    robot: Robot
    plan: Plan
    controller: Controller
    plant: PlantLike
    sensor: ForceSensor
    timing: Timing
    reference: SampledReference
    posture: PostureTask | None = None

    @property
    def truth(self) -> Robot:
        """The plant's arm ("true" everywhere: the log's matrices, the held-out states, exact's model): the plant's
        own, or the controllers' model for a stand-in plant without one."""
        arm = getattr(self.plant, "robot", None)
        return arm if isinstance(arm, Robot) else self.robot

    def loop(self, *, log_true_matrices: bool = True, fused: bool = True) -> ClosedLoop:
        """The :class:`~rbfcontrol.sim.loop.ClosedLoop` of these parts (``fused``:
        :mod:`rbfcontrol.sim.engine.fused_period`)."""
        sc, p = self.scenario, self.plan
        return ClosedLoop(self.robot, self.controller, sc.impedance, sc.wall, self.reference, self.plant,
                          self.sensor, self.timing, StartState(p.q0_rad, p.dq0_rad_s, p.x_d0_m, p.dx_d0_m_s),
                          payload=sc.payload, posture=self.posture, log_true_matrices=log_true_matrices, fused=fused,
                          drives=sc.drives, encoders=sc.encoders)


def build(scenario: Scenario, controller: str | Controller | None = None, *, plant: PlantLike | None = None,
          native: bool = True) -> Parts:
    """The parts of ``scenario``'s closed loop: the arm, the plan (refused if the path is infeasible), the
    controller (``controller`` overrides the scenario's: a name or an instance), the plant (RK4 or Euler on
    the arm, the compiled plant where it applies and ``native``, or the given stand-in), the force sensor and the
    timing."""
    robot = make_robot(scenario)
    truth = plant_robot(scenario, robot)
    run_plan = _plan_beside_kernels(scenario, robot)
    substeps = plant_substeps(scenario, truth, run_plan.q_path_rad)  # the wall against the plant's own tip mass
    check_control_period(scenario, robot, run_plan.q_path_rad)  # a period that cannot be stable is refused here
    if isinstance(controller, Controller):
        ctrl = controller
    else:
        ctrl = make_controller(scenario, controller or scenario.controller, robot, run_plan)
    return assemble(scenario, robot, run_plan, substeps, ctrl, plant=plant, native=native, truth=truth)


def assemble(scenario: Scenario, robot: Robot, run_plan: Plan, substeps: int, controller: Controller, *,
             plant: PlantLike | None = None, native: bool = True, reference: SampledReference | None = None,
             truth: Robot | None = None) -> Parts:
    """The parts of ``scenario``'s loop from its arm, plan, plant steps per period and controller, made already
    (by :func:`build`, or once for many runs: :mod:`rbfcontrol.scenario.batch`, which passes the sampled reference
    its runs share); ``truth``: the plant's arm (default :func:`plant_robot` of ``robot``)."""
    if plant is None and truth is None:
        truth = plant_robot(scenario, robot)
    timing = Timing(dt_s=scenario.dt_s, steps=round(scenario.duration_s / scenario.dt_s), substeps=substeps)
    posture = None
    if robot.n > 3 and run_plan.rest_rad is not None and run_plan.rest_inertia_kg_m2 is not None:
        opt = scenario.posture
        posture = PostureTask(run_plan.rest_rad, run_plan.rest_inertia_kg_m2, opt.stiffness_1_s2, opt.damping_1_s,
                              opt.gravity_compensation)
    if plant is None:
        plant = make_plant(scenario, truth or robot, robot, native=native)
    return Parts(scenario=scenario, robot=robot, plan=run_plan, controller=controller, plant=plant,
                 sensor=ForceSensor(scenario.sensor, scenario.seed), timing=timing,
                 reference=reference if reference is not None else SampledReference.of(scenario.trajectory, timing),
                 posture=posture)
