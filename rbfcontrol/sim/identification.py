"""Two references for the learned networks, on the held-out states of :mod:`rbfcontrol.sim.heldout`:

- **capacity**: what the networks can represent at all: their weights fitted by least squares to
  Pinocchio's D_x, C_x, G_x on training states drawn by the same protocol (another seed);
- **ceiling**: the best any adaptive law could extract from what the run saw: the weights fitted by least
  squares to the run's own input-output data, ``W Ψ_k ≈ y_k`` with the regressor of each period
  (:class:`rbfcontrol.control.laws.PeriodSample`: finite-difference ẍ at the mid-period state) and
  ``y = F_x − F_e`` (the held command minus the measured contact force).

Both cost seconds (thousands of least-squares rows), so they are computed when asked (``--capacity``, and
always in ``benchmarks/bench_learning.py``), not in every run.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from ..control.fitting import Samples, fit
from ..control.laws import PeriodSample
from ..control.networks import RBFNetworks, regressor
from ..model.robot import Robot
from .heldout import HELDOUT_COUNT, States, heldout_states, relative_errors

FloatArray = npt.NDArray[np.float64]
CAPACITY_TRAINING = 3 * HELDOUT_COUNT  # [-] training states of the capacity fit
MAX_CEILING_ROWS = 20_000  # [-] periods of the run used by the ceiling fit (evenly spread over the run)
CEILING_RIDGE = 1e-8  # [-] ridge of the ceiling fit, relative to the mean diagonal of ΨᵀΨ


def _copy(networks: RBFNetworks) -> RBFNetworks:
    return RBFNetworks(networks.d.layer, networks.c.layer, c_form=networks.c_form)


def capacity(networks: RBFNetworks, robot: Robot, q_log: FloatArray, dq_log: FloatArray, held_out: States, *,
             seed: int) -> dict[str, FloatArray]:
    """Held-out relative errors of the networks' layers fitted to Pinocchio's matrices (module docstring)."""
    train = heldout_states(robot, q_log, dq_log, seed=seed + 1, count=CAPACITY_TRAINING)
    fitted = _copy(networks)
    fit(fitted, Samples(train.q, train.dq, train.dx, train.cx, train.gx))
    return relative_errors(fitted, held_out)


def ceiling(networks: RBFNetworks, robot: Robot, log: dict[str, FloatArray], dt_s: float, held_out: States
            ) -> dict[str, FloatArray]:
    """Held-out relative errors of the networks' layers fitted to the run's own input-output data."""
    q, dq, f_x = log["q"], log["dq"], log["F_x"]
    f_e = log.get("F_e_measured", log["F_e"])
    periods = len(q) - 1
    if periods < 1:
        return relative_errors(_copy(networks), held_out)
    xdot = np.array([robot.jacobian_unchecked(qk) @ dqk for qk, dqk in zip(q, dq, strict=True)])
    rows = np.unique(np.linspace(0, periods - 1, min(periods, MAX_CEILING_ROWS)).round().astype(int))
    samples = [PeriodSample.between(q[k], dq[k], xdot[k], f_e[k], q[k + 1], dq[k + 1], xdot[k + 1], f_e[k + 1],
                                    f_x[k], dt_s) for k in rows]
    fitted = _copy(networks)
    phi_q, phi_c = fitted.activations(np.array([s.q_rad for s in samples]), np.array([s.dq_rad_s for s in samples]))
    psi = regressor(phi_q, phi_c, np.array([s.dx_m_s for s in samples]), np.array([s.ddx_m_s2 for s in samples]))
    targets = np.array([s.force_n for s in samples])
    gram = psi.T @ psi
    ridge = CEILING_RIDGE * float(np.trace(gram)) / gram.shape[0]
    fitted.set_rows(np.linalg.solve(gram + ridge * np.eye(gram.shape[0]), psi.T @ targets).T)
    return relative_errors(fitted, held_out)
