"""The closed loop on the paper's task (Sect. 4): tracking of the impedance trajectory, the contact force
per turn, no force jump at contact, the wall pushing the arm back, learning on ``paper-tuned``,
reproducibility, the printed DH table, and runs that fail midway keeping their log.

Each 10 s run (1-2 s of wall time) is simulated once, in a module-scoped fixture, and shared.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scenario_text import edited, scenario_text

from rbfcontrol.control.controllers import Controller, Gains, Measurement
from rbfcontrol.control.impedance import quasi_static_force
from rbfcontrol.errors import SimulationError
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

QUASI_STATIC_PEAK_N = 900.0 * 800.0 / (900.0 + 800.0) * 0.3  # K_m K_e/(K_m + K_e) · 0.3 m = 127.06 N
QUASI_STATIC_DEPTH_M = (900.0 * 1.3 + 800.0 * 1.0) / (900.0 + 800.0) - 1.0  # x_d - x_e at x_c = 1.3 m: 0.159
PEAK_TOL = 0.02  # [-] each turn's peak within 2 % of the quasi-static peak (issue)
EXACT_RMS_BOUND_M = 0.5e-3  # [m] the exact-model controller tracks x_d to under 0.5 mm RMS (issue)
OVERSHOOT_BOUND_M = 2e-3  # [m] how far past the quasi-static depth the arm may go (dynamic lag)
#: The largest per-step change of |F_e| the wall can produce without a jump: entering the wall at the
#: reference's full speed R ω, |F_e| grows by K_e R ω dt = 800 · 0.3π · 0.001 = 0.754 N per step.
#: The bound is that rate with a margin of 2.
JUMP_MARGIN = 2.0
TUNED_RATIO_BOUND = 2.0  # rbf's RMS over the last 2 s within 2× the exact model's (issue)
#: [-] the paper's rbf (b = 10: adaptive constants) against pd, same scenario, RMS |x_d - x| over the last
#: 2 s, when the learned constants have had 8 s: measured 0.779. What learns less fails: a third of the
#: paper's Γ, M, N gives 0.924, a tenth 0.974, nothing learned (Γ = M = N = 0, which is pd) 1.000.
PAPER_RBF_OVER_PD_BOUND = 0.85
GX_WINDOW_S = 4.0  # [s] the last two turns of the spiral: a window that does not depend on where the run ends
#: [-] mean over GX_WINDOW_S of ‖Ĝ_x - G_x‖_F / ‖G_x‖_F on paper-tuned: measured 0.182 (0.182-0.189 for a
#: run ending anywhere in 8-10 s; at the last sample alone it swings from 4.5 % to 23 %). A measured bound:
#: no other reference exists until the run reports a held-out learning error. Ĝ_x = 0 gives 1.0, and Ĝ_x
#: held at the true G_x of the last sample (0 % there, all the old single-sample check saw) gives 0.248.
TUNED_GX_MEAN_BOUND = 0.22
FREE_SETTLE_S = 0.5  # [s] after leaving the wall, x_d is back on x_c (decay e^(-20 t): 4.5e-5 of the offset)
FREE_TOL_M = 1e-4  # [m]
PAPER_TURNS = 6  # contact intervals in 10 s: around t = 0, 2, 4, 6, 8, 10 s (x_c > 1 for cos(πt) > 0)


def _scenario_from_text(text: str, tmp_path: Path, name: str = "variant.toml") -> Scenario:
    path = tmp_path / name
    path.write_text(text)
    return Scenario.load(path)


@pytest.fixture(scope="module")
def paper() -> Scenario:
    return Scenario.load("paper")


@pytest.fixture(scope="module")
def paper_runs(paper: Scenario) -> dict[str, Result]:
    """The three controllers on the paper scenario, 10 s each."""
    return {kind: simulate(paper, kind) for kind in ("exact", "rbf", "pd")}


@pytest.fixture(scope="module")
def tuned_runs() -> dict[str, Result]:
    tuned = Scenario.load("paper-tuned")
    return {kind: simulate(tuned, kind) for kind in ("exact", "rbf")}


def _impedance_error(result: Result) -> np.ndarray:
    return np.linalg.norm(result.log["x_d"] - result.log["x"], axis=1)


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(values**2)))


def contact_intervals(force_n: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [start, end) of the log rows in contact (|F_e| > 0)."""
    inside = np.r_[False, np.linalg.norm(force_n, axis=1) > 0.0, False]
    starts = np.flatnonzero(~inside[:-1] & inside[1:])
    ends = np.flatnonzero(inside[:-1] & ~inside[1:])
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def max_force_step_n(result: Result) -> float:
    """The largest change of |F_e| [N] between two consecutive control steps."""
    return float(np.abs(np.diff(np.linalg.norm(result.log["F_e"], axis=1))).max())


def _jump_bound_n(scenario: Scenario) -> float:
    wall, ref = scenario.wall, scenario.trajectory
    assert wall is not None
    return JUMP_MARGIN * wall.stiffness_n_m * ref.radius_m * abs(ref.omega_rad_s) * scenario.dt_s


# --- the paper scenario ----------------------------------------------------------------------------
def test_paper_scenario_holds_the_papers_numbers(paper: Scenario) -> None:
    assert paper.wall is not None
    wall = paper.wall
    assert (wall.position_m, wall.stiffness_n_m, tuple(wall.normal)) == (1.0, 800.0, (1.0, 0.0, 0.0))
    imp = paper.impedance
    assert (imp.mass_kg, imp.damping_n_s_m, imp.stiffness_n_m) == (1.0, 40.0, 900.0)
    ref = paper.trajectory
    assert (ref.center_m, ref.radius_m, ref.omega_rad_s, ref.z_rate_m_s) == ((1, 1, 0), 0.3, np.pi, 0.05)
    a = paper.adaptation
    assert (a.gamma, a.m, a.n) == (0.4, 0.8, 0.6)
    assert (paper.duration_s, paper.dt_s) == (10.0, 0.001)
    assert (paper.controller, paper.start) == ("rbf", "equilibrium")


def test_exact_model_tracks_the_impedance_trajectory_to_under_half_a_millimetre(
        paper_runs: dict[str, Result]) -> None:
    result = paper_runs["exact"]
    assert len(result.log["t"]) == 10_000 and result.stopped is None
    assert _rms(_impedance_error(result)) < EXACT_RMS_BOUND_M
    assert result.metrics["rms_impedance_error_m"] == pytest.approx(_rms(_impedance_error(result)), rel=1e-12)


def _last_2s_rms_m(result: Result) -> float:
    t = result.log["t"]
    rms = _rms(_impedance_error(result)[t >= t[-1] - 2.0])
    assert result.metrics["rms_impedance_error_last_2s_m"] == pytest.approx(rms, rel=1e-12)
    return rms


def test_rbf_with_the_papers_gains_removes_over_15_percent_of_pds_error_once_it_has_learned(
        paper_runs: dict[str, Result]) -> None:
    rbf, pd, exact = (_last_2s_rms_m(paper_runs[k]) for k in ("rbf", "pd", "exact"))
    assert rbf < PAPER_RBF_OVER_PD_BOUND * pd
    assert exact < rbf  # and the exact model beats both


def test_a_third_of_the_papers_adaptation_gains_learns_too_little_to_pass_for_the_papers_rbf(
        paper: Scenario, paper_runs: dict[str, Result]) -> None:
    """The old check (RMS over the whole run below pd's) passed this slower learner: 5.71 mm < 5.93 mm."""
    a = paper.adaptation
    slow = dataclasses.replace(paper, adaptation=dataclasses.replace(a, gamma=a.gamma / 3, m=a.m / 3, n=a.n / 3))
    result = simulate(slow, "rbf")
    assert _rms(_impedance_error(result)) < _rms(_impedance_error(paper_runs["pd"]))  # what the old check saw
    assert _last_2s_rms_m(result) > PAPER_RBF_OVER_PD_BOUND * _last_2s_rms_m(paper_runs["pd"])


@pytest.mark.parametrize("controller", ["rbf", "pd", "exact"])
def test_contact_force_peaks_within_two_percent_of_127_n_every_turn(controller: str,
                                                                     paper_runs: dict[str, Result]) -> None:
    log = paper_runs[controller].log
    intervals = contact_intervals(log["F_e"])
    assert len(intervals) == PAPER_TURNS
    force = np.linalg.norm(log["F_e"], axis=1)
    for turn, (start, end) in enumerate(intervals):
        peak = force[start:end].max()
        assert abs(peak / QUASI_STATIC_PEAK_N - 1.0) < PEAK_TOL, (turn, log["t"][start], peak)
        assert abs(log["t"][start + int(np.argmax(force[start:end]))] - 2.0 * turn) < 0.1  # at cos(πt) = 1


@pytest.mark.parametrize("controller", ["rbf", "pd", "exact"])
def test_contact_force_has_no_jump_at_contact(controller: str, paper: Scenario,
                                              paper_runs: dict[str, Result]) -> None:
    result = paper_runs[controller]
    assert max_force_step_n(result) < _jump_bound_n(paper)
    # the run starts in balance against the wall: the quasi-static force, not the 240 N of x_c(0)
    force0 = float(np.linalg.norm(result.log["F_e"][0]))
    assert force0 == pytest.approx(QUASI_STATIC_PEAK_N, rel=1e-6)


def test_verbatim_start_inside_the_wall_steps_the_force_to_240_n_at_t0(paper: Scenario,
                                                                       tmp_path: Path) -> None:
    """The paper's x(0) = x_c(0) = 1.3 m puts the arm 0.3 m into the wall: 800 N/m × 0.3 m = 240 N at
    t = 0 (from 0 N before the run), 113 N above the balance the ``equilibrium`` start gives, and the
    impedance model's transient then moves |F_e| faster than contact at full speed ever does."""
    text = edited(scenario_text("paper"), 'start = "equilibrium"', 'start = "reference"')
    verbatim = _scenario_from_text(text, tmp_path).with_overrides(duration_s=1.0)
    assert verbatim.start == "reference"
    result = simulate(verbatim)
    force0 = float(np.linalg.norm(result.log["F_e"][0]))
    assert force0 == pytest.approx(800.0 * 0.3, rel=1e-9)
    assert force0 - QUASI_STATIC_PEAK_N > 100.0
    assert max_force_step_n(result) > _jump_bound_n(paper)


def test_wall_pushes_the_arm_back_so_it_never_goes_much_past_the_quasi_static_depth(
        paper_runs: dict[str, Result]) -> None:
    """τ_ext = -Jᵀ F_e: were the sign wrong, the wall would pull the arm in (and the F_e feed-forward of
    eq. 21 would push it further). The logged F_e is the wall's K_e δ along +x, zero elsewhere."""
    for result in paper_runs.values():
        log = result.log
        assert log["x"][:, 0].max() < 1.0 + QUASI_STATIC_DEPTH_M + OVERSHOOT_BOUND_M
        depth = np.maximum(log["x"][:, 0] - 1.0, 0.0)
        np.testing.assert_allclose(log["F_e"][:, 0], 800.0 * depth, rtol=1e-12, atol=1e-12)
        assert np.all(log["F_e"][:, 1:] == 0.0)


class SpringToTarget(Controller):
    """Not one of the paper's: ``F_x = G_x + K_p (x_t - x) - K_v ẋ``, a workspace spring to a target
    behind the wall, with no F_e feed-forward. Its static balance against the wall is
    ``K_p (x_t - x) = K_e (x - x_e)``, which only a wall pushing back (τ_ext = -Jᵀ F_e) produces."""

    name = "spring"
    needs_true_matrices = True  # it reads G_x

    def __init__(self, target_m: np.ndarray, k_p_n_m: float, k_v_n_s_m: float) -> None:
        super().__init__(Gains())
        self.target_m, self.k_p, self.k_v = target_m, k_p_n_m, k_v_n_s_m

    def force(self, meas: Measurement, x_d: np.ndarray, dx_d: np.ndarray, ddx_d: np.ndarray) -> np.ndarray:
        assert meas.true_matrices is not None
        return meas.true_matrices[2] + self.k_p * (self.target_m - meas.x_m) - self.k_v * meas.dx_m_s


def test_a_spring_pushing_into_the_wall_comes_to_rest_where_the_wall_pushes_back_as_hard(
        tmp_path: Path) -> None:
    text = scenario_text("paper")
    for old, new in (("center = ", "center = [1.3, 1.0, 0.0]"), ("radius = ", "radius = 0.0"),
                     ("z_rate = ", "z_rate = 0.0"), ("duration = ", "duration = 3.0")):
        text = edited(text, old, new + "  #")
    scenario = _scenario_from_text(text, tmp_path)
    target = np.array([1.3, 1.0, 0.0])
    k_p, k_e = 800.0, 800.0  # [N/m]
    result = simulate(scenario, SpringToTarget(target, k_p, k_v_n_s_m=150.0))
    balance_x = (k_p * 1.3 + k_e * 1.0) / (k_p + k_e)  # 1.15 m
    np.testing.assert_allclose(result.log["x"][-1], [balance_x, 1.0, 0.0], atol=1e-4)
    assert result.log["F_e"][-1][0] == pytest.approx(k_e * (balance_x - 1.0), rel=1e-3)  # 120 N


def test_out_of_contact_the_impedance_trajectory_returns_to_the_reference(
        paper_runs: dict[str, Result]) -> None:
    log = paper_runs["rbf"].log
    settle = round(FREE_SETTLE_S / 0.001)  # [steps]
    free = np.linalg.norm(log["F_e"], axis=1) == 0.0
    settled = np.array([i >= settle and bool(free[i - settle:i + 1].all()) for i in range(len(free))])
    assert settled.sum() > 1000  # about 0.5 s of every free half-turn
    assert np.linalg.norm(log["x_d"][settled] - log["x_c"][settled], axis=1).max() < FREE_TOL_M


# --- paper-tuned -----------------------------------------------------------------------------------
def test_tuned_rbf_tracks_within_twice_the_exact_model_over_the_last_two_seconds(
        tuned_runs: dict[str, Result]) -> None:
    last = {k: r.metrics["rms_impedance_error_last_2s_m"] for k, r in tuned_runs.items()}
    log = tuned_runs["rbf"].log
    window = log["t"] >= log["t"][-1] - 2.0
    assert last["rbf"] == pytest.approx(_rms(_impedance_error(tuned_runs["rbf"])[window]), rel=1e-12)
    assert last["rbf"] < TUNED_RATIO_BOUND * last["exact"]


def gx_window_mean_error(t_s: np.ndarray, g_true: np.ndarray, g_hat: np.ndarray) -> float:
    """Mean over the last GX_WINDOW_S of ‖Ĝ_x - G_x‖_F / ‖G_x‖_F [-]."""
    window = t_s >= t_s[-1] - GX_WINDOW_S
    return float(np.mean(np.linalg.norm(g_hat[window] - g_true[window], axis=1)
                         / np.linalg.norm(g_true[window], axis=1)))


def test_tuned_rbf_holds_the_gravity_term_to_about_twenty_percent_over_the_last_two_turns(
        tuned_runs: dict[str, Result]) -> None:
    """Ĝ_x follows G_x along the path to 18 % on average. That is the level of G_x, not yet its shape:
    the best constant in hindsight does 19 % over the same window."""
    result = tuned_runs["rbf"]
    t, g_true, g_hat = result.log["t"], result.matrices["Gx"], result.matrices["Gx_hat"]
    rel = np.linalg.norm(g_hat - g_true, axis=1) / np.linalg.norm(g_true, axis=1)
    np.testing.assert_allclose(result.log["rel_err_Gx"], rel, rtol=1e-9)
    assert result.metrics["final_rel_err_Gx"] == pytest.approx(rel[-1], rel=1e-9)
    assert gx_window_mean_error(t, g_true, g_hat) < TUNED_GX_MEAN_BOUND


@pytest.mark.parametrize("wrong", ["nothing learned", "held at the last sample's true value"])
def test_a_gravity_estimate_that_has_not_learned_fails_the_window_check(wrong: str,
                                                                        tuned_runs: dict[str, Result]) -> None:
    result = tuned_runs["rbf"]
    t, g_true = result.log["t"], result.matrices["Gx"]
    g_wrong = np.zeros_like(g_true) if wrong == "nothing learned" else np.tile(g_true[-1], (len(t), 1))
    assert gx_window_mean_error(t, g_true, g_wrong) > TUNED_GX_MEAN_BOUND


# --- reproducibility, the printed DH table -------------------------------------------------------
def test_the_same_scenario_gives_bit_identical_logs(paper: Scenario) -> None:
    short = paper.with_overrides(duration_s=1.0)
    first, second = simulate(short), simulate(short)
    assert first.log.keys() == second.log.keys()
    for key in first.log:
        np.testing.assert_array_equal(first.log[key], second.log[key], err_msg=key)
    for key in first.matrices:
        np.testing.assert_array_equal(first.matrices[key], second.matrices[key], err_msg=key)
    assert first.meta == second.meta


def _noisy(seed: int, tmp_path: Path) -> Scenario:
    """The paper scenario, 0.5 s, with 5 N of white noise on the measured F_e drawn from ``seed``."""
    text = edited(scenario_text("paper"), 'start = "equilibrium"', f'start = "equilibrium"\nseed = {seed}  #')
    text += "\n[sensor]\nnoise_std = 5.0  # [N]\n"
    return _scenario_from_text(text, tmp_path, f"noisy-{seed}.toml").with_overrides(duration_s=0.5)


def test_the_same_seed_gives_the_same_noisy_run_and_another_seed_another(tmp_path: Path) -> None:
    first, again, other = (simulate(_noisy(seed, tmp_path)) for seed in (7, 7, 8))
    for key in first.log:
        np.testing.assert_array_equal(first.log[key], again.log[key], err_msg=key)
    assert not np.array_equal(first.log["x"], other.log["x"])  # the noise reaches the loop


@pytest.fixture(scope="module")
def printed_runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Result]:
    """Table 1 as printed (sideways shoulder offset d_2 = 0.5 m, base height 0), 1.5 s of the paper task."""
    text = edited(scenario_text("paper"), 'preset = "paper-3r"', 'preset = "paper-3r-printed"')
    scenario = _scenario_from_text(text, tmp_path_factory.mktemp("printed")).with_overrides(duration_s=1.5)
    return {kind: simulate(scenario, kind) for kind in ("rbf", "exact", "pd")}


def test_paper_task_runs_on_the_printed_dh_table_too(printed_runs: dict[str, Result]) -> None:
    """The printed table reaches the whole path (NOTES.md); the elbow-up seed of the paper scenario finds
    its start, and the contact force peaks where the impedance model puts it."""
    result = printed_runs["rbf"]
    scenario = result.scenario
    assert result.meta["robot"] == "paper_3r_printed" and result.stopped is None
    assert len(result.log["t"]) == 1500
    np.testing.assert_allclose(result.log["x"][0], result.log["x_d"][0], atol=1e-9)  # starts on x_d
    assert scenario.wall is not None
    peak = float(quasi_static_force(result.log["x_c"], scenario.impedance, scenario.wall).max())
    assert abs(np.linalg.norm(result.log["F_e"], axis=1).max() / peak - 1.0) < PEAK_TOL


def test_exact_model_of_the_printed_dh_table_tracks_to_under_half_a_millimetre_too(
        printed_runs: dict[str, Result]) -> None:
    """The bound of the default arm's exact model (measured 0.060 mm here, 0.078 mm there): the printed
    arm's dynamics are consistent with its plant. pd on the same arm, which the old bound (max error
    under 2 cm) passed at 5.9 mm, stays far above it (RMS 4.2 mm)."""
    exact, pd = (_rms(_impedance_error(printed_runs[k])) for k in ("exact", "pd"))
    assert exact < EXACT_RMS_BOUND_M
    assert pd > EXACT_RMS_BOUND_M and printed_runs["pd"].metrics["max_impedance_error_m"] < 0.02


# --- runs that fail midway -----------------------------------------------------------------------
DIVERGENT = {
    "adaptation gain 1e9": [("gamma = ", "gamma = 1e9  #")],
    "K = 1e7 at dt = 10 ms": [("k = 200.0", "k = 1e7  #"), ("dt = ", "dt = 0.01  #")],
}
#: words that name the quantity that ran away, in the SimulationError's message
DIVERGED_QUANTITIES = ("joint rate", "joint angles", "command F_x", "impedance trajectory", "tracking error",
                       "weights")


@pytest.mark.parametrize("case", DIVERGENT)
def test_a_diverging_run_raises_with_its_log_up_to_the_stop(case: str, tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    text = scenario_text("paper")
    for old, new in DIVERGENT[case]:
        text = edited(text, old, new)
    scenario = _scenario_from_text(text, tmp_path)
    calls: list[int] = []
    progress: Callable[[int, int], None] = lambda done, total: calls.append(done)  # noqa: E731
    with pytest.raises(SimulationError) as info:
        simulate(scenario, progress=progress)
    err = info.value
    assert 0.0 < err.time_s < scenario.duration_s
    message = str(err)
    assert f"t = {err.time_s:.3f} s" in message
    assert any(word in message for word in DIVERGED_QUANTITIES), message
    result = err.result
    assert isinstance(result, Result) and result.stopped is not None
    rows = round(err.time_s / scenario.dt_s)
    assert len(result.log["t"]) == rows
    np.testing.assert_allclose(result.log["t"], np.arange(rows) * scenario.dt_s)
    for key in ("x", "x_d", "q", "dq", "tau", "F_x"):
        assert result.log[key].shape[0] == rows and np.all(np.isfinite(result.log[key])), key
    assert result.metrics["steps"] == rows
