"""A joint-torque controller on the wall clock: the paper's controller stepped at 1 kHz against a plant object,
as a real-time loop would step it against a robot, with the missed deadlines counted.

The controller (``TaskSpaceTorque``: the impedance model of eq. 16 and the force law of eq. 21, τ = Jᵀ F_x) is
built from the ``paper`` scenario's parts and knows nothing of the simulator: each period it is given a
measurement (t, q, q̇ and the contact force F_e) and returns τ. The plant is a separate object on a model of
its own (RK4 on Pinocchio's ABA with the wall's reaction), stepped for the period under the held τ, and the
force "sensor" reads the wall's reaction at the plant's tip. Each period starts on a deadline of the wall
clock, t_0 + k dt; a period whose work ends after the next deadline is a miss. libfranka stops a robot after
20 missed 1 ms cycles in a row; this loop stops there too.

Run:

    .venv/bin/python examples/07_joint_torque_controller.py
    .venv/bin/python examples/07_joint_torque_controller.py --controller pd --duration 1
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from rbfcontrol.control.torque import JointMeasurement, TaskSpaceTorque
from rbfcontrol.errors import RbfControlError
from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.plant import Plant

MAX_MISSES_IN_A_ROW = 20  # libfranka's limit on consecutive missed 1 ms cycles
SPIN_S = 50e-6  # [s] the last stretch before a deadline is spun, not slept (sleep wakes ~0.1 ms late)
US_PER_S, MM_PER_M = 1e6, 1e3


def _wait_until(deadline_s: float) -> None:
    """Sleep, then spin, until ``time.perf_counter()`` reaches ``deadline_s`` [s]."""
    ahead = deadline_s - time.perf_counter()
    if ahead > SPIN_S:
        time.sleep(ahead - SPIN_S)
    while time.perf_counter() < deadline_s:
        pass


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--controller", choices=("rbf", "pd", "exact"), default="rbf",
                        help="the force law of eq. (21) (default: %(default)s)")
    parser.add_argument("--duration", type=float, default=2.0, help="wall-clock time to run [s] (default: "
                        "%(default)s)")
    args = parser.parse_args(argv)
    try:
        scenario = Scenario.load("paper").with_overrides(controller=args.controller, duration_s=args.duration)
        parts = build(scenario)  # the controller's arm, plan, force law and sampled reference
    except RbfControlError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    p, dt = parts.plan, scenario.dt_s
    controller = TaskSpaceTorque(parts.robot, parts.controller, scenario.impedance, parts.reference, dt, p.x_d0_m,
                                 p.dx_d0_m_s)
    plant_arm = make_robot(scenario)  # the plant's own model: nothing shared with the controller
    plant = Plant(plant_arm, scenario.wall, scenario.integrator)
    wall, substeps = scenario.wall, parts.timing.substeps
    q, dq = p.q0_rad.copy(), p.dq0_rad_s.copy()
    steps = parts.timing.steps
    work_us, errors_m = np.zeros(steps), np.zeros(steps)
    misses = in_a_row = done = 0
    start = time.perf_counter()
    for k in range(steps):
        deadline = start + k * dt
        _wait_until(deadline)
        x_tip = plant_arm.position(q)  # [m] the plant's tip, where the force sensor reads the wall
        f_e = wall.force(x_tip) if wall is not None else np.zeros(3)
        tau = controller.step(JointMeasurement(t_s=k * dt, q_rad=q, dq_rad_s=dq, f_e_n=f_e))
        for _ in range(substeps):  # the plant moves under the held τ for the period
            q, dq = plant.step(q, dq, tau, dt / substeps)
        finished = time.perf_counter()
        work_us[k] = (finished - deadline) * US_PER_S
        errors_m[k] = float(np.linalg.norm(controller.x_d - controller.x))
        done = k + 1
        if finished > deadline + dt:
            misses, in_a_row = misses + 1, in_a_row + 1
            if in_a_row >= MAX_MISSES_IN_A_ROW:
                print(f"stopped at t = {k * dt:.3f} s: {MAX_MISSES_IN_A_ROW} deadlines missed in a row")
                break
        else:
            in_a_row = 0
    work = work_us[:done]
    print(f"{done} periods of {dt * 1e3:g} ms on the wall clock ({args.controller}), "
          f"{misses} deadlines missed ({100 * misses / max(done, 1):.2f} %)")
    print(f"from the deadline to the end of the period's work (wake-up, measure, controller step, plant step): "
          f"median {np.median(work):.0f} µs, p99 {np.percentile(work, 99):.0f} µs, worst {work.max():.0f} µs")
    print(f"RMS |x_d - x| {MM_PER_M * np.sqrt(np.mean(errors_m[:done] ** 2)):.3f} mm")
    return 0


if __name__ == "__main__":
    sys.exit(main())
