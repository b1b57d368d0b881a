"""The fault scenarios (rbfcontrol/scenario/scenarios/fault-*.toml): each runs to its end with bounded errors, a
bounded contact force and weights inside the projection ball, and each fault does what it says -- the
sensor noise has its σ, the dropout reads 0 N (or holds), the payload adds m Jᵀ J to the mass matrix
and -m Jᵀ g to the gravity torque, the stiff walls get the plant sub-steps they need.

Every fault run is simulated once, in a module fixture, as short as still covers its fault event, and
once more with the pd controller (eq. 21 without the model terms, what a controller that learns nothing
does): the tracking error is bounded as a ratio to pd's in the same scenario.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.errors import ScenarioError
from rbfcontrol.model.robot import Robot
from rbfcontrol.scenario.build import make_controller, make_robot, plan_run, plant_substeps
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.sim.plant import MAX_OMEGA_STEP, Plant, add_payload

EXIT_USAGE = 2
QUIET = ("--no-figures", "--no-viewer", "--quiet")
#: [s] run lengths: the shortest that still cover each fault event (dropout 3.75-4.25 s; payload at 5 s
#: plus 1.5 s to react; the stiff walls' first contact ends at ~0.45 s and the next begins at 1.5 s).
#: fault-noise runs its full 10 s: its centres ("path") are sampled along the run's own path, so a
#: shorter run is another controller, and the 10 s one is the one benchmarks/results/faults.md reports.
DURATION_S = {"fault-noise": 10.0, "fault-payload": 6.5, "fault-dropout": 5.0, "fault-stiff-wall-1e4": 2.5,
              "fault-stiff-wall-1e5": 2.5}
FAULTS = tuple(DURATION_S)
#: [-] RMS and max |x_d - x| of the rbf run over pd's in the same scenario (the same rows): learning
#: removes at least 90 % of the RMS error and 75 % of the largest error a controller without the model
#: leaves. Measured RMS 0.020 (payload) to 0.062 (1e4 wall), max 0.030 (1e5 wall) to 0.166 (1e4 wall); a
#: controller that learns nothing (Γ = M = N = 0) is pd to the last digit: 1.0.
RMS_OVER_PD_BOUND, MAX_OVER_PD_BOUND = 0.10, 0.25
#: [s] after the dropout the rows are scored again once x_d has settled back: the impedance model's
#: transient decays as e^(-20 t), 4.5e-5 after 0.5 s. During the dropout the error is the wall's doing
#: (x_d runs back to x_c inside the wall, the tip cannot follow): bounded by the peak-force test instead.
DROPOUT_RECOVERY_S = 0.5
PEAK_TOL = 0.02  # [-] a quasi-static peak within 2 %
#: [-] the 1e5 wall's peak over its quasi-static peak: the sampled contact loop bounces (a 1 mm lag of
#: the tip behind x_d is 100 N); measured 1.38 (369.5 N), and the failures it must not become reach
#: 930 N (robust rbf at 1 kHz) and 3221 N (pd), benchmarks/results/faults.md.
STIFF_PEAK_RATIO_BOUND = 1.5
#: [-] the dropout blinds the impedance model (it reads 0 N, so x_d runs back to x_c): the tip goes
#: deeper than on any normal turn. Measured 196.8 N = 1.55 × the quasi-static 127.06 N.
DROPOUT_PEAK_RATIO_MIN = 1.2
NOISE_STD_TOL = 0.05  # [-] the sample standard deviation within 5 % of the scenario's σ
NOISE_MEAN_SE = 4.0  # the sample mean within 4 standard errors σ/√N of zero
#: [N] the true force inside the dropout window stays above this: the quasi-static force at the window's
#: edges (cos(3.75π) = cos(4.25π) = 0.707) is 0.707 × 127.06 = 89.8 N; measured minimum 95.9 N.
DROPOUT_MIN_TRUE_FORCE_N = 90.0
ROUND_OFF = 1e-12  # [kg m², N m] the same Pinocchio quantities along two routes
#: [kg, N] D_x = J⁻ᵀ D J⁻¹ and G_x = J⁻ᵀ G amplify round-off by up to cond(J)² (measured 5e-16)
WORKSPACE_ROUND_OFF = 1e-9
FD_STEP_RAD = 1e-6  # [rad] central differences of the payload point's position
FD_TOL = 1e-8  # [kg m²] m Jᵀ J from a central-difference Jacobian (error ~ h² × 3rd derivative)
N_CONFIGS = 10  # random configurations per payload check
GRAVITY_M_S2 = np.array([0.0, 0.0, -9.81])  # the paper-3r preset's gravity


@dataclasses.dataclass
class FaultRun:
    scenario: Scenario
    result: Result
    controller: RBFAdaptiveController


def _run(scenario: Scenario) -> FaultRun:
    """The scenario with its own rbf controller, built here so that its networks can be read after the
    run (the factory the simulator uses: the same controller)."""
    robot = make_robot(scenario)
    ctrl = make_controller(scenario, "rbf", robot, plan_run(scenario, robot))
    assert isinstance(ctrl, RBFAdaptiveController)
    return FaultRun(scenario, simulate(scenario, ctrl), ctrl)


@pytest.fixture(scope="module")
def fault_runs() -> dict[str, FaultRun]:
    return {name: _run(Scenario.load(name).with_overrides(duration_s=DURATION_S[name])) for name in FAULTS}


@pytest.fixture(scope="module")
def pd_runs(fault_runs: dict[str, FaultRun]) -> dict[str, Result]:
    """The same scenarios (same length, same sensor noise) under the pd controller."""
    return {name: simulate(run.scenario, "pd") for name, run in fault_runs.items()}


def quasi_static_peak_n(scenario: Scenario) -> float:
    """K_m K_e / (K_m + K_e) × the reference's deepest point behind the wall (normal +x): the force of the
    impedance model's static balance against the wall, from the scenario's numbers."""
    wall, imp, ref = scenario.wall, scenario.impedance, scenario.trajectory
    assert wall is not None and wall.normal == (1.0, 0.0, 0.0)
    depth = ref.center_m[0] + ref.radius_m - wall.position_m
    return imp.stiffness_n_m * wall.stiffness_n_m / (imp.stiffness_n_m + wall.stiffness_n_m) * depth


def _peak_n(result: Result) -> float:
    return float(np.linalg.norm(result.log["F_e"], axis=1).max())


def _impedance_error_m(result: Result) -> np.ndarray:
    return np.linalg.norm(result.log["x_d"] - result.log["x"], axis=1)


# --- every fault run -------------------------------------------------------------------------------
@pytest.mark.parametrize("name", FAULTS)
def test_fault_run_completes_with_one_finite_log_row_per_step(name: str, fault_runs: dict[str, FaultRun]) -> None:
    run = fault_runs[name]
    steps = round(run.scenario.duration_s / run.scenario.dt_s)
    log = run.result.log
    assert run.result.stopped is None
    assert len(log["t"]) == steps == run.result.metrics["steps"]
    np.testing.assert_allclose(log["t"], np.arange(steps) * run.scenario.dt_s, rtol=0, atol=1e-12)
    for key in ("x", "x_d", "x_c", "q", "dq", "tau", "F_x", "F_e", "F_e_measured", "weight_norm"):
        assert log[key].shape[0] == steps and np.all(np.isfinite(log[key])), key


def scored_rows(scenario: Scenario, t_s: np.ndarray) -> np.ndarray:
    """The rows whose tracking error the controller answers for: all of them, but for a dropout the
    window itself and DROPOUT_RECOVERY_S after it."""
    scored = np.ones(len(t_s), dtype=bool)
    if scenario.sensor.dropout_s is not None:
        start, end = scenario.sensor.dropout_s
        scored &= (t_s < start) | (t_s >= end + DROPOUT_RECOVERY_S)
    return scored


def error_over_pd(scenario: Scenario, result: Result, pd: Result) -> tuple[float, float]:
    """RMS and max |x_d - x| of ``result`` over those of ``pd`` [-], on the scored rows."""
    scored = scored_rows(scenario, result.log["t"])
    error, pd_error = _impedance_error_m(result)[scored], _impedance_error_m(pd)[scored]
    return (float(np.sqrt(np.mean(error**2) / np.mean(pd_error**2))), float(error.max() / pd_error.max()))


@pytest.mark.parametrize("name", FAULTS)
def test_fault_run_tracks_the_impedance_trajectory_with_a_tenth_of_pds_error(
        name: str, fault_runs: dict[str, FaultRun], pd_runs: dict[str, Result]) -> None:
    run, pd = fault_runs[name], pd_runs[name]
    error = _impedance_error_m(run.result)
    assert run.result.metrics["rms_impedance_error_m"] == pytest.approx(float(np.sqrt(np.mean(error**2))), rel=1e-12)
    np.testing.assert_array_equal(pd.log["t"], run.result.log["t"])
    rms_ratio, max_ratio = error_over_pd(run.scenario, run.result, pd)
    assert rms_ratio < RMS_OVER_PD_BOUND, f"RMS {rms_ratio:.3g} × pd's"
    assert max_ratio < MAX_OVER_PD_BOUND, f"max {max_ratio:.3g} × pd's"


def test_a_controller_that_learns_nothing_fails_the_dropout_tracking_check(
        fault_runs: dict[str, FaultRun], pd_runs: dict[str, Result]) -> None:
    """rbf with Γ = M = N = 0 through the dropout: the old bounds (3 × the measured 16.3 mm RMS and 62.8 mm
    max over the whole run) passed it at 22.6 mm and 80.2 mm; scored against pd outside the dropout and its
    recovery, it is pd."""
    scenario = fault_runs["fault-dropout"].scenario
    still = dataclasses.replace(scenario, adaptation=dataclasses.replace(scenario.adaptation, gamma=0.0, m=0.0, n=0.0))
    result = simulate(still, "rbf")
    error = _impedance_error_m(result)
    assert float(np.sqrt(np.mean(error**2))) < 3 * 16.26e-3 and error.max() < 3 * 62.8e-3  # the old check
    rms_ratio, max_ratio = error_over_pd(scenario, result, pd_runs["fault-dropout"])
    assert rms_ratio > RMS_OVER_PD_BOUND and max_ratio > MAX_OVER_PD_BOUND


@pytest.mark.parametrize("name", FAULTS)
def test_fault_run_keeps_every_network_inside_its_projection_ball(name: str,
                                                                  fault_runs: dict[str, FaultRun]) -> None:
    """paper-robust projects each of the three networks onto ‖W‖ <= 20 after every update: each ends in
    its ball, and the logged norm of all weights never exceeds 20 √3."""
    run = fault_runs[name]
    bound = run.scenario.adaptation.projection
    assert bound == 20.0
    norms = run.result.log["weight_norm"]
    assert np.all(np.isfinite(norms)) and norms.max() <= bound * math.sqrt(3.0) * (1 + 1e-12)
    for weights in run.controller.networks.split(run.controller.networks.flat):
        assert np.linalg.norm(weights) <= bound * (1 + 1e-12)


@pytest.mark.parametrize("name", ["fault-noise", "fault-payload", "fault-stiff-wall-1e4"])
def test_contact_force_peaks_within_two_percent_of_the_quasi_static_peak(name: str,
                                                                          fault_runs: dict[str, FaultRun]) -> None:
    """Sensor noise and a payload leave the contact force alone; a 1e4 N/m wall raises the quasi-static
    peak to K_m K_e / (K_m + K_e) · 0.3 m = 247.7 N (the paper's wall: 127.06 N)."""
    run = fault_runs[name]
    expected = quasi_static_peak_n(run.scenario)
    assert abs(_peak_n(run.result) / expected - 1.0) < PEAK_TOL, (_peak_n(run.result), expected)


def test_quasi_static_peak_of_the_1e4_wall_is_247_7_n(fault_runs: dict[str, FaultRun]) -> None:
    assert quasi_static_peak_n(fault_runs["fault-stiff-wall-1e4"].scenario) == pytest.approx(247.7, abs=0.05)


def test_1e5_wall_starts_at_its_quasi_static_force_and_bounces_to_under_one_and_a_half_times_it(
        fault_runs: dict[str, FaultRun]) -> None:
    run = fault_runs["fault-stiff-wall-1e5"]
    expected = quasi_static_peak_n(run.scenario)  # 267.6 N
    force = np.linalg.norm(run.result.log["F_e"], axis=1)
    assert force[0] == pytest.approx(expected, rel=1e-6)  # the run starts in balance against the wall
    assert expected * (1 - PEAK_TOL) < force.max() < STIFF_PEAK_RATIO_BOUND * expected


# --- sensor noise ----------------------------------------------------------------------------------
def test_sensor_noise_has_the_scenarios_standard_deviation_and_zero_mean_on_every_axis(
        fault_runs: dict[str, FaultRun]) -> None:
    run = fault_runs["fault-noise"]
    sigma = run.scenario.sensor.noise_std_n
    assert sigma == 5.0
    noise = run.result.log["F_e_measured"] - run.result.log["F_e"]
    count = noise.shape[0]
    np.testing.assert_allclose(noise.std(axis=0, ddof=1), sigma, rtol=NOISE_STD_TOL)
    assert np.all(np.abs(noise.mean(axis=0)) < NOISE_MEAN_SE * sigma / math.sqrt(count)), noise.mean(axis=0)


# --- sensor dropout --------------------------------------------------------------------------------
def _dropout_window(scenario: Scenario, result: Result) -> np.ndarray:
    """The log rows the sensor is down: t in [start, end), as the sensor decides."""
    window = scenario.sensor.dropout_s
    assert window == (3.75, 4.25)
    t = result.log["t"]
    return (t >= window[0]) & (t < window[1])


def test_dropout_reads_exactly_zero_while_the_wall_still_pushes(fault_runs: dict[str, FaultRun]) -> None:
    run = fault_runs["fault-dropout"]
    log, inside = run.result.log, _dropout_window(run.scenario, run.result)
    assert inside.sum() == round(0.5 / run.scenario.dt_s)
    assert np.all(log["F_e_measured"][inside] == 0.0)
    assert np.linalg.norm(log["F_e"][inside], axis=1).min() > DROPOUT_MIN_TRUE_FORCE_N
    # outside the window the sensor is perfect (no noise in this scenario)
    np.testing.assert_array_equal(log["F_e_measured"][~inside], log["F_e"][~inside])


def test_dropout_drives_the_tip_deeper_but_never_past_the_reference(fault_runs: dict[str, FaultRun]) -> None:
    """Reading 0 N, the impedance model lets x_d return to x_c: the force rises above the quasi-static
    peak, but stays below K_e × 0.3 m = 240 N, the wall's force were the tip on the reference itself."""
    run = fault_runs["fault-dropout"]
    assert run.scenario.wall is not None
    on_reference_n = run.scenario.wall.stiffness_n_m * 0.3
    assert DROPOUT_PEAK_RATIO_MIN * quasi_static_peak_n(run.scenario) < _peak_n(run.result) < on_reference_n


def test_dropout_in_hold_mode_repeats_the_last_good_reading(fault_runs: dict[str, FaultRun]) -> None:
    base = fault_runs["fault-dropout"].scenario
    hold = dataclasses.replace(base, sensor=dataclasses.replace(base.sensor, dropout_mode="hold"))
    result = simulate(hold)
    log, inside = result.log, _dropout_window(hold, result)
    first = int(np.flatnonzero(inside)[0])
    last_good = log["F_e_measured"][first - 1]
    np.testing.assert_array_equal(last_good, log["F_e"][first - 1])
    assert last_good[0] > DROPOUT_MIN_TRUE_FORCE_N
    np.testing.assert_array_equal(log["F_e_measured"][inside], np.tile(last_good, (inside.sum(), 1)))
    np.testing.assert_array_equal(log["F_e_measured"][~inside], log["F_e"][~inside])
    assert result.stopped is None


# --- payload ---------------------------------------------------------------------------------------
def _paper_robot() -> Robot:
    return make_robot(Scenario.load("fault-payload"))


def _point_jacobian_fd(robot: Robot, q: np.ndarray, offset_m: np.ndarray) -> np.ndarray:
    """∂p/∂q (3, n) of the point at ``offset_m`` in the ee frame, by central differences of its position."""
    model, data = robot.model, robot.model.createData()

    def point(qq: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, qq)
        return pin.updateFramePlacement(model, data, robot.ee_id).act(offset_m)

    cols = []
    for i in range(len(q)):
        step = np.zeros(len(q))
        step[i] = FD_STEP_RAD
        cols.append((point(q + step) - point(q - step)) / (2 * FD_STEP_RAD))
    return np.array(cols).T


def _mass_and_gravity(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    data = robot.model.createData()
    return pin.crba(robot.model, data, q).copy(), pin.computeGeneralizedGravity(robot.model, data, q).copy()


def test_payload_at_the_tip_adds_m_jt_j_to_the_mass_matrix_and_minus_m_jt_g_to_gravity(
        rng: np.random.Generator) -> None:
    mass_kg = 0.5
    before, after = _paper_robot(), _paper_robot()
    add_payload(after, mass_kg, np.zeros(3))
    for _ in range(N_CONFIGS):
        q = rng.uniform(-np.pi, np.pi, 3)
        jac = before.jacobian(q)  # the tip point's linear Jacobian, world frame
        d0, g0 = _mass_and_gravity(before, q)
        d1, g1 = _mass_and_gravity(after, q)
        np.testing.assert_allclose(d1 - d0, mass_kg * jac.T @ jac, rtol=0, atol=ROUND_OFF)
        np.testing.assert_allclose(g1 - g0, -mass_kg * jac.T @ GRAVITY_M_S2, rtol=0, atol=ROUND_OFF)


def test_payload_off_the_tip_adds_m_jt_j_of_its_own_point(rng: np.random.Generator) -> None:
    mass_kg, offset_m = 0.5, np.array([0.1, -0.05, 0.2])
    before, after = _paper_robot(), _paper_robot()
    add_payload(after, mass_kg, offset_m)
    for _ in range(N_CONFIGS):
        q = rng.uniform(-np.pi, np.pi, 3)
        jac = _point_jacobian_fd(before, q, offset_m)
        d0, g0 = _mass_and_gravity(before, q)
        d1, g1 = _mass_and_gravity(after, q)
        np.testing.assert_allclose(d1 - d0, mass_kg * jac.T @ jac, rtol=0, atol=FD_TOL)
        np.testing.assert_allclose(g1 - g0, -mass_kg * jac.T @ GRAVITY_M_S2, rtol=0, atol=FD_TOL)


def test_plant_built_before_the_payload_feels_it_afterwards(rng: np.random.Generator) -> None:
    """add_payload changes the model in place: a Plant (with its own Pinocchio data) made before it
    accelerates like a plant made on a robot that carried the payload from the start."""
    scenario = Scenario.load("fault-payload")
    early, late = _paper_robot(), _paper_robot()
    plant_early = Plant(early, scenario.wall, scenario.integrator)
    add_payload(early, 0.5, np.zeros(3))
    add_payload(late, 0.5, np.zeros(3))
    plant_late = Plant(late, scenario.wall, scenario.integrator)
    for _ in range(N_CONFIGS):
        q, dq, tau = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3), rng.normal(scale=20.0, size=3)
        np.testing.assert_allclose(plant_early.accel(q, dq, tau), plant_late.accel(q, dq, tau), rtol=0,
                                   atol=ROUND_OFF)


def test_payload_run_adds_the_mass_to_the_true_tip_dynamics_from_its_time_on(
        fault_runs: dict[str, FaultRun]) -> None:
    """With a square J, D_x = J⁻ᵀ D J⁻¹: a point mass m at the tip adds m I to D_x and -m g to G_x. The
    run's logged true matrices against a fresh arm's at the same states: +0.5 I and +4.905 N along z
    from t = 5 s, nothing before."""
    run = fault_runs["fault-payload"]
    payload = run.scenario.payload
    assert payload is not None and (payload.mass_kg, payload.time_s) == (0.5, 5.0)
    fresh, log, mats = _paper_robot(), run.result.log, run.result.matrices
    start = round(payload.time_s / run.scenario.dt_s)
    for k in (0, start - 1, start, start + 1, len(log["t"]) - 1):
        d_x, _, g_x = fresh.workspace_dynamics(log["q"][k], log["dq"][k])
        carries = k >= start
        np.testing.assert_allclose(mats["Dx"][k] - d_x, payload.mass_kg * np.eye(3) * carries, rtol=0,
                                   atol=WORKSPACE_ROUND_OFF, err_msg=f"step {k}")
        np.testing.assert_allclose(mats["Gx"][k] - g_x, -payload.mass_kg * GRAVITY_M_S2 * carries, rtol=0,
                                   atol=WORKSPACE_ROUND_OFF, err_msg=f"step {k}")


# --- stiff walls: plant sub-steps ------------------------------------------------------------------
def _stiff(dt_s: float, substeps: int | None = None) -> Scenario:
    return dataclasses.replace(Scenario.load("fault-stiff-wall-1e5"), dt_s=dt_s, substeps=substeps)


def _omega_rad_s(scenario: Scenario, robot: Robot, q_path: np.ndarray) -> float:
    """√(K_e / m_n) with m_n = min over the path of 1 / (nᵀ D_x⁻¹ n), the tip's mass along the wall normal,
    from the workspace inertia D_x (robot.workspace_dynamics), not the plant's J D⁻¹ Jᵀ."""
    wall = scenario.wall
    assert wall is not None
    n = wall.normal_array
    masses = [1.0 / float(n @ np.linalg.solve(robot.workspace_dynamics(q, np.zeros(3))[0], n)) for q in q_path]
    return math.sqrt(wall.stiffness_n_m / min(masses))


def test_auto_substeps_for_a_1e5_wall_at_1_ms_are_the_fewest_with_omega_h_at_most_one_half() -> None:
    scenario = _stiff(0.001)
    robot = make_robot(scenario)
    q_path = plan_run(scenario, robot).q_path_rad
    chosen = plant_substeps(scenario, robot, q_path)
    omega = _omega_rad_s(scenario, robot, q_path)  # 518 rad/s
    assert chosen >= 2
    assert omega * scenario.dt_s / chosen <= MAX_OMEGA_STEP
    assert omega * scenario.dt_s / (chosen - 1) > MAX_OMEGA_STEP  # one fewer would be too coarse


@pytest.mark.parametrize(("name", "dt_s", "expected"), [("fault-stiff-wall-1e4", 0.001, 1),
                                                         ("fault-stiff-wall-1e5", 0.0002, 1)])
def test_fault_runs_use_the_substeps_their_wall_needs(name: str, dt_s: float, expected: int,
                                                      fault_runs: dict[str, FaultRun]) -> None:
    run = fault_runs[name]
    assert run.scenario.dt_s == dt_s and run.result.meta["substeps"] == expected


def _too_coarse(tmp_path: Path) -> Path:
    path = tmp_path / "coarse.toml"
    path.write_text('extends = "fault-stiff-wall-1e5"\n\n[simulation]\ndt = 0.001\nsubsteps = 1\n')
    return path


def _never(done: int, total: int) -> None:
    raise AssertionError(f"the run started ({done}/{total} steps) although its plant step is too coarse")


def test_one_substep_against_a_1e5_wall_at_1_ms_is_refused_before_the_run_naming_the_key(tmp_path: Path) -> None:
    path = _too_coarse(tmp_path)
    scenario = Scenario.load(path)
    assert (scenario.dt_s, scenario.substeps) == (0.001, 1)
    with pytest.raises(ScenarioError) as info:
        simulate(scenario, progress=_never)
    err = info.value
    assert err.key == "simulation.substeps"
    assert str(err).startswith(f"{path}: simulation.substeps: ")
    assert "substeps >= 2" in str(err)


def test_two_substeps_against_a_1e5_wall_at_1_ms_are_accepted() -> None:
    scenario = _stiff(0.001, substeps=2)
    robot = make_robot(scenario)
    assert plant_substeps(scenario, robot, plan_run(scenario, robot).q_path_rad) == 2


def test_one_substep_against_a_1e5_wall_is_refused_on_the_command_line_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path, out = _too_coarse(tmp_path), tmp_path / "out"
    status = main(["simulate", "--scenario", str(path), "--out", str(out), *QUIET])
    stdout, stderr = capsys.readouterr()
    assert status == EXIT_USAGE and stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    assert lines[0].startswith(f"rbfcontrol: error: {path}: simulation.substeps: ")
    assert "substeps >= 2" in lines[0]
    assert not out.exists()  # refused before the run: nothing written
