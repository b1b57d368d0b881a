"""The logs of three short runs against arrays stored once (``tests/data/reference_runs.npz``): a change
that is meant to move no result (a new layout, a faster loop) cannot change one beyond rounding.

The stored arrays are 2 s of ``paper`` (rbf and exact) and ``paper-tuned`` (rbf) at 1 kHz, written by
``python tests/data/make_reference_runs.py``: first before the package was laid out by concept (the layout
reproduced them bit for bit), then once more when the workspace matrices became the general
operational-space formulas, which moved the 3-joint results by at most 4.4e-16 m in position and 8.1e-13 N
in force. The plant's ABA in Pinocchio's WORLD convention (the speed issue; LOCAL before) moved them by at most
1.3e-15 m in position and 1.5e-12 N in force, the stored arrays kept.

The tolerances are set by how much 2 s of each closed loop amplifies a last-bit difference, which is what another
CPU makes (its libm and SIMD paths): measured by ``python tests/last_bits.py``, which reruns each with its inputs
scaled by 1 ± 1e-15 and 1 ± 4e-15 (pin 4.1, NumPy 2.4, an AMD EPYC). ``paper`` (rbf and exact) moved by at most
6.2e-15 m in position and 4.4e-12 N in force: the tolerances, 1e-9 m and 1e-6 N, leave five orders of magnitude.
``paper-tuned``'s robust term is k_s sgn(r) (no boundary layer): where r crosses zero within round-off the sign,
and 1 N of force for one period, goes either way, and its runs moved by up to 8.6e-8 m, 1.6e-5 N of F_e and
2.4e-4 N of F_x: its tolerances are ten times those. A nudged rerun must hold them too
(``test_a_run_whose_inputs_moved_by_their_last_bits_still_reproduces_the_stored_log``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

sys.path.insert(0, str(Path(__file__).with_name("data")))
from last_bits import nudged
from make_reference_runs import DURATION_S, KEYS, RUNS

STORED = Path(__file__).with_name("data") / "reference_runs.npz"
#: Tolerance per logged quantity, in its unit: positions [m], forces [N], angles [rad], rates [rad/s],
#: torques [N m], and the Frobenius norms of learned-minus-true matrices [kg, kg/s, N].
SMOOTH = {"t": 0.0, "x_c": 1e-9, "x_d": 1e-9, "x": 1e-9, "F_e": 1e-6, "F_x": 1e-6, "q": 1e-9, "dq": 1e-7,
          "tau": 1e-6, "err_Dx": 1e-6, "err_Cx": 1e-6, "err_Gx": 1e-6}
#: paper-tuned's sgn(r): ten times the largest change of a nudged rerun (module docstring), in the same units.
SWITCHING = {"t": 0.0, "x_c": 1e-9, "x_d": 2e-7, "x": 1e-6, "F_e": 2e-4, "F_x": 3e-3, "q": 1e-6, "dq": 3e-5,
             "tau": 3e-3, "err_Dx": 1e-3, "err_Cx": 4e-2, "err_Gx": 2e-2}
TOLERANCE = {("paper", "rbf"): SMOOTH, ("paper", "exact"): SMOOTH, ("paper-tuned", "rbf"): SWITCHING}


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(STORED, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _assert_stored(log: dict[str, np.ndarray], stored: dict[str, np.ndarray], scenario: str, controller: str) -> None:
    tolerance = TOLERANCE[scenario, controller]
    assert set(tolerance) == set(KEYS)
    for key in KEYS:  # NaN (nothing learned) must stay NaN
        np.testing.assert_allclose(log[key], stored[f"{scenario}/{controller}/{key}"], rtol=0.0,
                                   atol=tolerance[key], err_msg=key)


@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_short_run_reproduces_the_stored_log(stored: dict[str, np.ndarray], scenario: str, controller: str) -> None:
    sc = Scenario.load(scenario).with_overrides(controller=controller, duration_s=DURATION_S)
    _assert_stored(simulate(sc).log, stored, scenario, controller)


@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_a_run_whose_inputs_moved_by_their_last_bits_still_reproduces_the_stored_log(
        stored: dict[str, np.ndarray], scenario: str, controller: str) -> None:
    """Another CPU, made here: every input of the run scaled by 1 + 1e-15 (tests/last_bits.py). The run does move
    (the nudge reaches the arithmetic), and stays within the stored log's tolerances."""
    base = Scenario.load(scenario)
    plain, moved = (simulate(s.with_overrides(controller=controller, duration_s=DURATION_S)).log
                    for s in (base, nudged(base)))
    assert not np.array_equal(plain["x"], moved["x"])
    _assert_stored(moved, stored, scenario, controller)


def _without_chain(monkeypatch: pytest.MonkeyPatch) -> None:
    """No arm has a :class:`~rbfcontrol.model.chain.Chain` from now on: the after-run pass goes state by state."""
    from rbfcontrol.model.chain import Chain

    monkeypatch.setattr(Chain, "of", classmethod(lambda cls, model, frame_id: None))


def _assert_same_matrices(fast: dict[str, np.ndarray], slow: dict[str, np.ndarray]) -> None:
    """The same true D_x, C_x, G_x to round-off (1e-12 of the largest entry), NaN at the same steps."""
    for key in ("Dx", "Cx", "Gx"):
        assert np.array_equal(np.isnan(fast[key]), np.isnan(slow[key])), key
        np.testing.assert_allclose(fast[key], slow[key], rtol=0.0, atol=1e-12 * np.nanmax(np.abs(slow[key])),
                                   err_msg=key)


@pytest.mark.parametrize(("scenario", "duration_s"), [("paper-tuned", 0.5), ("excite", 0.5)])
def test_the_true_matrices_in_blocks_after_the_run_equal_pinocchios_state_by_state_calls(
        monkeypatch: pytest.MonkeyPatch, scenario: str, duration_s: float) -> None:
    """The learned-vs-true log's true D_x, C_x, G_x of a compiled run come from the C++ model after the run; on the
    reference path's after-run pass, from RNEA columns in blocks (:class:`rbfcontrol.model.true_matrices.TrueMatrices`;
    C by polarization), or without a chain from crba, computeCoriolisMatrix and computeGeneralizedGravity state by
    state. The three must give the same matrices to round-off at the run's states, with NaN at the same steps (the C++
    model and the calls state by state run the same Pinocchio algorithms, and may agree to the bit)."""
    from rbfcontrol.sim.true_log import true_after_run

    run = simulate(Scenario.load(scenario).with_overrides(duration_s=duration_s))
    assert run.meta["engine"]["path"] == "compiled"
    q, dq = run.log["q"], run.log["dq"]
    passes = []
    for blocks in (True, False):
        if not blocks:
            _without_chain(monkeypatch)
        mats = {key: np.full((len(q), 3, 3) if key != "Gx" else (len(q), 3), np.nan) for key in ("Dx", "Cx", "Gx")}
        true_after_run(run.robot, None, q, dq, mats)
        passes.append(mats)
    blocks_pass, by_state = passes
    _assert_same_matrices(run.matrices, by_state)
    _assert_same_matrices(blocks_pass, by_state)
    for key in ("Dx", "Cx"):
        assert not np.array_equal(blocks_pass[key], by_state[key]), key  # two computations, not one twice


def test_after_the_run_states_whose_jacobian_is_too_ill_conditioned_are_left_out_by_both_paths(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """With the bound on cond(J) lowered to 7.8 after a run whose J ranged over cond 4.8-8.0, some logged states
    exceed it: both paths must leave exactly those without true matrices (the SVD decides where the kernel's
    upper bound, up to 9.0 on this log, does not prove a state within it) and agree on all the others."""
    from rbfcontrol.sim.true_log import true_after_run

    result = simulate(Scenario.load("paper-tuned").with_overrides(duration_s=0.5))
    robot, q, dq = result.robot, result.log["q"], result.log["dq"]
    robot.max_condition = 7.8
    cond = np.array([np.linalg.cond(robot.jacobian(row)) for row in q])
    paths = {}
    for name in ("blocks", "state by state"):
        if name == "state by state":
            _without_chain(monkeypatch)
        mats = {key: np.full((len(q), 3, 3) if key != "Gx" else (len(q), 3), np.nan) for key in ("Dx", "Cx", "Gx")}
        true_after_run(robot, None, q, dq, mats)
        paths[name] = mats
    left_out = np.isnan(paths["blocks"]["Dx"][:, 0, 0])
    assert 0 < left_out.sum() < len(q) and np.array_equal(left_out, cond > 7.8)
    _assert_same_matrices(paths["blocks"], paths["state by state"])
