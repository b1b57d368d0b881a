"""The batch simulator's own kinematics and true matrices against Pinocchio's, state by state: the chain's x, J and
J̇ (:mod:`rbfcontrol.model.chain`) and the D_x, C_x, G_x from ``rneaInParallel`` (:mod:`rbfcontrol.model.true_matrices`),
on every preset and on the two made-up arms (base and tool transforms, both DH conventions)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tables import ALL_TABLES, robot_of, truncated_table

from rbfcontrol.model.chain import Chain
from rbfcontrol.model.robot import Robot
from rbfcontrol.model.true_matrices import TrueMatrices
from rbfcontrol.sim.heldout import heldout_states, heldout_states_many

KINEMATICS_TOL = 1e-12  # [m], [m/rad], [m/(rad s)]: two exact formulas, round-off apart
DYNAMICS_RTOL = 1e-9  # [-] of the largest entry: RNEA by columns against CRBA and computeCoriolisMatrix
STATES = 40  # random states per arm


@pytest.mark.parametrize("name", ALL_TABLES)
def test_chain_kinematics_equal_pinocchio_on_every_arm(name: str, tmp_path: Path, rng: np.random.Generator) -> None:
    robot = robot_of(name, tmp_path)
    chain = Chain.of(robot.model, robot.ee_id)
    assert chain is not None and chain.n == robot.n
    q, dq = rng.uniform(-np.pi, np.pi, (STATES, robot.n)), rng.uniform(-2.0, 2.0, (STATES, robot.n))
    x, jac, jdot = chain.kinematics(q, dq)
    assert jdot is not None
    for s in range(STATES):
        np.testing.assert_allclose(x[s], robot.position(q[s]), rtol=0, atol=KINEMATICS_TOL)
        np.testing.assert_allclose(jac[s], robot.jacobian(q[s]), rtol=0, atol=KINEMATICS_TOL)
        np.testing.assert_allclose(jdot[s], robot.jacobian_dot(q[s], dq[s]), rtol=0, atol=KINEMATICS_TOL)


def test_chain_without_rates_gives_no_jacobian_derivative(tmp_path: Path, rng: np.random.Generator) -> None:
    robot = robot_of("paper-3r", tmp_path)
    chain = Chain.of(robot.model, robot.ee_id)
    assert chain is not None
    q = rng.uniform(-np.pi, np.pi, (5, 3))
    _, jac, jdot = chain.kinematics(q)
    assert jdot is None
    np.testing.assert_allclose(jac[2], robot.jacobian(q[2]), rtol=0, atol=KINEMATICS_TOL)


def test_a_frame_off_the_last_joint_has_no_chain(tmp_path: Path) -> None:
    robot = robot_of("paper-3r", tmp_path)
    link1 = robot.model.getFrameId("link1")
    assert Chain.of(robot.model, link1) is None


@pytest.mark.parametrize("name", ["paper-3r", "made_up_standard", "made_up_modified", "ur5", "panda"])
def test_true_matrices_from_rnea_equal_the_operational_space_ones(name: str, tmp_path: Path,
                                                                  rng: np.random.Generator) -> None:
    robot = Robot.from_dh(truncated_table(name, 3, tmp_path)) if name == "ur5" else robot_of(name, tmp_path)
    chain = Chain.of(robot.model, robot.ee_id)
    assert chain is not None
    truth = TrueMatrices(robot, chain)
    q, dq = rng.uniform(-np.pi, np.pi, (STATES, robot.n)), rng.uniform(-2.0, 2.0, (STATES, robot.n))
    lam, mu, p, bound = truth.workspace(q, dq)
    checked = 0
    for s in range(STATES):
        if not robot.condition_number(q[s]) < 100.0:  # near a singularity Λ_x is ill-conditioned in both
            continue
        ops = robot.operational_space(q[s], dq[s])
        for mine, theirs in ((lam[s], ops.lam), (mu[s], ops.mu), (p[s], ops.p)):
            np.testing.assert_allclose(mine, theirs, rtol=0, atol=DYNAMICS_RTOL * np.abs(theirs).max())
        assert np.isfinite(bound[s])
        checked += 1
    assert checked >= STATES // 2


def test_heldout_states_in_blocks_equal_the_single_protocol(tmp_path: Path, rng: np.random.Generator) -> None:
    robot = robot_of("paper-3r", tmp_path)
    chain = Chain.of(robot.model, robot.ee_id)
    assert chain is not None
    q_log = np.radians([45.0, 30.0, -90.0]) + 0.4 * np.sin(np.linspace(0, 6, 600))[:, None] * [1.0, -0.5, 0.8]
    dq_log = rng.uniform(-1.0, 1.0, q_log.shape)
    single = heldout_states(robot, q_log, dq_log, seed=7, count=150)
    many = heldout_states_many(TrueMatrices(robot, chain), robot.max_condition, q_log, dq_log, seed=7, count=150)
    assert len(many) == len(single) == 150
    np.testing.assert_array_equal(many.q, single.q)
    np.testing.assert_array_equal(many.dq, single.dq)
    for mine, theirs in ((many.dx, single.dx), (many.cx, single.cx), (many.gx, single.gx), (many.xdot, single.xdot)):
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=DYNAMICS_RTOL * np.abs(theirs).max())
