"""Offline least-squares fits of the GL RBF networks to Pinocchio's D_x, C_x, G_x.

What can the networks represent at all, independent of the adaptive law? Given states and the true
workspace matrices there (eqs. 6-8; :func:`rbfcontrol.sim.sampling.tube_samples` draws them around a
path), solve for the weights by ridge-regularised least squares, one weight vector per matrix element
(eqs. 10-12):
``D_x,kj(q) ≈ Q_kjᵀ ξ(q)``, ``C_x,kj(z) ≈ A_kjᵀ ξ(z)``, ``G_x,k(q) ≈ B_kᵀ η(q)``. The fit also serves as
a warm start for the adaptive controller.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .networks import RBFNetworks

FloatArray = npt.NDArray[np.float64]
#: Ridge parameter [-], relative to the mean diagonal of ΦᵀΦ: keeps the b = 10 layers (nearly equal
#: columns) solvable without changing well-posed fits.
RIDGE = 1e-10


@dataclass
class Samples:
    """States and Pinocchio's workspace matrices there: q, dq (N, n) [rad, rad/s]; dx (N, 3, 3) [kg],
    cx (N, 3, 3) [kg/s], gx (N, 3) [N]."""

    q: FloatArray
    dq: FloatArray
    dx: FloatArray
    cx: FloatArray
    gx: FloatArray


def activations(networks: RBFNetworks, samples: Samples) -> tuple[FloatArray, FloatArray]:
    """Design matrices Φ_q (N, l_q) on q and Φ_c (N, c_size) of Ĉ_x (on z = [q; q̇], or q̇ ⊗ ξ(q))."""
    return networks.activations(samples.q, samples.dq)


def _ridge(phi: FloatArray, targets: FloatArray, ridge: float) -> FloatArray:
    gram = phi.T @ phi
    lam = ridge * float(np.trace(gram)) / gram.shape[0]
    return np.linalg.solve(gram + lam * np.eye(gram.shape[0]), phi.T @ targets)


def fit(networks: RBFNetworks, samples: Samples, *, ridge: float = RIDGE) -> None:
    """Set ``networks``' weights to the least-squares fit of ``samples`` (in place)."""
    phi_q, phi_z = activations(networks, samples)
    count = len(samples.q)
    wd, wc, wg = networks.split(networks.flat)
    wd[...] = _ridge(phi_q, samples.dx.reshape(count, 9), ridge).T.reshape(wd.shape)
    wc[...] = _ridge(phi_z, samples.cx.reshape(count, 9), ridge).T.reshape(wc.shape)
    wg[...] = _ridge(phi_q, samples.gx, ridge).T.reshape(wg.shape)


def relative_errors(networks: RBFNetworks, samples: Samples) -> dict[str, FloatArray]:
    """Per-sample relative Frobenius errors ‖M̂ - M‖/‖M‖ of D_x, C_x, G_x (N,) each."""
    phi_q, phi_z = activations(networks, samples)
    wd, wc, wg = networks.split(networks.flat)
    d_hat = np.einsum("kjl,nl->nkj", wd, phi_q)
    c_hat = np.einsum("kjl,nl->nkj", wc, phi_z)
    g_hat = phi_q @ wg.T

    def rel(est: FloatArray, true: FloatArray, axes: tuple[int, ...]) -> FloatArray:
        return np.sqrt(np.sum((est - true) ** 2, axis=axes)) / np.maximum(np.sqrt(np.sum(true**2, axis=axes)),
                                                                           1e-12)

    return {"Dx": rel(d_hat, samples.dx, (1, 2)), "Cx": rel(c_hat, samples.cx, (1, 2)),
            "Gx": rel(g_hat, samples.gx, (1,))}
