"""The drives between the controller and the plant (``[plant]`` torque_limit, torque_rate_limit, delay,
velocity_limit): the log shows each limit holding exactly, the delay shifting the commands by whole periods, the
compiled period and the reference path giving the same run, and the reflex stopping a run naming the joint (bad
values: test_plant_arm.py)."""

from __future__ import annotations

import numpy as np
import pytest

from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.actuator import RATE_LIMITED, SATURATED, Drives
from rbfcontrol.sim.plant_arm import ArmChanges, plant_arm

LIMITS = {"plant.torque_limit": [60.0, 40.0, 15.0], "plant.torque_rate_limit": 2000.0}
DT_S = 1e-3


def _scenario(overrides: dict[str, object], duration_s: float = 0.5, name: str = "paper-tuned") -> Scenario:
    return apply_overrides(Scenario.load(name), overrides).with_overrides(duration_s=duration_s)


@pytest.mark.parametrize("fused", [True, False])
def test_the_log_shows_the_torque_and_rate_limits_holding(fused: bool) -> None:
    run = build(_scenario(LIMITS)).loop(fused=fused).run()
    tau, flags = run.log["tau"], run.log["drive_flags"]
    assert np.all(np.abs(tau) <= np.array([60.0, 40.0, 15.0]))
    assert np.all(np.abs(np.diff(tau, axis=0)) / DT_S <= 2000.0 * (1 + 1e-9))
    assert np.any(flags % 2 == SATURATED) and np.any(flags // 2 == 1)  # both limits acted
    clipped = np.any(np.isclose(np.abs(tau), [60.0, 40.0, 15.0], rtol=0, atol=0), axis=1)
    np.testing.assert_array_equal(clipped, flags % 2 == 1)
    assert not np.array_equal(run.log["tau_cmd"], tau)


def test_a_delay_applies_the_command_of_d_periods_before() -> None:
    run = build(_scenario({"plant.delay": 3})).loop().run()
    tau, cmd = run.log["tau"], run.log["tau_cmd"]
    np.testing.assert_array_equal(tau[3:], cmd[:-3])
    np.testing.assert_array_equal(tau[:3], np.repeat(cmd[:1], 3, axis=0))  # the first command, held


def test_with_the_drives_at_their_defaults_the_plant_receives_the_command() -> None:
    run = simulate(Scenario.load("paper").with_overrides(duration_s=0.2))
    np.testing.assert_array_equal(run.log["tau"], run.log["tau_cmd"])
    assert not run.log["drive_flags"].any()
    assert run.metrics["saturated_fraction"] == 0.0 and run.metrics["rate_limited_fraction"] == 0.0


def test_the_compiled_run_with_every_drive_and_a_changed_plant_is_the_reference_paths() -> None:
    sc = _scenario({**LIMITS, "plant.delay": 1, "plant.mass_scale": 1.3, "plant.friction_viscous": 0.5,
                    "plant.friction_coulomb": 2.0, "plant.friction_velocity": 0.05})
    fast, slow = simulate(sc), simulate(sc, engine="reference")
    assert fast.meta["engine"]["path"] == "compiled"
    for key in ("x", "tau", "tau_cmd"):
        np.testing.assert_allclose(fast.log[key], slow.log[key], rtol=0.0, atol=1e-9 * np.abs(slow.log[key]).max(),
                                   err_msg=key)
    np.testing.assert_array_equal(fast.log["drive_flags"], slow.log["drive_flags"])
    flags = fast.log["drive_flags"].astype(int)
    assert fast.metrics["saturated_fraction"] == pytest.approx(np.mean(flags & SATURATED > 0))
    assert fast.metrics["rate_limited_fraction"] == pytest.approx(np.mean(flags & RATE_LIMITED > 0))


@pytest.mark.parametrize("fused", [True, False])
def test_the_velocity_reflex_stops_the_run_naming_the_joint(fused: bool) -> None:
    """A limit on joint 2 halfway between its rate at the start and its fastest in the free run: the run stops at
    the first period whose measured rate passes it, naming the joint."""
    free = build(_scenario({}, duration_s=2.0)).loop(fused=fused).run().log["dq"][:, 1]
    limit = 0.5 * (abs(free[0]) + np.abs(free).max())
    first = int(np.argmax(np.abs(free) > limit))
    run = build(_scenario({"plant.velocity_limit": [100.0, limit, 100.0]}, duration_s=2.0)).loop(fused=fused).run()
    assert run.stopped is not None and "joint 2" in run.stopped and f"velocity limit {limit:g} rad/s" in run.stopped
    assert run.steps_done == first and 0 < first  # stopped at that period, everything before it logged
    assert run.stopped.startswith(f"stopped at t = {first * DT_S:.3f} s")


def test_a_drives_object_says_what_acts() -> None:
    assert Drives().none and not Drives().reflex
    assert not Drives(delay=1).none and Drives(velocity_limit_rad_s=(2.0,)).none
    model = make_robot(Scenario.load("paper"))
    assert plant_arm(model, ArmChanges()) is model
