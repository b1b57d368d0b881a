"""The workspace dynamics of the paper's 3R arm: D_x, C_x, G_x (eqs. 6-8) at one state.

Loads the ``paper-3r`` preset, prints the workspace inertia D_x [kg], Coriolis C_x [kg/s] and gravity
G_x [N] at the configuration ``--q-deg`` and joint rates ``--dq-deg-s``, then checks numerically the
identity that defines them, at a random joint acceleration q̈:

    D_x ẍ + C_x ẋ + G_x = J⁻ᵀ (D q̈ + C q̇ + G),   with ẋ = J q̇ (eq. 2), ẍ = J q̈ + J̇ q̇ (eq. 3).

Run:

    .venv/bin/python examples/01_workspace_matrices.py
    .venv/bin/python examples/01_workspace_matrices.py --q-deg 30 45 -60 --dq-deg-s 10 0 -20 --seed 3
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from rbfcontrol import DHTable, RbfControlError, Robot

#: Default pose [deg]: the elbow-up start of the paper's scenario (its IK seed), far from the
#: singularities of the 3R arm (stretched elbow q3 = 0, wrist over the base axis).
DEFAULT_Q_DEG = (45.0, 30.0, -90.0)
#: Default joint rates [deg/s]: non-zero on every joint so that C_x is not zero.
DEFAULT_DQ_DEG_S = (20.0, -10.0, 30.0)
#: Standard deviation [rad/s²] of the random joint acceleration used in the check (a brisk motion).
QDD_STD_RAD_S2 = 2.0
#: The identity holds to rounding: a residual above this [N] means something is wrong.
RESIDUAL_TOL_N = 1e-9


def print_matrix(label: str, matrix: np.ndarray, unit: str) -> None:
    """Print a vector or 3×3 matrix with its unit."""
    rows = np.atleast_2d(matrix)
    print(f"{label} [{unit}] =")
    for row in rows:
        print("    " + "  ".join(f"{value:+10.4f}" for value in np.round(row, 4) + 0.0))  # no "-0.0000"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--q-deg", type=float, nargs=3, default=DEFAULT_Q_DEG, metavar=("Q1", "Q2", "Q3"),
                        help="joint angles [deg] (default: %(default)s)")
    parser.add_argument("--dq-deg-s", type=float, nargs=3, default=DEFAULT_DQ_DEG_S, metavar=("DQ1", "DQ2", "DQ3"),
                        help="joint rates [deg/s] (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="seed [-] of the random q̈ (default: %(default)s)")
    args = parser.parse_args(argv)

    robot = Robot.from_dh(DHTable.from_preset("paper-3r"))
    q_rad = np.radians(args.q_deg)
    dq_rad_s = np.radians(args.dq_deg_s)
    try:
        dx_kg, cx_kg_s, gx_n = robot.workspace_dynamics(q_rad, dq_rad_s)
    except RbfControlError as err:  # e.g. SingularityError at a stretched elbow
        print(f"error: {err}", file=sys.stderr)
        return 2

    print(f"arm {robot.name!r}, q = {np.round(args.q_deg, 3).tolist()} deg, "
          f"dq = {np.round(args.dq_deg_s, 3).tolist()} deg/s")
    print(f"x = {np.round(robot.position(q_rad), 4).tolist()} m, cond(J) = {robot.condition_number(q_rad):.2f}")
    print_matrix("D_x", dx_kg, "kg")
    print_matrix("C_x", cx_kg_s, "kg/s")
    print_matrix("G_x", gx_n, "N")

    # the check: both sides of the identity at a random q̈
    rng = np.random.default_rng(args.seed)
    ddq_rad_s2 = rng.normal(scale=QDD_STD_RAD_S2, size=robot.n)
    mass, coriolis, gravity = robot.joint_dynamics(q_rad, dq_rad_s)
    jac = robot.jacobian(q_rad)
    jac_dot = robot.jacobian_dot(q_rad, dq_rad_s)
    dx_m_s = jac @ dq_rad_s
    ddx_m_s2 = jac @ ddq_rad_s2 + jac_dot @ dq_rad_s
    workspace_n = dx_kg @ ddx_m_s2 + cx_kg_s @ dx_m_s + gx_n
    joint_n = np.linalg.solve(jac.T, mass @ ddq_rad_s2 + coriolis @ dq_rad_s + gravity)
    residual_n = float(np.linalg.norm(workspace_n - joint_n))
    print(f"check at q̈ = {np.round(ddq_rad_s2, 3).tolist()} rad/s²:")
    print(f"    D_x ẍ + C_x ẋ + G_x     = {np.round(workspace_n, 6).tolist()} N")
    print(f"    J⁻ᵀ (D q̈ + C q̇ + G)     = {np.round(joint_n, 6).tolist()} N")
    print(f"    residual = {residual_n:.3e} N ({'ok' if residual_n < RESIDUAL_TOL_N else 'TOO LARGE'})")
    return 0 if residual_n < RESIDUAL_TOL_N else 1


if __name__ == "__main__":
    sys.exit(main())
