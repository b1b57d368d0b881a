"""Joint friction in the plant (``[plant]`` friction_*): the power it takes from the arm against the kinetic
energy's loss (an independent reference: Pinocchio's kinetic energy over a plant step), the compiled plant against
the NumPy one, the published shapes of both models, and the plant steps 'auto' takes for it (bad values:
test_plant_arm.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rbfcontrol.errors import ScenarioError
from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.engine.native_plant import _library
from rbfcontrol.sim.friction import MAX_DAMPING_STEP, Friction
from rbfcontrol.sim.plant import Plant

COULOMB = Friction(viscous=(0.5,), coulomb=(2.0, 1.0, 0.5), velocity=(0.05,))
#: the shape of Gaz et al.'s joint 1 (φ1 = 0.54615 N m, φ2 = 5.1181 s/rad, φ3 = 0.039533 rad/s), scaled per joint
SIGMOID = Friction(model="sigmoid", phi1=(0.54615, 0.87224, 0.64068), phi2=(5.1181, 9.0657, 10.136),
                   phi3=(0.039533, 0.025882, -0.04607))


def test_the_coulomb_term_reaches_tanh_1_of_its_level_at_the_smoothing_velocity() -> None:
    torque = Friction(coulomb=(2.0,), velocity=(0.01,)).torque(np.array([0.01, -0.01, 0.0, 10.0]))
    np.testing.assert_allclose(torque, [2.0 * np.tanh(1.0), -2.0 * np.tanh(1.0), 0.0, 2.0], rtol=1e-12)


def test_the_sigmoid_is_zero_at_rest_and_saturates_at_phi1_less_its_offset() -> None:
    at_rest = SIGMOID.torque(np.zeros(3))
    np.testing.assert_array_equal(at_rest, np.zeros(3))
    fast = SIGMOID.torque(np.full(3, 50.0))
    phi1, phi2, phi3 = (np.array(x) for x in (SIGMOID.phi1, SIGMOID.phi2, SIGMOID.phi3))
    np.testing.assert_allclose(fast, phi1 - phi1 / (1 + np.exp(-phi2 * phi3)), rtol=1e-9)


@pytest.mark.parametrize("friction", [COULOMB, SIGMOID], ids=["coulomb_viscous", "sigmoid"])
def test_friction_takes_the_power_the_kinetic_energy_loses(friction: Friction) -> None:
    """No gravity, no wall, τ = 0: dE/dt = −q̇ᵀ τ_f(q̇). Over a 1e-5 s step, the kinetic energy's change against
    the power at mid-step, to the step's second-order error."""
    robot = make_robot(Scenario.load("paper"))
    robot.set_gravity([0.0, 0.0, 0.0])
    plant = Plant(robot, None, native=False, friction=friction)
    data = robot.model.createData()
    q, dq = np.array([0.3, 0.8, -1.2]), np.array([0.7, -0.4, 0.9])
    h = 1e-5

    def energy(q_: np.ndarray, dq_: np.ndarray) -> float:
        return float(pin.computeKineticEnergy(robot.model, data, q_, dq_))

    q1, dq1 = plant.step(q, dq, np.zeros(3), h)
    mid = 0.5 * (dq + dq1)
    loss = (energy(q1, dq1) - energy(q, dq)) / h
    power = -mid @ friction.torque(mid)
    assert power < -0.1  # the test is not vacuous
    assert loss == pytest.approx(power, rel=1e-4)


@pytest.mark.skipif(_library() is None, reason="the compiled plant is not built here")
@pytest.mark.parametrize("friction", [COULOMB, SIGMOID], ids=["coulomb_viscous", "sigmoid"])
def test_the_compiled_plant_with_friction_is_the_numpy_plant(friction: Friction) -> None:
    sc = Scenario.load("paper")
    robot = make_robot(sc)
    fast, slow = Plant(robot, sc.wall, friction=friction), Plant(robot, sc.wall, native=False, friction=friction)
    assert fast.native and not slow.native
    q, dq = np.array([0.3, 0.8, -1.2]), np.array([0.7, -0.4, 0.9])
    states = [(q, dq), (q, dq)]
    tau = np.array([3.0, -2.0, 1.0])
    for _ in range(300):
        states = [plant.step(*state, tau, 1e-3) for plant, state in zip((fast, slow), states, strict=True)]
    np.testing.assert_allclose(states[0][0], states[1][0], rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(states[0][1], states[1][1], rtol=0.0, atol=1e-11)
    frictionless = Plant(robot, sc.wall, native=False)
    other = (q, dq)
    for _ in range(300):
        other = frictionless.step(*other, tau, 1e-3)
    assert np.abs(other[1] - states[1][1]).max() > 1e-2  # friction changed the motion


def test_a_scenario_with_friction_runs_compiled_as_on_the_reference_path() -> None:
    sc = apply_overrides(Scenario.load("paper-tuned"), {"plant.friction_viscous": 0.5, "plant.friction_coulomb": 2.0,
                                                        "plant.friction_velocity": 0.05}).with_overrides(duration_s=0.3)
    fast, slow = (build(sc).loop(fused=fused).run() for fused in (True, False))
    np.testing.assert_allclose(fast.log["x"], slow.log["x"], rtol=0.0, atol=1e-9)
    still = build(Scenario.load("paper-tuned").with_overrides(duration_s=0.3)).loop().run()
    assert np.abs(still.log["tau"] - fast.log["tau"]).max() > 0.1  # the controller felt the friction


def test_auto_substeps_follow_a_stiff_friction_and_an_explicit_count_too_coarse_is_refused(tmp_path: Path) -> None:
    """f_c / v = 400 N m s/rad against the paper's arm: λ h ≈ 4.5 at the 1 ms period, past RK4's bound 2.785 on a
    decay; 'auto' takes enough steps for λ h <= 2.5, λ the largest eigenvalue of D⁻¹ S on the path, and an explicit
    1 is refused with the count."""
    stiff = {"plant.friction_coulomb": 2.0, "plant.friction_velocity": 0.005}
    parts = build(apply_overrides(Scenario.load("paper-tuned"), stiff).with_overrides(duration_s=0.2))
    robot, h = parts.truth, 1e-3 / parts.timing.substeps
    slope = 2.0 / 0.005
    rates = []
    for q in parts.plan.q_path_rad:
        d = pin.crba(robot.model, robot.data, q)
        rates.append(np.linalg.eigvals(np.linalg.solve(d, slope * np.eye(3))).real.max())
    assert max(rates) * 1e-3 > 2.785  # one RK4 step a period would be unstable
    assert parts.timing.substeps > 1 and max(rates) * h <= MAX_DAMPING_STEP["rk4"] + 1e-9
    assert max(rates) * (1e-3 / (parts.timing.substeps - 1)) > MAX_DAMPING_STEP["rk4"]  # the fewest that do
    path = tmp_path / "coarse.toml"
    path.write_text('extends = "paper-tuned"\n\n[simulation]\nsubsteps = 1\n\n[plant]\nfriction_coulomb = 2.0\n'
                    'friction_velocity = 0.005\n', encoding="utf-8")
    with pytest.raises(ScenarioError, match="the joints' friction") as err:
        build(Scenario.load(path).with_overrides(duration_s=0.2))
    assert err.value.key == "simulation.substeps" and f"substeps >= {parts.timing.substeps}" in str(err.value)


def test_one_rk4_step_at_the_friction_bound_follows_sixteen() -> None:
    """paper-mismatch's heavier arm and friction (λ h = 2.49 at one plant step a period, inside MAX_DAMPING_STEP),
    without its encoder and delay: the tip over 1 s against 16 plant steps a period (λ h = 0.16), the same
    controller. RK4's slower decay inside the friction's steep band moves the tip by a few micrometres (1 % of
    rbf's impedance error there), two steps by 20× less; the whole scenario's metric agrees to 1 %."""
    mismatch = Scenario.load("paper-mismatch")
    arm_and_friction = {f"plant.{k}": v for k, v in mismatch.raw["plant"].items() if k != "delay"}
    plant_only = apply_overrides(Scenario.load("paper-tuned"), {"controller.law": "tracking", "controller.gamma": 0.4,
                                                                **arm_and_friction})
    runs = {k: build(apply_overrides(plant_only, {"simulation.substeps": k}).with_overrides(duration_s=1.0))
            .loop().run() for k in (1, 2, 16)}
    assert build(plant_only.with_overrides(duration_s=1.0)).timing.substeps == 1
    gap = {k: np.abs(runs[k].log["x"] - runs[16].log["x"]).max() for k in (1, 2)}
    assert 1e-7 < gap[1] < 5e-6 and gap[2] < gap[1] / 20  # [m]
    whole = [simulate(apply_overrides(mismatch, {"simulation.substeps": k})).metrics["rms_impedance_error_last_2s_m"]
             for k in (1, 8)]
    assert whole[0] == pytest.approx(whole[1], rel=0.01)
