"""The three GL networks of the controller (eqs. 10-15): D̂_x and Ĝ_x on q, Ĉ_x on z = [q; q̇] or linear in q̇.

- ``D̂_x[k, j] = Σ_l W_D[k, j, l] ξ_l(q)`` (eq. 10), ``Ĝ_x[k] = Σ_l W_G[k, l] η_l(q)`` (eq. 12), on one layer of
  Gaussians on q (n inputs);
- Ĉ_x in one of two forms (``c_form``):
  - ``"z"``, the paper's eq. (11): ``Ĉ_x[k, j] = Σ_l W_C[k, j, l] ξ_l(z)`` on a layer on z = [q; q̇] (2n inputs);
  - ``"linear_dq"``, beyond the paper: ``Ĉ_x[k, j] = Σ_i q̇_i Σ_l W_C[k, j, i, l] ξ_l(q)``, linear in q̇ as the
    true C_x is (eq. 7: C and J̇ are linear in q̇), on a layer on q (n inputs). In the flat layout its weights
    are (3, 3, n · l_c) against the activations ``ψ[i l_c + l] = q̇_i ξ_l(q)``, so that both forms share one
    arithmetic: ``Ĉ_x[k, j] = Σ_m W_C[k, j, m] ψ_m``.

All weights live in one flat buffer (``flat``) that the approximators view, so that an adaptive law advances
them in one operation and their norm is one dot product.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import InputError
from .rbf import GaussianLayer

FloatArray = npt.NDArray[np.float64]
C_FORMS = ("z", "linear_dq")


@dataclass
class Approximator:
    """One network: its Gaussian layer and its weights (a view into the shared flat buffer)."""

    layer: GaussianLayer
    weights: FloatArray


class RBFNetworks:
    """D̂_x, Ĉ_x, Ĝ_x (module docstring) on ``layer_q`` (n inputs) and ``layer_c`` (2n inputs for ``c_form = "z"``,
    n for ``"linear_dq"``); ``flat`` the initial weights (zeros if None)."""

    def __init__(self, layer_q: GaussianLayer, layer_c: GaussianLayer, flat: FloatArray | None = None,
                 c_form: str = "z") -> None:
        if c_form not in C_FORMS:
            raise InputError(f"must be one of {', '.join(C_FORMS)}, got {c_form!r}", key="controller.rbf.c_form")
        n = layer_q.dim
        want = 2 * n if c_form == "z" else n
        if layer_c.dim != want:
            raise InputError(f"the Ĉ_x layer of form {c_form!r} takes {want} inputs, got {layer_c.dim}",
                             key="controller.rbf")
        self.n, self.c_form = n, c_form
        lq = layer_q.size
        self.c_size = layer_c.size if c_form == "z" else n * layer_c.size  # activations of Ĉ_x
        self.sizes = (9 * lq, 9 * self.c_size, 3 * lq)
        self.flat = np.zeros(sum(self.sizes)) if flat is None else np.array(flat, dtype=float)
        if self.flat.shape != (sum(self.sizes),):
            raise ValueError(f"flat weights must have {sum(self.sizes)} entries, got {self.flat.shape}")
        wd, wc, wg = self.split(self.flat)
        self.d, self.c, self.g = Approximator(layer_q, wd), Approximator(layer_c, wc), Approximator(layer_q, wg)

    def split(self, flat: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Views (3, 3, l_q), (3, 3, c_size), (3, l_q) of a flat buffer laid out like ``self.flat``."""
        a, b, _ = self.sizes
        return flat[:a].reshape(3, 3, a // 9), flat[a:a + b].reshape(3, 3, self.c_size), flat[a + b:].reshape(3, a // 9)

    def activations(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """φ_q (N, l_q) and the Ĉ_x activations (N, c_size) at states q, q̇ (N, n) (or one state, (n,))."""
        q, dq = np.atleast_2d(q_rad), np.atleast_2d(dq_rad_s)
        phi_q = _gaussians(self.d.layer, q)
        if self.c_form == "z":
            phi_c = _gaussians(self.c.layer, np.hstack((q, dq)))
        else:  # ψ[i l_c + l] = q̇_i ξ_l(q)
            phi_c = (dq[:, :, None] * _gaussians(self.c.layer, q)[:, None, :]).reshape(len(q), -1)
        return phi_q, phi_c

    def matrices(self, q_rad: npt.ArrayLike, dq_rad_s: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """D̂_x [kg] (3×3), Ĉ_x [kg/s] (3×3), Ĝ_x [N] (3,) at one state; with (N, n) states, stacked (N, ...)."""
        q, dq = np.asarray(q_rad, dtype=float), np.asarray(dq_rad_s, dtype=float)
        phi_q, phi_c = self.activations(q, dq)
        # eq. 13-15
        d_hat = np.einsum("kjl,nl->nkj", self.d.weights, phi_q)
        c_hat = np.einsum("kjl,nl->nkj", self.c.weights, phi_c)
        g_hat = phi_q @ self.g.weights.T
        if q.ndim == 1:
            return d_hat[0], c_hat[0], g_hat[0]
        return d_hat, c_hat, g_hat

    def rows(self) -> FloatArray:
        """The weights as 3 rows (3, p), p = 3 l_q + 3 c_size + l_q: row k predicts the k-th component of
        ``D̂_x ẍ + Ĉ_x ẋ + Ĝ_x`` from the regressor of :func:`regressor` (a copy)."""
        wd, wc, wg = self.split(self.flat)
        return np.hstack((wd.reshape(3, -1), wc.reshape(3, -1), wg))

    def set_rows(self, rows: FloatArray) -> None:
        """Write (3, p) rows (:meth:`rows`) back into the flat buffer."""
        wd, wc, wg = self.split(self.flat)
        a, b = wd[0].size, wc[0].size
        wd[...] = rows[:, :a].reshape(wd.shape)
        wc[...] = rows[:, a:a + b].reshape(wc.shape)
        wg[...] = rows[:, a + b:]


def regressor(phi_q: FloatArray, phi_c: FloatArray, dx_m_s: FloatArray, ddx_m_s2: FloatArray) -> FloatArray:
    """Ψ (N, p): ``rows() @ Ψᵀ = D̂_x ẍ + Ĉ_x ẋ + Ĝ_x`` for activations (N, l_q), (N, c_size) and ẋ, ẍ (N, 3)."""
    count = phi_q.shape[0]
    return np.hstack(((np.atleast_2d(ddx_m_s2)[:, :, None] * phi_q[:, None, :]).reshape(count, -1),
                      (np.atleast_2d(dx_m_s)[:, :, None] * phi_c[:, None, :]).reshape(count, -1), phi_q))


def _gaussians(layer: GaussianLayer, u: FloatArray) -> FloatArray:
    """Activations (N, l) of ``layer`` at the inputs (N, m)."""
    diff = u[:, None, :] - layer.centres[None, :, :]
    return np.exp(np.einsum("nlm,nlm->nl", diff, diff) * layer.neg_half_inv_b2)
