"""The joint-torque controller (rbfcontrol/control/torque.py) outside the simulator: stepped by hand against a
plant object of its own arm, with no loop object, it gives the closed loop's run (the reference path's, which
steps the same controller) to the last bits; and the example that steps it on the wall clock runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest

from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.control.laws import PredictionGains, RLSLaw
from rbfcontrol.control.torque import JointMeasurement, TaskSpaceTorque, law_gap
from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.plant import Plant

DURATION_S = 0.3  #: [s] 300 periods, past the first contact's transient
#: [m], [rad]: the hand-driven run against the simulator's; the same arithmetic in the same order, so the
#: bound is round-off (the measured difference is 0)
SAME_TOL = 1e-12


@pytest.mark.parametrize(("scenario", "controller"), [("paper", "rbf"), ("paper", "exact"), ("ur5-wall", "rbf")])
def test_the_controller_stepped_by_hand_against_its_own_plant_is_the_simulators_run(scenario: str,
                                                                                     controller: str) -> None:
    sc = Scenario.load(scenario).with_overrides(controller=controller, duration_s=DURATION_S)
    parts = build(sc)
    p, dt = parts.plan, sc.dt_s
    ctrl = TaskSpaceTorque(parts.robot, parts.controller, sc.impedance, parts.reference, dt, p.x_d0_m, p.dx_d0_m_s,
                           posture=parts.posture)
    arm = make_robot(sc)
    plant = Plant(arm, sc.wall, sc.integrator)
    q, dq = p.q0_rad.copy(), p.dq0_rad_s.copy()
    xs, qs, taus = [], [], []
    for k in range(parts.timing.steps):
        x_tip = arm.position(q)
        f_e = sc.wall.force(x_tip) if sc.wall is not None else np.zeros(3)
        tau = ctrl.step(JointMeasurement(t_s=k * dt, q_rad=q, dq_rad_s=dq, f_e_n=f_e))
        xs.append(ctrl.x.copy())
        qs.append(q.copy())
        taus.append(tau.copy())
        for _ in range(parts.timing.substeps):
            q, dq = plant.step(q, dq, tau, dt / parts.timing.substeps)
    assert ctrl.k == parts.timing.steps
    run = simulate(sc, engine="reference")
    np.testing.assert_allclose(np.array(xs), run.log["x"], rtol=0.0, atol=SAME_TOL)
    np.testing.assert_allclose(np.array(qs), run.log["q"], rtol=0.0, atol=SAME_TOL)
    np.testing.assert_allclose(np.array(taus), run.log["tau"], rtol=0.0, atol=1e-9 * np.abs(run.log["tau"]).max())


def test_a_step_advances_the_impedance_state_and_the_weights_by_one_period() -> None:
    sc = Scenario.load("paper").with_overrides(duration_s=DURATION_S)
    parts = build(sc)
    p = parts.plan
    ctrl = TaskSpaceTorque(parts.robot, parts.controller, sc.impedance, parts.reference, sc.dt_s, p.x_d0_m,
                           p.dx_d0_m_s)
    weights = parts.controller.networks.flat.copy()  # type: ignore[attr-defined]
    eps = ctrl.eps.copy()
    f_e = np.array([5.0, 0.0, 0.0])  # [N]
    ctrl.step(JointMeasurement(t_s=0.0, q_rad=p.q0_rad, dq_rad_s=p.dq0_rad_s, f_e_n=f_e))
    np.testing.assert_allclose(ctrl.eps, ctrl.phi @ eps + np.outer(ctrl.gam, f_e), rtol=1e-14, atol=1e-15)
    assert ctrl.k == 1 and not np.array_equal(parts.controller.networks.flat, weights)  # type: ignore[attr-defined]


def _paper_controller(compiled: bool, duration_s: float = DURATION_S, **overrides: object
                      ) -> tuple[TaskSpaceTorque, object]:
    sc = Scenario.load("paper").with_overrides(duration_s=duration_s, **overrides)  # type: ignore[arg-type]
    parts = build(sc)
    p = parts.plan
    ctrl = TaskSpaceTorque(parts.robot, parts.controller, sc.impedance, parts.reference, sc.dt_s, p.x_d0_m,
                           p.dx_d0_m_s, compiled=compiled)
    return ctrl, parts


def _closed_loop_by_hand(ctrl: TaskSpaceTorque, parts: object) -> tuple[np.ndarray, np.ndarray]:
    """Step ``ctrl`` against a plant of its own arm for the run; (τ per step, x per step)."""
    sc = Scenario.load("paper")
    arm = make_robot(sc)
    plant = Plant(arm, sc.wall, sc.integrator)
    p = parts.plan  # type: ignore[attr-defined]
    q, dq = p.q0_rad.copy(), p.dq0_rad_s.copy()
    taus, xs = [], []
    for k in range(parts.timing.steps):  # type: ignore[attr-defined]
        f_e = sc.wall.force(arm.position(q)) if sc.wall is not None else np.zeros(3)
        tau = ctrl.step(JointMeasurement(t_s=k * sc.dt_s, q_rad=q, dq_rad_s=dq, f_e_n=f_e))
        taus.append(tau.copy())
        xs.append(ctrl.x.copy())
        q, dq = plant.step(q, dq, tau, sc.dt_s)
    return np.array(taus), np.array(xs)


def test_the_compiled_step_equals_the_reference_step() -> None:
    """The compiled step (one kernel call) against the reference step (the same kernels from Python) over 300
    periods of the paper's contact: J q̇ and Jᵀ F_x are plain sums in one and BLAS products in the other, so the
    bound is round-off, carried through the loop (the paper's run moves 6e-15 m under last-bit nudges of its
    inputs, tests/last_bits.py)."""
    fast, fast_parts = _paper_controller(True)
    slow, slow_parts = _paper_controller(False)
    assert fast.compiled and not slow.compiled
    tau_fast, x_fast = _closed_loop_by_hand(fast, fast_parts)
    tau_slow, x_slow = _closed_loop_by_hand(slow, slow_parts)
    np.testing.assert_allclose(x_fast, x_slow, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(tau_fast, tau_slow, rtol=0.0, atol=1e-9 * np.abs(tau_slow).max())
    np.testing.assert_allclose(fast_parts.controller.networks.flat,  # type: ignore[attr-defined]
                               slow_parts.controller.networks.flat, rtol=1e-10, atol=1e-14)  # type: ignore[attr-defined]
    np.testing.assert_allclose(fast.eps, slow.eps, rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize("law", ["a controller class of ones own", "a law class of ones own"])
def test_a_law_the_compiled_step_lacks_takes_the_reference_step(law: str) -> None:
    ctrl, parts = _paper_controller(True)
    rbf = parts.controller  # type: ignore[attr-defined]
    p, sc = parts.plan, Scenario.load("paper")  # type: ignore[attr-defined]
    if law == "a controller class of ones own":
        class Mine(RBFAdaptiveController):
            pass

        force_law: RBFAdaptiveController = Mine(rbf.gains, rbf.adaptation, rbf.networks)
        feature = "controller_object"
    else:
        class MyLaw(RLSLaw):  # its own observe, which the compiled step would not run
            pass

        force_law = RBFAdaptiveController(rbf.gains, rbf.adaptation, rbf.networks,
                                          MyLaw(rbf.networks, PredictionGains(rls_gain=0.5)))
        feature = "law"
    ctrl = TaskSpaceTorque(parts.robot, force_law, sc.impedance, parts.reference, sc.dt_s,  # type: ignore[attr-defined]
                           p.x_d0_m, p.dx_d0_m_s)
    assert not ctrl.compiled and ctrl.layout is None
    gap = law_gap(ctrl.law)
    assert gap is not None and gap[0] == feature


#: (scenario, controller, overrides): every law and option of the compiled step, against the reference step
COMPILED_LAWS = [("paper", "rbf", {}), ("paper", "pd", {}), ("paper", "exact", {}),
                 ("paper", "rbf", {"controller.sigma": 0.5, "controller.projection": 5.0}),
                 ("paper", "rbf", {"controller.dead_zone": 0.01}), ("ur5-wall", "rbf", {}),
                 ("ur5-wall", "exact", {}), ("panda-wall", "pd", {}),
                 ("paper", "rbf", {"controller.law": "composite", "controller.composite": 20.0}),
                 ("excite", "rbf", {"controller.rls_every": 3, "controller.forgetting": 0.999}),
                 ("ur5-wall", "rbf", {"controller.law": "rls", "controller.rls_gain": 0.5})]


@pytest.mark.parametrize(("name", "controller", "overrides"), COMPILED_LAWS)
def test_the_compiled_step_of_every_law_equals_the_reference_step(name: str, controller: str,
                                                                  overrides: dict[str, object]) -> None:
    """Stepped by hand against a plant of their own arm, 300 periods: the compiled step (one kernel call; exact and
    the posture task with D, C, G, J̇ from Pinocchio's Python API) and the reference step (the same kernels from
    Python, the posture torque in NumPy) give the same x to round-off carried through the loop."""
    runs = []
    for compiled in (True, False):
        sc = apply_overrides(Scenario.load(name), {"simulation.duration": DURATION_S, **overrides})
        sc = sc.with_overrides(controller=controller)
        parts = build(sc)
        p = parts.plan
        ctrl = TaskSpaceTorque(parts.robot, parts.controller, sc.impedance, parts.reference, sc.dt_s, p.x_d0_m,
                               p.dx_d0_m_s, posture=parts.posture, compiled=compiled)
        assert ctrl.compiled == compiled
        arm = make_robot(sc)
        plant = Plant(arm, sc.wall, sc.integrator)
        q, dq = p.q0_rad.copy(), p.dq0_rad_s.copy()
        xs, taus = [], []
        for k in range(parts.timing.steps):
            f_e = sc.wall.force(arm.position(q)) if sc.wall is not None else np.zeros(3)
            tau = ctrl.step(JointMeasurement(t_s=k * sc.dt_s, q_rad=q, dq_rad_s=dq, f_e_n=f_e))
            xs.append(ctrl.x.copy())
            taus.append(tau.copy())
            for _ in range(parts.timing.substeps):
                q, dq = plant.step(q, dq, tau, sc.dt_s / parts.timing.substeps)
        networks = getattr(parts.controller, "networks", None)
        runs.append((np.array(xs), np.array(taus), None if networks is None else networks.flat.copy()))
    (x_fast, tau_fast, w_fast), (x_slow, tau_slow, w_slow) = runs
    np.testing.assert_allclose(x_fast, x_slow, rtol=0.0, atol=1e-10)
    np.testing.assert_allclose(tau_fast, tau_slow, rtol=0.0, atol=1e-7 * np.abs(tau_slow).max())
    if w_slow is not None:  # the weights learned the same, and learned (excite: by rls alone, eq. 23's gains 0)
        assert np.abs(w_slow).max() > 1e-3
        np.testing.assert_allclose(w_fast, w_slow, rtol=0.0, atol=1e-9 * np.abs(w_slow).max())


def allocations_of_compiled_steps(steps: int = 1000, warm_up: int = 2500) -> dict[str, object]:
    """Python's allocator traced over ``steps`` compiled steps given J and x, after ``warm_up`` untraced ones: the
    largest transient allocation of a step [B], what is left allocated after them [B], and whether τ was the same
    buffer every time. (The warm-up fills CPython's free list of 20-item tuples, the call's argument tuple, which
    keeps up to 2000 of them: traced from the first step they read as 0.2 kB a step left behind, a leak that
    stops at 2000 steps.)"""
    ctrl, parts = _paper_controller(True, duration_s=(warm_up + steps + 10) * 1e-3)
    p = parts.plan  # type: ignore[attr-defined]
    jac, x = ctrl._kinematics(p.q0_rad)
    meas = JointMeasurement(0.0, p.q0_rad.copy(), p.dq0_rad_s.copy(), np.array([1.0, 0.0, 0.0]), jac.copy(), x.copy())
    first = ctrl.step(meas)
    for _ in range(warm_up):
        ctrl.step(meas)
    transient = np.zeros(steps, dtype=np.int64)  # (made before: a list's growth would be traced)
    same = True
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        for i in range(steps):
            tracemalloc.reset_peak()
            current = tracemalloc.get_traced_memory()[0]
            out = ctrl.step(meas)
            transient[i] = tracemalloc.get_traced_memory()[1] - current
            same = same and out is first
        left = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    return {"transient_max_b": int(transient.max()), "left_b": int(left), "same_buffer": same,
            "finite": bool(np.all(np.isfinite(first)))}


def test_a_compiled_step_allocates_no_array() -> None:
    """In a process whose kernels come from the library as a user's do (the suite checks every call's argument
    types, which allocates), a step's only allocations are the call's argument tuple and a few Python numbers:
    0.36 kB at most, measured, where the reference step (its arrays, its Measurement) takes about 1.3 kB. The
    bound, 0.5 kB, is passed by a single extra 3-vector (its object and data, ~140 B). τ is the same buffer every
    step, and nothing is left allocated after 1000 steps."""
    code = ("import json, runpy, sys; ns = runpy.run_path(sys.argv[1]); "
            "print(json.dumps(ns['allocations_of_compiled_steps']()))")
    env = {**os.environ, "RBFCONTROL_KERNELS": "aot"}
    done = subprocess.run([sys.executable, "-c", code, __file__], capture_output=True, text=True, env=env,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["same_buffer"] and found["finite"], found
    assert found["transient_max_b"] < 512, found
    assert found["left_b"] < 512, found


class JointPDWithGravity:
    """A user's joint-space controller, as one would write it: τ = K_p (q* − q) − K_d q̇ + g(q), with g from
    Pinocchio on the controller's own model. No impedance model, no x_d."""

    def __init__(self, robot: object, target_rad: np.ndarray, kp: float = 400.0, kd: float = 40.0) -> None:
        self.robot, self.target, self.kp, self.kd = robot, target_rad, kp, kd
        self.tau = np.zeros(len(target_rad))

    def step(self, meas: JointMeasurement) -> np.ndarray:
        import pinocchio as pin

        r = self.robot
        gravity = pin.computeGeneralizedGravity(r.model, r.data, meas.q_rad)  # type: ignore[attr-defined]
        self.tau = self.kp * (self.target - meas.q_rad) - self.kd * meas.dq_rad_s + gravity
        return self.tau


def test_the_loop_steps_a_joint_space_controller_to_its_analytic_steady_state() -> None:
    """A joint-torque controller that is no task-space law runs in the closed loop as it is (the reference path,
    saying why): with gravity compensated on the plant's own model, PD's only equilibrium is the target, which
    the arm reaches (critically damped, ω ≈ 20 rad/s: e^(-20·3) of the start's 0.2 rad after 3 s), in free
    space; the log's τ is the controller's, and its x_d and F_x, which it has not, are NaN."""
    from rbfcontrol.sim.loop import ClosedLoop, StartState, Timing
    from rbfcontrol.sim.plant import ForceSensor, SensorFaults

    sc = Scenario.load("paper").with_overrides(duration_s=3.0)
    parts = build(sc)
    robot, p = parts.robot, parts.plan
    target = p.q0_rad + np.array([0.2, -0.15, 0.1])  # [rad]
    ctrl = JointPDWithGravity(robot, target)
    timing = Timing(dt_s=sc.dt_s, steps=3000)
    loop = ClosedLoop(robot, ctrl, sc.impedance, None, parts.reference, Plant(robot, None),
                      ForceSensor(SensorFaults()), timing, StartState(p.q0_rad, np.zeros(3), p.x_d0_m, p.dx_d0_m_s))
    assert loop.engine.path == "reference" and loop.engine.feature == "controller_object"
    run = loop.run()
    assert run.stopped is None
    np.testing.assert_allclose(run.log["q"][-1], target, rtol=0.0, atol=1e-6)
    np.testing.assert_allclose(run.log["dq"][-1], 0.0, atol=1e-5)
    np.testing.assert_allclose(run.log["tau"][-1], ctrl.tau, rtol=0.0, atol=0.0)  # the last step's τ, as logged
    assert np.isnan(run.log["x_d"]).all() and np.isnan(run.log["F_x"]).all()
    # at rest on the target, τ is the gravity torque alone
    import pinocchio as pin

    np.testing.assert_allclose(run.log["tau"][-1], pin.computeGeneralizedGravity(robot.model, robot.data, target),
                               rtol=0.0, atol=1e-3)
