"""Workspace dynamics for any arm of 3 or more joints (Khatib's operational space, model/operational.py):
the 3-joint case equals the paper's eqs. (6)-(8) (eq. 7 corrected), Λ_x is symmetric positive definite,
the projected equation of motion holds on 6- and 7-joint arms, null-space torques do not reach the end
effector, and real arms (example-robot-data's UR5 and Panda, fingers locked; a continuous joint) load
with the dynamics of Pinocchio's full model.

References are independent of the code under test: direct matrix inverses of eqs. (6)-(8), Pinocchio's
RNEA for D q̈ + C q̇ + G, the full model with joints held, and finite differences.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot

N_STATES = 20  # random states per check
EQS_6_8_TOL = 1e-10  # [-] relative: the general formulas against eqs. (6)-(8) on 3 joints (issue)
NULL_SPACE_TOL = 1e-9  # [-] J D⁻¹ Nᵀ = 0 (issue)
IDENTITY_RTOL = 1e-9  # [-] the projected equation of motion
REDUCED_TOL = 1e-12  # [-] reduced model against the full model with the locked joints held
FD_STEP = 1e-6  # [rad] central finite-difference step
FD_TOL = 1e-7  # [m/rad]
PANDA_FINGERS = {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}  # [m] half open
PANDA_Q = np.array([0.1, -0.6, 0.2, -2.2, 0.1, 1.7, 0.8])  # [rad] a configuration within the limits


@pytest.fixture(scope="module")
def arms() -> dict[str, Robot]:
    return {
        "paper-3r": Robot.from_dh(DHTable.from_preset("paper-3r")),
        "ur5-dh": Robot.from_dh(DHTable.from_preset("ur5")),
        "panda-dh": Robot.from_dh(DHTable.from_preset("panda")),
        "ur5": Robot.from_example_robot_data("ur5", "tool0"),
        "panda": Robot.from_example_robot_data("panda", "panda_hand", locked_joints=PANDA_FINGERS),
    }


def _states(robot: Robot, rng: np.random.Generator, count: int = N_STATES) -> list[tuple[np.ndarray, ...]]:
    """Random well-conditioned states (q, q̇, q̈) within the limits."""
    low = np.maximum(robot.q_lower_rad, -np.pi)
    high = np.minimum(robot.q_upper_rad, np.pi)
    out = []
    while len(out) < count:
        q = rng.uniform(low, high)
        if robot.condition_number(q) < 100:
            out.append((q, rng.uniform(-1, 1, robot.n), rng.uniform(-2, 2, robot.n)))
    return out


def test_three_joint_formulas_equal_eqs_6_to_8_with_eq_7_corrected(arms: dict[str, Robot],
                                                                    rng: np.random.Generator) -> None:
    robot = arms["paper-3r"]
    for q, dq, _ in _states(robot, rng):
        mass, coriolis, gravity = robot.joint_dynamics(q, dq)
        jac, jac_dot = robot.jacobian(q), robot.jacobian_dot(q, dq)
        inv = np.linalg.inv(jac)
        expected = (inv.T @ mass @ inv, inv.T @ (coriolis - mass @ inv @ jac_dot) @ inv, inv.T @ gravity)
        for got, want in zip(robot.workspace_dynamics(q, dq), expected, strict=True):
            np.testing.assert_allclose(got, want, rtol=EQS_6_8_TOL, atol=EQS_6_8_TOL * np.abs(want).max())


@pytest.mark.parametrize("name", ["paper-3r", "ur5-dh", "panda-dh", "ur5", "panda"])
def test_task_inertia_is_symmetric_positive_definite(arms: dict[str, Robot], name: str,
                                                     rng: np.random.Generator) -> None:
    robot = arms[name]
    for q, dq, _ in _states(robot, rng):
        lam = robot.workspace_dynamics(q, dq)[0]
        np.testing.assert_allclose(lam, lam.T, atol=1e-12 * np.abs(lam).max())
        assert np.linalg.eigvalsh(lam)[0] > 0


@pytest.mark.parametrize("name", ["ur5-dh", "panda-dh", "ur5", "panda"])
def test_projected_equation_of_motion_holds_on_redundant_and_six_joint_arms(arms: dict[str, Robot], name: str,
                                                                           rng: np.random.Generator) -> None:
    """Λ_x ẍ + h_x + p_x = J̄ᵀ (D q̈ + C q̇ + G), h_x = J̄ᵀ C q̇ − Λ_x J̇ q̇, ẍ = J q̈ + J̇ q̇ (RNEA on the right)."""
    robot = arms[name]
    for q, dq, ddq in _states(robot, rng):
        ops = robot.operational_space(q, dq)
        coriolis = robot.joint_dynamics(q, dq)[1]
        jac, jac_dot = robot.jacobian(q), robot.jacobian_dot(q, dq)
        tau = pin.rnea(robot.model, robot.model.createData(), robot.config(q), dq, ddq)
        h_x = ops.jbar.T @ coriolis @ dq - ops.lam @ jac_dot @ dq
        left = ops.lam @ (jac @ ddq + jac_dot @ dq) + h_x + ops.p
        np.testing.assert_allclose(left, ops.jbar.T @ tau, rtol=IDENTITY_RTOL, atol=IDENTITY_RTOL * np.abs(tau).max())


@pytest.mark.parametrize("name", ["ur5-dh", "panda-dh", "panda"])
def test_coriolis_term_is_mu_x_times_xdot_without_null_space_motion(arms: dict[str, Robot], name: str,
                                                                    rng: np.random.Generator) -> None:
    robot = arms[name]
    for q, _, _ in _states(robot, rng):
        jbar = robot.operational_space(q, np.zeros(robot.n)).jbar
        dx = rng.uniform(-0.5, 0.5, 3)
        dq = jbar @ dx  # no null-space motion
        ops = robot.operational_space(q, dq)
        coriolis = robot.joint_dynamics(q, dq)[1]
        h_x = ops.jbar.T @ coriolis @ dq - ops.lam @ robot.jacobian_dot(q, dq) @ dq
        np.testing.assert_allclose(ops.mu @ dx, h_x, rtol=IDENTITY_RTOL, atol=1e-12)


@pytest.mark.parametrize("name", ["ur5-dh", "panda-dh", "panda"])
def test_null_space_torque_changes_no_end_effector_acceleration(arms: dict[str, Robot], name: str,
                                                                rng: np.random.Generator) -> None:
    """J D⁻¹ Nᵀ = 0 with Nᵀ = I − Jᵀ J̄ᵀ, and the ABA acceleration from Jᵀ F + Nᵀ τ₀ equals that from Jᵀ F."""
    robot = arms[name]
    for q, dq, _ in _states(robot, rng):
        jac = robot.jacobian(q)
        jbar = robot.operational_space(q, dq).jbar
        mass = robot.joint_dynamics(q, dq)[0]
        n_t = np.eye(robot.n) - jac.T @ jbar.T
        assert np.abs(jac @ np.linalg.solve(mass, n_t)).max() < NULL_SPACE_TOL * np.abs(n_t).max()
        tau_task, tau0 = jac.T @ rng.uniform(-20, 20, 3), rng.uniform(-5, 5, robot.n)
        ddx = [jac @ robot.forward_dynamics(q, dq, tau) for tau in (tau_task, tau_task + n_t @ tau0)]
        np.testing.assert_allclose(ddx[1], ddx[0], atol=1e-9)


def test_three_joint_null_space_projector_is_zero(arms: dict[str, Robot], rng: np.random.Generator) -> None:
    robot = arms["paper-3r"]
    for q, dq, _ in _states(robot, rng, 5):
        jbar = robot.operational_space(q, dq).jbar
        np.testing.assert_allclose(np.eye(3) - robot.jacobian(q).T @ jbar.T, 0.0, atol=1e-12)


def test_panda_of_example_robot_data_loads_with_its_fingers_locked_and_the_full_models_dynamics(
        arms: dict[str, Robot], rng: np.random.Generator) -> None:
    panda = arms["panda"]
    assert panda.n == 7 and panda.joint_names == [f"panda_joint{i}" for i in range(1, 8)]
    full, data = panda.full_model, panda.full_model.createData()
    arm_v = [full.joints[full.getJointId(name)].idx_v for name in panda.joint_names]
    for q, dq, ddq in _states(panda, rng, 5):
        q_full = panda.locked_q_full.copy()
        dq_full, ddq_full = np.zeros(full.nv), np.zeros(full.nv)
        for name, qi, dqi, ddqi in zip(panda.joint_names, q, dq, ddq, strict=True):
            joint = full.joints[full.getJointId(name)]
            q_full[joint.idx_q], dq_full[joint.idx_v], ddq_full[joint.idx_v] = qi, dqi, ddqi
        mass, coriolis, gravity = panda.joint_dynamics(q, dq)
        full_mass = pin.crba(full, data, q_full)
        full_coriolis = pin.computeCoriolisMatrix(full, data, q_full, dq_full)
        full_gravity = pin.computeGeneralizedGravity(full, data, q_full)
        sub = np.ix_(arm_v, arm_v)
        np.testing.assert_allclose(mass, full_mass[sub], rtol=REDUCED_TOL, atol=REDUCED_TOL)
        np.testing.assert_allclose(coriolis, full_coriolis[sub], rtol=REDUCED_TOL, atol=REDUCED_TOL)
        np.testing.assert_allclose(gravity, full_gravity[arm_v], rtol=REDUCED_TOL, atol=REDUCED_TOL)
        pin.forwardKinematics(full, data, q_full)
        hand = pin.updateFramePlacement(full, data, full.getFrameId("panda_hand")).translation
        np.testing.assert_allclose(panda.position(q), hand, atol=1e-14)


CONTINUOUS_URDF = """<?xml version="1.0"?>
<robot name="three_link_continuous">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="1"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.002"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.25 0 0"/><mass value="0.8"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.2 0 0"/><mass value="0.5"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="tip"/>
  <joint name="j1" type="JOINT1"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>LIMIT</joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.4" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.5 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j_tip" type="fixed"><parent link="l3"/><child link="tip"/><origin xyz="0.4 0 0"/></joint>
</robot>
"""


def test_continuous_joint_angle_goes_through_pinocchios_configuration(rng: np.random.Generator) -> None:
    """The same arm with joint 1 continuous (Pinocchio: cos, sin) and revolute: same FK, J, dynamics at the
    same angles, with angles beyond ±π for the continuous one; J by finite differences of the angles."""
    continuous = Robot.from_urdf(CONTINUOUS_URDF.replace("JOINT1", "continuous").replace("LIMIT", ""), "tip")
    revolute = Robot.from_urdf(CONTINUOUS_URDF.replace("JOINT1", "revolute").replace(
        "LIMIT", '<limit lower="-10" upper="10" effort="10" velocity="5"/>'), "tip")
    assert continuous.model.nq == 4 and continuous.n == 3 and not continuous.config_is_angles
    assert continuous.q_lower_rad[0] == -np.inf and continuous.q_upper_rad[0] == np.inf
    for q, dq, _ in _states(revolute, rng, 5):
        q = q + np.array([2 * np.pi + 0.3, 0.0, 0.0])  # a continuous joint may turn past ±π
        np.testing.assert_allclose(continuous.position(q), revolute.position(q), atol=1e-14)
        for got, want in zip(continuous.workspace_dynamics(q, dq), revolute.workspace_dynamics(q, dq), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
        fd = np.column_stack([(continuous.position(q + FD_STEP * e) - continuous.position(q - FD_STEP * e))
                              / (2 * FD_STEP) for e in np.eye(3)])
        np.testing.assert_allclose(continuous.jacobian(q), fd, atol=FD_TOL)
