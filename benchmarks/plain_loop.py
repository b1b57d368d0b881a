"""The baseline of the whole-process timings: the paper's scenario as a plain script, NumPy and Pinocchio and
no package around it (no validation, no planning, no figures), to show what the package's command costs on top.

The paper's arm from its committed URDF (urdf/paper-3r.urdf), the spiral of eq. (24), the wall of eq. (25), the
impedance model of eq. (16) (exact discretisation by scipy's expm), the RBF controller of eqs. (18)-(23) with the
textbook's networks (7 nodes on the diagonal of ±1.5, b = 10), RK4 on Pinocchio's ABA with the wall's reaction,
10 s at 1 kHz, the log saved as an npz. The start is the contact equilibrium found by a few Newton steps.

Usage: python benchmarks/plain_loop.py [--out FILE.npz] [--duration S]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

URDF = Path(__file__).resolve().parent.parent / "urdf" / "paper-3r.urdf"
DT, LAM, K, KS = 0.001, 10.0, 200.0, 1.0  # [s], [1/s], [N s/m], [N]
GAMMA, M_GAIN, N_GAIN = 0.4, 0.8, 0.6
KE, WALL_X = 800.0, 1.0  # [N/m], [m]
MM, BM, KM = 1.0, 40.0, 900.0  # [kg], [N s/m], [N/m]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("plain_log.npz"))
    parser.add_argument("--duration", type=float, default=10.0)
    args = parser.parse_args(argv)
    model = pin.buildModelFromUrdf(str(URDF))
    data, fid = model.createData(), model.getFrameId("ee")
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    steps = round(args.duration / DT)
    t = np.arange(steps + 1) * DT
    ref = np.column_stack((1 + 0.3 * np.cos(np.pi * t), 1 + 0.3 * np.sin(np.pi * t), 0.05 * t))
    vel = np.column_stack((-0.3 * np.pi * np.sin(np.pi * t), 0.3 * np.pi * np.cos(np.pi * t), np.full_like(t, 0.05)))
    acc = np.column_stack((-0.3 * np.pi**2 * np.cos(np.pi * t), -0.3 * np.pi**2 * np.sin(np.pi * t), 0 * t))
    aug = np.zeros((3, 3))
    aug[0, 1], aug[1, 0], aug[1, 1], aug[1, 2] = 1.0, -KM / MM, -BM / MM, 1.0 / MM
    ex = expm(aug * DT)
    phi, gam = ex[:2, :2], ex[:2, 2]
    x_d0 = ref[0].copy()
    x_d0[0] = (KM * ref[0, 0] + KE * WALL_X) / (KM + KE)
    q = np.radians([45.0, 30.0, -90.0])
    for _ in range(50):  # Newton steps onto the start point
        pin.forwardKinematics(model, data, q)
        err = x_d0 - pin.updateFramePlacement(model, data, fid).translation
        q = q + np.linalg.solve(pin.computeFrameJacobian(model, data, q, fid, lwa)[:3], err)
    dx_d0 = vel[0] * np.array([KM / (KM + KE), 1.0, 1.0])  # along the wall's normal the spring pair slows it
    dq = np.linalg.solve(pin.computeFrameJacobian(model, data, q, fid, lwa)[:3], dx_d0)
    eps = np.vstack((ref[0] - x_d0, vel[0] - dx_d0))
    cq = np.linspace(-1.5, 1.5, 7)[:, None] * np.ones(3)
    cz = np.linspace(-1.5, 1.5, 7)[:, None] * np.ones(6)
    wd, wc, wg = np.zeros((3, 3, 7)), np.zeros((3, 3, 7)), np.zeros((3, 7))
    log = {k: np.zeros((steps, 3)) for k in ("x", "x_d", "F_e", "F_x", "q", "dq", "tau")}

    def accel(q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, q)
        depth = pin.updateFramePlacement(model, data, fid).translation[0] - WALL_X
        if depth > 0:
            tau = tau - KE * depth * pin.computeFrameJacobian(model, data, q, fid, lwa)[0]
        return pin.aba(model, data, q, dq, tau)

    for k in range(steps):
        pin.computeJointJacobians(model, data, q)
        x = pin.updateFramePlacement(model, data, fid).translation.copy()
        jac = pin.getFrameJacobian(model, data, fid, lwa)[:3]
        dx = jac @ dq
        f_e = np.array([KE * max(x[0] - WALL_X, 0.0), 0.0, 0.0])
        x_d, dx_d = ref[k] - eps[0], vel[k] - eps[1]
        ddx_d = acc[k] - (f_e - BM * eps[1] - KM * eps[0]) / MM
        e, de = x_d - x, dx_d - dx
        dx_r, r, ddx_r = dx_d + LAM * e, de + LAM * e, ddx_d + LAM * de
        pq = np.exp(-np.sum((cq - q) ** 2, axis=1) / 200.0)
        pz = np.exp(-np.sum((cz - np.r_[q, dq]) ** 2, axis=1) / 200.0)
        f_x = (wd @ pq) @ ddx_r + (wc @ pz) @ dx_r + wg @ pq + f_e + K * r + KS * np.sign(r)
        tau = jac.T @ f_x
        for key, value in (("x", x), ("x_d", x_d), ("F_e", f_e), ("F_x", f_x), ("q", q), ("dq", dq), ("tau", tau)):
            log[key][k] = value
        wd += DT * GAMMA * pq[None, None, :] * (r[:, None] * ddx_r[None, :])[:, :, None]
        wc += DT * M_GAIN * pz[None, None, :] * (r[:, None] * dx_r[None, :])[:, :, None]
        wg += DT * N_GAIN * r[:, None] * pq[None, :]
        h = DT
        a1 = accel(q, dq, tau)
        a2 = accel(q + 0.5 * h * dq, dq + 0.5 * h * a1, tau)
        a3 = accel(q + 0.5 * h * (dq + 0.5 * h * a1), dq + 0.5 * h * a2, tau)
        a4 = accel(q + h * (dq + 0.5 * h * a2), dq + h * a3, tau)
        q = q + h / 6 * (dq + 2 * (dq + 0.5 * h * a1) + 2 * (dq + 0.5 * h * a2) + (dq + h * a3))
        dq = dq + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        eps = phi @ eps + np.outer(gam, f_e)
    np.savez(args.out, **log)
    err = np.linalg.norm(log["x_d"] - log["x"], axis=1)
    print(f"RMS |x_d - x| = {np.sqrt(np.mean(err**2)) * 1e3:.3f} mm, peak F_e = {log['F_e'][:, 0].max():.1f} N")
    return 0


if __name__ == "__main__":
    sys.exit(main())
