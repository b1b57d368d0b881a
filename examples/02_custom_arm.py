"""A custom arm from a DH table file: TOML → DHTable → URDF → Robot, kinematics and mass matrix.

Writes a small DH table of a 3-joint arm unlike the paper's (a shoulder offset, limits, a tool frame;
link 1 with a measured centre of mass and inertia, links 2 and 3 as uniform slender rods), loads it with
``DHTable.from_toml``, writes its URDF with ``dh_to_urdf``, builds the Pinocchio model with
``Robot.from_dh``, and prints the forward kinematics at q = 0 (from the DH product and from Pinocchio,
which must agree) and the joint-space mass matrix D(q) [kg m²].

Run:

    .venv/bin/python examples/02_custom_arm.py                    # files in a temporary folder
    .venv/bin/python examples/02_custom_arm.py --out my_arm --q-deg 10 20 -30
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from rbfcontrol import DHTable, Robot, dh_to_urdf

# Every number carries its unit; link 1's inertia is that of a 3 kg column of about 0.4 m by 0.12 m
# about its centre (Iyy along the column is the small one; the principal moments satisfy the triangle
# inequality). Its COM is half-way along the DH segments, (-a/2, -d/2, 0) in link frame 1.
DH_TOML = """\
name = "offset_3r"
convention = "standard"
gravity = [0.0, 0.0, -9.81]            # [m/s²]
tool = { xyz = [0.1, 0.0, 0.0], rpy = [0.0, 0.0, 0.0] }   # [m], [rad]: a 10 cm tool along x of link 3

[[link]]                               # shoulder column with a sideways offset
a = 0.15                               # [m]
alpha_deg = 90.0                       # [deg]
d = 0.4                                # [m]
qlim_deg = [-170.0, 170.0]             # [deg]
mass = 3.0                             # [kg]
com = [-0.075, -0.2, 0.0]              # [m] in link frame 1
inertia = [0.045, 0.012, 0.045, 0.0, 0.0, 0.0]   # [kg m²] Ixx Iyy Izz Ixy Iyz Ixz about the COM

[[link]]                               # upper arm: slender rod (no com/inertia given)
a = 0.6                                # [m]
alpha_deg = 0.0                        # [deg]
d = 0.0                                # [m]
qlim_deg = [-90.0, 135.0]              # [deg]
mass = 1.5                             # [kg]

[[link]]                               # forearm: slender rod
a = 0.45                               # [m]
alpha_deg = 0.0                        # [deg]
d = 0.0                                # [m]
offset_deg = -30.0                     # [deg] θ3 = q3 - 30°: the forearm rests bent
mass = 0.7                             # [kg]
"""

#: Pinocchio's forward kinematics must equal the DH product to rounding [m].
FK_TOL_M = 1e-12


def print_matrix(label: str, matrix: np.ndarray, unit: str) -> None:
    print(f"{label} [{unit}] =")
    for row in np.atleast_2d(matrix):
        print("    " + "  ".join(f"{value:+9.4f}" for value in np.round(row, 4) + 0.0))  # no "-0.0000"


def run(out_dir: Path, q_deg: list[float]) -> int:
    dh_path = out_dir / "offset_3r.toml"
    dh_path.write_text(DH_TOML)
    table = DHTable.from_toml(dh_path)
    urdf_path = out_dir / "offset_3r.urdf"
    urdf_path.write_text(dh_to_urdf(table))
    robot = Robot.from_dh(table)
    print(f"wrote {dh_path} and {urdf_path}")
    print(f"arm {table.name!r}: {table.n} joints, {table.convention} DH, reach ≤ {table.reach_m():.3f} m, "
          f"{sum(link.mass_kg for link in table.links):.2f} kg moving")
    for i, link in enumerate(table.links, start=1):
        inertial = ("slender rod (no com/inertia given)" if link.com_m is None or link.inertia_kg_m2 is None else
                    f"COM {link.com_m.tolist()} m, principal moments "
                    f"{np.round(np.linalg.eigvalsh(link.inertia_kg_m2), 4).tolist()} kg m² (given)")
        print(f"    link {i}: a = {link.a_m:g} m, α = {np.degrees(link.alpha_rad):g} deg, d = {link.d_m:g} m, "
              f"{link.mass_kg:g} kg, {inertial}")

    zero = np.zeros(table.n)
    fk_dh = table.forward_kinematics(zero)
    x_pin = robot.position(zero)
    fk_gap_m = float(np.linalg.norm(fk_dh[:3, 3] - x_pin))
    print(f"FK at q = 0: x = {(np.round(x_pin, 6) + 0.0).tolist()} m (DH product vs Pinocchio: {fk_gap_m:.1e} m)")
    print_matrix("world_T_ee at q = 0", fk_dh, "-, m")

    for label, q_rad in (("0", zero), (f"{q_deg} deg", np.radians(q_deg))):
        mass, _, gravity = robot.joint_dynamics(q_rad, zero)
        print_matrix(f"D(q = {label})", mass, "kg m²")
        eig = np.linalg.eigvalsh(mass)
        print(f"    eigenvalues {np.round(eig, 4).tolist()} kg m² ({'positive definite' if eig[0] > 0 else 'NOT'}), "
              f"G = {(np.round(gravity, 3) + 0.0).tolist()} N m")
    return 0 if fk_gap_m < FK_TOL_M else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for the DH table and URDF (default: a temporary folder, removed at exit)")
    parser.add_argument("--q-deg", type=float, nargs=3, default=[30.0, 45.0, -60.0], metavar=("Q1", "Q2", "Q3"),
                        help="second configuration [deg] for the mass matrix (default: %(default)s, a bent arm)")
    args = parser.parse_args(argv)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        return run(args.out, args.q_deg)
    with tempfile.TemporaryDirectory(prefix="rbfcontrol_arm_") as tmp:
        return run(Path(tmp), args.q_deg)


if __name__ == "__main__":
    sys.exit(main())
