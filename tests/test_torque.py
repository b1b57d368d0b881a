"""The joint-torque controller (rbfcontrol/control/torque.py) outside the simulator: stepped by hand against a
plant object of its own arm, with no loop object, it gives the closed loop's run (the reference path's, which
steps the same controller) to the last bits; and the example that steps it on the wall clock runs."""

from __future__ import annotations

import numpy as np
import pytest

from rbfcontrol.control.torque import JointMeasurement, TaskSpaceTorque
from rbfcontrol.scenario.build import build, make_robot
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
