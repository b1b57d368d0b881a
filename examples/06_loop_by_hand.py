"""The closed loop assembled by hand in Python, without a scenario file: every part is a plain object.

Builds the paper's 3R arm from its DH preset, a flat circle of radius 0.2 m about (1.0, 1.0, 0.3) m
(the spiral of eq. 24 with no rise), a wall at x = 1.1 m of stiffness 2000 N/m, the impedance model of
Sect. 4, the PD controller of eq. (21) without model terms (or ``--controller exact``, which adds
Pinocchio's D_x, C_x, G_x), the RK4 plant and a force sensor with 1 N of noise; plans the run (start
state, joint path, feasibility), steps the loop and prints the tracking error and the peak contact
force against the quasi-static value K_m K_e/(K_m + K_e) · penetration of the reference.

Run:

    .venv/bin/python examples/06_loop_by_hand.py
    .venv/bin/python examples/06_loop_by_hand.py --controller exact --duration 4
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from rbfcontrol.control.controllers import ExactController, Gains, PDController
from rbfcontrol.control.environment import Wall
from rbfcontrol.control.impedance import ImpedanceModel, series_stiffness
from rbfcontrol.errors import RbfControlError
from rbfcontrol.model.dh import DHTable
from rbfcontrol.model.robot import Robot
from rbfcontrol.sim.loop import ClosedLoop, SampledReference, StartState, Timing
from rbfcontrol.sim.planning import plan
from rbfcontrol.sim.plant import ForceSensor, Plant, SensorFaults, contact_step
from rbfcontrol.sim.trajectories import Spiral

DT_S = 0.001  # [s] control period (1 kHz, as the paper's scenario)
CENTRE_M = (1.0, 1.0, 0.3)  # [m] centre of the circle
RADIUS_M = 0.2  # [m]
OMEGA_RAD_S = math.pi  # [rad/s]: one turn in 2 s
WALL_X_M = 1.1  # [m] the wall's surface, 0.1 m short of the circle's far side
WALL_STIFFNESS_N_M = 2000.0  # [N/m] K_e
NOISE_STD_N = 1.0  # [N] white noise on each axis of the measured force
IK_SEED_DEG = (45.0, 30.0, -90.0)  # [deg] the elbow-up branch, as in the paper scenario
M_TO_MM = 1e3  # [mm/m]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--controller", choices=("pd", "exact"), default="pd", help="eq. (21) with no model "
                        "terms (pd) or with Pinocchio's matrices (exact); default: %(default)s")
    parser.add_argument("--duration", type=float, default=2.0, help="simulated time [s] (default: %(default)s)")
    args = parser.parse_args(argv)
    if not 0 < args.duration <= 60:
        parser.error("--duration must be in (0, 60] s")

    robot = Robot.from_dh(DHTable.from_preset("paper-3r"))
    reference = Spiral(center_m=CENTRE_M, radius_m=RADIUS_M, omega_rad_s=OMEGA_RAD_S, z_rate_m_s=0.0)
    wall = Wall(position_m=WALL_X_M, normal=(1.0, 0.0, 0.0), stiffness_n_m=WALL_STIFFNESS_N_M)
    impedance = ImpedanceModel(mass_kg=1.0, damping_n_s_m=40.0, stiffness_n_m=900.0)  # Sect. 4
    gains = Gains(lambda_1_s=10.0, k_n_s_m=200.0, k_s_n=1.0)
    controller = ExactController(gains) if args.controller == "exact" else PDController(gains)
    try:
        run_plan = plan(robot, reference, wall, impedance, args.duration, ik_seed_rad=np.radians(IK_SEED_DEG))
    except RbfControlError as err:  # an unreachable path is refused before the run, with the time
        print(f"error: {err}", file=sys.stderr)
        return 2
    need = contact_step(robot, wall, run_plan.q_path_rad)  # the plant step the wall's stiffness needs
    timing = Timing(dt_s=DT_S, steps=round(args.duration / DT_S), substeps=need.substeps(DT_S) if need else 1)
    loop = ClosedLoop(robot, controller, impedance, wall, SampledReference.of(reference, timing),
                      Plant(robot, wall), ForceSensor(SensorFaults(noise_std_n=NOISE_STD_N), seed=1), timing,
                      StartState(run_plan.q0_rad, run_plan.dq0_rad_s, run_plan.x_d0_m, run_plan.dx_d0_m_s))
    run = loop.run()
    if run.stopped:
        print(f"the run {run.stopped}", file=sys.stderr)
    log = run.log
    err_mm = np.linalg.norm(log["x_d"] - log["x"], axis=1) * M_TO_MM
    penetration_m = max(CENTRE_M[0] + RADIUS_M - WALL_X_M, 0.0)
    expected_n = series_stiffness(impedance, wall) * penetration_m
    print(f"{args.controller}: {len(log['t'])} control periods of {DT_S * 1e3:g} ms, {timing.substeps} plant "
          f"step(s) each, {run.loop_seconds:.2f} s of wall time")
    print(f"RMS |x_d - x| = {np.sqrt(np.mean(err_mm**2)):.3f} mm, max {err_mm.max():.3f} mm")
    peak_n = float(np.linalg.norm(log["F_e"], axis=1).max())
    print(f"peak F_e = {peak_n:.2f} N; quasi-static peak K_m K_e/(K_m + K_e) · {penetration_m:.2f} m = "
          f"{expected_n:.2f} N; run / expected = {peak_n / expected_n:.4f}")
    return 0 if run.stopped is None else 1


if __name__ == "__main__":
    sys.exit(main())
