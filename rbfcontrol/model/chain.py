"""Batched kinematics of a serial chain of revolute joints, read from a Pinocchio model: the end-effector
position x, its linear Jacobian J = ∂x/∂q (world axes) and J̇ = dJ/dt, for many joint states in one
compiled call (Pinocchio's Python API has no batched kinematics; one episode's frame placement and Jacobian
cost about 2 µs a call from Python).

The chain is the model's own: joint i sits at ``model.jointPlacements[i]`` in its parent's frame and turns
about its axis ``a_i`` (``JointModelRX/RY/RZ`` or ``JointModelRevoluteUnaligned``); the end-effector frame
sits at its placement in the last joint's frame. With ``ᵒMᵢ = ᵒMᵢ₋₁ (Pᵢ Rot(aᵢ, qᵢ))`` (the order in which
Pinocchio composes them), joint i's origin oᵢ and world axis ωᵢ = ᵒRᵢ aᵢ:

- ``x = ᵒpₙ + ᵒRₙ p_ee``;
- ``Jᵢ = ωᵢ × (x − oᵢ)`` (eq. 2: ẋ = J q̇);
- ``J̇ᵢ = (Ωᵢ₋₁ × ωᵢ) × (x − oᵢ) + ωᵢ × (ẋ − ȯᵢ)`` with ``Ωᵢ₋₁ = Σ_{j<i} ωⱼ q̇ⱼ`` the angular velocity of the link
  that carries joint i and ``ȯᵢ = Σ_{j<i} ωⱼ q̇ⱼ × (oᵢ − oⱼ)`` (eq. 3: ẍ = J q̈ + J̇ q̇).

A second implementation of what :class:`rbfcontrol.model.robot.Robot` asks of Pinocchio, checked against it
to 1e-12 (``tests/test_batch_kinematics.py``); the dynamics stay Pinocchio's. Arms with other joints (a
continuous joint's two coordinates, a prismatic joint, a branching tree) have no :class:`Chain`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from ..compiled import kernel
from .kernels import inverse_3x3

FloatArray = npt.NDArray[np.float64]
_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class Chain:
    """The serial chain of a model (module docstring): joint placements (n, 3, 3) rotations and (n, 3)
    translations [m] in the parent joint's frame, joint axes (n, 3) in their own frames, the end-effector
    frame's position (3,) [m] in the last joint's frame."""

    place_rot: FloatArray
    place_pos: FloatArray
    axes: FloatArray
    ee_pos: FloatArray

    @property
    def n(self) -> int:
        return int(self.axes.shape[0])

    @classmethod
    def of(cls, model: pin.Model, frame_id: int) -> Chain | None:
        """The chain from the universe to frame ``frame_id``, or None when the model is not a serial chain of
        one-angle revolute joints ending at that frame."""
        n = model.njoints - 1
        frame = model.frames[frame_id]
        if n < 1 or frame.parentJoint != n or model.nq != n or model.nv != n:
            return None
        axes = np.empty((n, 3))
        for i in range(1, n + 1):
            joint = model.joints[i]
            if model.parents[i] != i - 1 or joint.nq != 1 or joint.idx_q != i - 1:
                return None
            kind = joint.shortname()
            if kind in _AXES:
                axes[i - 1] = _AXES[kind]
            elif kind == "JointModelRevoluteUnaligned":
                axes[i - 1] = joint.extract().axis
            else:
                return None
        rot = np.array([model.jointPlacements[i].rotation for i in range(1, n + 1)])
        pos = np.array([model.jointPlacements[i].translation for i in range(1, n + 1)])
        return cls(rot, pos, axes, np.array(frame.placement.translation, dtype=float))

    def kinematics(self, q_rad: FloatArray, dq_rad_s: FloatArray | None = None
                   ) -> tuple[FloatArray, FloatArray, FloatArray | None]:
        """x [m] (B, 3), J [m/rad] (B, 3, n) and, given q̇ [rad/s] (B, n), J̇ [m/(rad s)] (B, 3, n) at the joint
        angles q [rad] (B, n)."""
        q = np.ascontiguousarray(q_rad, dtype=float)
        count = q.shape[0]
        x, jac = np.empty((count, 3)), np.empty((count, 3, self.n))
        jdot = np.empty((count, 3, self.n)) if dq_rad_s is not None else np.empty((0, 3, self.n))
        dq = np.ascontiguousarray(dq_rad_s, dtype=float) if dq_rad_s is not None else np.empty((0, self.n))
        chain_batch(self.place_rot, self.place_pos, self.axes, self.ee_pos, q, dq, x, jac, jdot)
        return x, jac, (jdot if dq_rad_s is not None else None)


    def ik_path(self, targets_m: FloatArray, q0_rad: FloatArray, *, tolerance_m: float, damping_m2: float,
                iterations: int, give_up_m: float) -> tuple[FloatArray, FloatArray]:
        """:func:`chain_ik_path`: the angles [rad] (k, n) and residuals [m] (k,) of the targets (N, 3) [m] solved
        in turn from ``q0_rad``, k ≤ N (the last of them the first whose residual exceeds ``give_up_m``)."""
        targets = np.ascontiguousarray(targets_m, dtype=float)
        q_out, residual = np.empty((len(targets), self.n)), np.empty(len(targets))
        solved = chain_ik_path(self.place_rot, self.place_pos, self.axes, self.ee_pos, targets,
                               np.array(q0_rad, dtype=float), tolerance_m, damping_m2, iterations, give_up_m,
                               q_out, residual)
        return q_out[:solved], residual[:solved]


_ONE = "void(f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:], f8[:], f8[:], f8[:, :], f8[:, :], f8[:, :], i8)"


@kernel(_ONE)
def chain_one(place_rot, place_pos, axes, ee_pos, q, dq, x_out, jac_out, jdot_out, work, mode):
    """One state: x into ``x_out``; with ``mode`` >= 1 also J into ``jac_out`` (3, n); with ``mode`` = 2 also
    J̇ (3, n) for the rates ``dq`` into ``jdot_out``. ``work`` (2n, 3) is scratch (joint origins, world axes)."""
    n = q.shape[0]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0  # ᵒRᵢ
    p0, p1, p2 = 0.0, 0.0, 0.0  # ᵒpᵢ
    for i in range(n):
        c, s = math.cos(q[i]), math.sin(q[i])
        ax, ay, az = axes[i, 0], axes[i, 1], axes[i, 2]
        t = 1.0 - c  # Rot(a, q) = c I + s [a]× + (1 - c) a aᵀ
        t00, t01, t02 = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
        t10, t11, t12 = t * ay * ax + s * az, c + t * ay * ay, t * ay * az - s * ax
        t20, t21, t22 = t * az * ax - s * ay, t * az * ay + s * ax, c + t * az * az
        pr = place_rot[i]  # Pᵢ Rot: the joint's rotation in its parent's frame
        l00 = pr[0, 0] * t00 + pr[0, 1] * t10 + pr[0, 2] * t20
        l01 = pr[0, 0] * t01 + pr[0, 1] * t11 + pr[0, 2] * t21
        l02 = pr[0, 0] * t02 + pr[0, 1] * t12 + pr[0, 2] * t22
        l10 = pr[1, 0] * t00 + pr[1, 1] * t10 + pr[1, 2] * t20
        l11 = pr[1, 0] * t01 + pr[1, 1] * t11 + pr[1, 2] * t21
        l12 = pr[1, 0] * t02 + pr[1, 1] * t12 + pr[1, 2] * t22
        l20 = pr[2, 0] * t00 + pr[2, 1] * t10 + pr[2, 2] * t20
        l21 = pr[2, 0] * t01 + pr[2, 1] * t11 + pr[2, 2] * t21
        l22 = pr[2, 0] * t02 + pr[2, 1] * t12 + pr[2, 2] * t22
        u0, u1, u2 = place_pos[i, 0], place_pos[i, 1], place_pos[i, 2]
        p0, p1, p2 = (p0 + r00 * u0 + r01 * u1 + r02 * u2, p1 + r10 * u0 + r11 * u1 + r12 * u2,
                      p2 + r20 * u0 + r21 * u1 + r22 * u2)  # ᵒMᵢ = ᵒMᵢ₋₁ (Pᵢ Rot)
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
            r00 * l00 + r01 * l10 + r02 * l20, r00 * l01 + r01 * l11 + r02 * l21, r00 * l02 + r01 * l12 + r02 * l22,
            r10 * l00 + r11 * l10 + r12 * l20, r10 * l01 + r11 * l11 + r12 * l21, r10 * l02 + r11 * l12 + r12 * l22,
            r20 * l00 + r21 * l10 + r22 * l20, r20 * l01 + r21 * l11 + r22 * l21, r20 * l02 + r21 * l12 + r22 * l22)
        work[i, 0], work[i, 1], work[i, 2] = p0, p1, p2
        work[n + i, 0] = r00 * ax + r01 * ay + r02 * az
        work[n + i, 1] = r10 * ax + r11 * ay + r12 * az
        work[n + i, 2] = r20 * ax + r21 * ay + r22 * az
    e0, e1, e2 = ee_pos[0], ee_pos[1], ee_pos[2]
    x0 = p0 + r00 * e0 + r01 * e1 + r02 * e2
    x1 = p1 + r10 * e0 + r11 * e1 + r12 * e2
    x2 = p2 + r20 * e0 + r21 * e1 + r22 * e2
    x_out[0], x_out[1], x_out[2] = x0, x1, x2
    if mode < 1:
        return
    v0, v1, v2 = 0.0, 0.0, 0.0  # ẋ = J q̇ (mode 2)
    for i in range(n):
        w0, w1, w2 = work[n + i, 0], work[n + i, 1], work[n + i, 2]
        d0, d1, d2 = x0 - work[i, 0], x1 - work[i, 1], x2 - work[i, 2]
        jac_out[0, i] = w1 * d2 - w2 * d1  # ωᵢ × (x − oᵢ)
        jac_out[1, i] = w2 * d0 - w0 * d2
        jac_out[2, i] = w0 * d1 - w1 * d0
        if mode == 2:
            v0 += jac_out[0, i] * dq[i]
            v1 += jac_out[1, i] * dq[i]
            v2 += jac_out[2, i] * dq[i]
    if mode < 2:
        return
    s0, s1, s2 = 0.0, 0.0, 0.0  # Ωᵢ₋₁
    for i in range(n):
        w0, w1, w2 = work[n + i, 0], work[n + i, 1], work[n + i, 2]
        o0, o1, o2 = 0.0, 0.0, 0.0  # ȯᵢ
        for j in range(i):
            wj0, wj1, wj2 = work[n + j, 0], work[n + j, 1], work[n + j, 2]
            b0, b1, b2 = work[i, 0] - work[j, 0], work[i, 1] - work[j, 1], work[i, 2] - work[j, 2]
            o0 += dq[j] * (wj1 * b2 - wj2 * b1)
            o1 += dq[j] * (wj2 * b0 - wj0 * b2)
            o2 += dq[j] * (wj0 * b1 - wj1 * b0)
        a0, a1, a2 = s1 * w2 - s2 * w1, s2 * w0 - s0 * w2, s0 * w1 - s1 * w0  # ω̇ᵢ = Ωᵢ₋₁ × ωᵢ
        d0, d1, d2 = x0 - work[i, 0], x1 - work[i, 1], x2 - work[i, 2]
        g0, g1, g2 = v0 - o0, v1 - o1, v2 - o2
        jdot_out[0, i] = (a1 * d2 - a2 * d1) + (w1 * g2 - w2 * g1)
        jdot_out[1, i] = (a2 * d0 - a0 * d2) + (w2 * g0 - w0 * g2)
        jdot_out[2, i] = (a0 * d1 - a1 * d0) + (w0 * g1 - w1 * g0)
        s0, s1, s2 = s0 + w0 * dq[i], s1 + w1 * dq[i], s2 + w2 * dq[i]


@kernel("void(f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:, :], f8[:, :], f8[:, :, :], f8[:, :, :])")
def chain_batch(place_rot, place_pos, axes, ee_pos, q, dq, x_out, jac_out, jdot_out):
    """:func:`chain_one` for every row of ``q`` (B, n): x (B, 3), J (B, 3, n) and, when ``dq`` has B rows, J̇."""
    n = q.shape[1]
    mode = 2 if dq.shape[0] == q.shape[0] else 1
    work = np.empty((2 * n, 3))
    for b in range(q.shape[0]):
        if mode == 2:
            chain_one(place_rot, place_pos, axes, ee_pos, q[b], dq[b], x_out[b], jac_out[b], jdot_out[b], work, 2)
        else:
            chain_one(place_rot, place_pos, axes, ee_pos, q[b], q[b], x_out[b], jac_out[b], jac_out[b], work, 1)


_IK_PATH = "i8(f8[:, :, :], f8[:, :], f8[:, :], f8[:], f8[:, :], f8[:], f8, f8, i8, f8, f8[:, :], f8[:])"


@kernel(_IK_PATH)
def chain_ik_path(place_rot, place_pos, axes, ee_pos, targets, q0, tolerance, damping, iterations, give_up,
                  q_out, residual_out):
    """Damped least squares (:func:`rbfcontrol.sim.feasibility.inverse_kinematics` without a posture, step for
    step: ``δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e`` capped at 0.5 rad, stopping below ``tolerance`` [m] or after
    ``iterations``) at each target (N, 3) [m] in turn, each from the previous solution (the first from ``q0``):
    angles into ``q_out`` (N, n), residuals [m] into ``residual_out``. Stops after the first target whose
    residual exceeds ``give_up`` [m]; returns how many targets it solved (the rows written)."""
    n = q0.shape[0]
    q = q0.copy()
    x, jac, work = np.empty(3), np.empty((3, n)), np.empty((2 * n, 3))
    a, a_inv = np.empty((3, 3)), np.empty((3, 3))
    for i in range(targets.shape[0]):
        residual = np.inf
        for _ in range(iterations):
            chain_one(place_rot, place_pos, axes, ee_pos, q, q, x, jac, jac, work, 1)
            e0, e1, e2 = targets[i, 0] - x[0], targets[i, 1] - x[1], targets[i, 2] - x[2]
            residual = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if residual < tolerance:
                break
            for r in range(3):  # J Jᵀ + λ² I
                for c in range(3):
                    acc = damping if r == c else 0.0
                    for k in range(n):
                        acc += jac[r, k] * jac[c, k]
                    a[r, c] = acc
            inverse_3x3(a, a_inv)  # positive definite: λ² > 0
            y0 = a_inv[0, 0] * e0 + a_inv[0, 1] * e1 + a_inv[0, 2] * e2
            y1 = a_inv[1, 0] * e0 + a_inv[1, 1] * e1 + a_inv[1, 2] * e2
            y2 = a_inv[2, 0] * e0 + a_inv[2, 1] * e1 + a_inv[2, 2] * e2
            norm2 = 0.0
            for k in range(n):
                step = jac[0, k] * y0 + jac[1, k] * y1 + jac[2, k] * y2
                work[k, 0] = step
                norm2 += step * step
            scale = 0.5 / math.sqrt(norm2) if math.sqrt(norm2) > 0.5 else 1.0
            for k in range(n):
                q[k] += work[k, 0] * scale
        q_out[i] = q
        residual_out[i] = residual
        if residual > give_up:
            return i + 1
    return targets.shape[0]

