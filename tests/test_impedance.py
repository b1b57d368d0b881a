"""The wall (eq. 25) and the impedance model (eq. 16): the quasi-static contact equilibrium of Sect. 4,
the exact discretization against an independent integration, the sign and direction of the wall force.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from rbfcontrol.control.environment import Wall
from rbfcontrol.control.impedance import ImpedanceModel, contact_equilibrium, matrix_exponential, quasi_static_force
from rbfcontrol.control.kernels import impedance_advance
from rbfcontrol.sim.trajectories import Spiral

PAPER_MODEL = ImpedanceModel(mass_kg=1.0, damping_n_s_m=40.0, stiffness_n_m=900.0)  # Sect. 4
PAPER_WALL = Wall(position_m=1.0, normal=(1.0, 0.0, 0.0), stiffness_n_m=800.0)  # Sect. 4, eq. (25)
DEEPEST_REFERENCE_M = np.array([1.3, 1.0, 0.0])  # x_c(0) of eq. (24): 0.3 m beyond the wall
#: Sect. 4 / docs/paper.md: x_d = (K_m x_c + K_e x_e)/(K_m + K_e) and F_e = K_e (x_d - x_e) at x_c = 1.3 m
EQUILIBRIUM_X_M = (900.0 * 1.3 + 800.0 * 1.0) / (900.0 + 800.0)  # 1.15882... m
EQUILIBRIUM_FORCE_N = 800.0 * (EQUILIBRIUM_X_M - 1.0)  # 127.0588... N
PAPER_X_M, PAPER_FORCE_N = 1.1588, 127.06  # the rounded numbers quoted by the issue
ROUNDING_TOL_X_M, ROUNDING_TOL_F_N = 5e-5, 5e-3  # half a unit of the last quoted digit
EXACT_TOL = 1e-12  # [-] relative: closed-form algebra, round-off only
STEADY_TOL_X_M = 1e-9  # [m] after the transient has decayed by e^-60
STEADY_TOL_F_N = 1e-6  # [N] = K_e × STEADY_TOL_X_M, with margin
IVP_RTOL, IVP_ATOL = 1e-12, 1e-14  # solve_ivp (DOP853) tolerances of the independent integration
IVP_TOL_X_M = 1e-9  # [m] agreement of the exact discretization with the numerical integration
IVP_TOL_V_M_S = 1e-8  # [m/s]


def _steady_state_by_discretization(model: ImpedanceModel, wall: Wall, x_c: np.ndarray, dt_s: float,
                                    duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Integrate eq. (16) by ``model.discretize`` against a fixed reference ``x_c`` in the wall, from
    the paper's verbatim start x_d(0) = x_c(0), with F_e = wall.force(x_d) sampled and held per step
    (as the simulator does). Returns the final x_d and F_e."""
    phi, gam = model.discretize(dt_s)
    eps = np.zeros((2, 3))  # ε = x_c - x_d, ε̇ (x_c fixed)
    force = wall.force(x_c)
    for _ in range(round(duration_s / dt_s)):
        force = wall.force(x_c - eps[0])
        eps = phi @ eps + np.outer(gam, force)
    x_d = x_c - eps[0]
    return x_d, wall.force(x_d)


# --- the quasi-static contact equilibrium of Sect. 4 ----------------------------------------------
def test_contact_equilibrium_at_the_deepest_reference_is_1_1588_m_with_127_06_n() -> None:
    x_d, dx_d = contact_equilibrium(DEEPEST_REFERENCE_M, np.zeros(3), PAPER_MODEL, PAPER_WALL)
    force = PAPER_WALL.force(x_d)
    assert x_d[0] == pytest.approx(EQUILIBRIUM_X_M, rel=EXACT_TOL)
    assert x_d[1:] == pytest.approx(DEEPEST_REFERENCE_M[1:], rel=EXACT_TOL)  # tangential: untouched
    assert force[0] == pytest.approx(EQUILIBRIUM_FORCE_N, rel=EXACT_TOL)
    assert abs(x_d[0] - PAPER_X_M) < ROUNDING_TOL_X_M and abs(force[0] - PAPER_FORCE_N) < ROUNDING_TOL_F_N
    assert np.all(dx_d == 0.0)
    # the impedance spring and the wall balance: K_m (x_c - x_d) = K_e (x_d - x_e) = F_e (eq. 16 at rest)
    spring = PAPER_MODEL.stiffness_n_m * (DEEPEST_REFERENCE_M[0] - x_d[0])
    assert spring == pytest.approx(force[0], rel=EXACT_TOL)


def test_quasi_static_force_of_the_paper_spiral_peaks_at_127_06_n_once_per_turn() -> None:
    spiral = Spiral()
    times = np.arange(0.0, 4.0, 0.001)  # [s] two turns (ω = π rad/s)
    x_c = np.array([spiral.evaluate(float(t))[0] for t in times])
    force = quasi_static_force(x_c, PAPER_MODEL, PAPER_WALL)
    assert force.max() == pytest.approx(EQUILIBRIUM_FORCE_N, rel=EXACT_TOL)
    assert np.all(force[x_c[:, 0] <= 1.0] == 0.0)
    peaks = times[1:-1][(force[1:-1] > force[:-2]) & (force[1:-1] >= force[2:])]
    np.testing.assert_allclose(peaks, [2.0], atol=1e-9)  # t = 0 and 4 s are the window's ends


def test_contact_equilibrium_scales_the_velocity_along_the_normal_only() -> None:
    ratio = PAPER_MODEL.stiffness_n_m / (PAPER_MODEL.stiffness_n_m + PAPER_WALL.stiffness_n_m)
    dx_c = np.array([0.4, -0.7, 0.05])  # [m/s]
    _, dx_d = contact_equilibrium(DEEPEST_REFERENCE_M, dx_c, PAPER_MODEL, PAPER_WALL)
    np.testing.assert_allclose(dx_d, [ratio * 0.4, -0.7, 0.05], rtol=EXACT_TOL)


@pytest.mark.parametrize("x_c", [[0.7, 1.0, 0.0], [1.0, 1.3, 0.2], [0.999999, 0.5, -0.1]],
                         ids=["far", "on the surface", "just outside"])
def test_out_of_contact_the_impedance_trajectory_is_the_reference(x_c: list[float]) -> None:
    x_c_m, dx_c = np.array(x_c), np.array([0.3, -0.2, 0.05])
    x_d, dx_d = contact_equilibrium(x_c_m, dx_c, PAPER_MODEL, PAPER_WALL)
    assert np.array_equal(x_d, x_c_m) and np.array_equal(dx_d, dx_c)
    assert x_d is not x_c_m  # a copy: the caller's reference is not aliased


def free_decay_m(model: ImpedanceModel, eps0_m: np.ndarray, deps0_m_s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The closed form of eq. (16) out of contact (F_e = 0) in the offset ε = x_c - x_d: the solution of
    M ε̈ + B ε̇ + K ε = 0, underdamped (B² < 4 M K): ``ε(t) = e^(-σt) (ε₀ cos ωt + (ε̇₀ + σ ε₀)/ω sin ωt)``,
    σ = B/2M, ω = √(K/M - σ²). Returns ε (len(t), 3) [m]."""
    m, b, k = model.mass_kg, model.damping_n_s_m, model.stiffness_n_m
    sigma, omega = b / (2 * m), math.sqrt(k / m - (b / (2 * m)) ** 2)
    t = t_s[:, None]
    return np.exp(-sigma * t) * (eps0_m * np.cos(omega * t) + (deps0_m_s + sigma * eps0_m) / omega * np.sin(omega * t))


#: [m, m/s] x_d off the reference at t = 0 (x_c - x_d, ε̇), each axis its own start
FREE_OFFSET_M = np.array([0.05, -0.02, 0.0])
FREE_OFFSET_RATE_M_S = np.array([0.0, 0.3, -0.1])
FREE_DECAY_S = 1.0  # [s] e^(-20 t): the offset decays to 2e-9 of itself
FREE_END_M = 1e-9  # [m] what is left of the centimetre offset after FREE_DECAY_S
FREE_DECAY_TOL_M = 1e-12  # [m] round-off of 1000 steps of a 2×2 recurrence on offsets of centimetres


def _advance(phi: np.ndarray, gam: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """One step of the loop's kernel with F_e = 0, into a new array."""
    out = np.empty((2, 3))
    impedance_advance(phi, gam, eps, np.zeros(3), out)
    return out


def free_decay_deviation_m(phi: np.ndarray, gam: np.ndarray, dt_s: float) -> float:
    """The largest |ε_k - ε(k dt)| [m] over FREE_DECAY_S of steps of ``[ε, ε̇] <- Φ [ε, ε̇] + Γ F_e`` with
    F_e = 0 (the loop's kernel, control.kernels.impedance_advance) from the offset start, against the
    closed form of the paper's model."""
    steps = round(FREE_DECAY_S / dt_s)
    eps = np.vstack((FREE_OFFSET_M, FREE_OFFSET_RATE_M_S))
    stepped = [eps[0]]
    for _ in range(steps):
        eps = _advance(phi, gam, eps)
        stepped.append(eps[0])
    closed = free_decay_m(PAPER_MODEL, FREE_OFFSET_M, FREE_OFFSET_RATE_M_S, np.arange(steps + 1) * dt_s)
    return float(np.abs(np.array(stepped) - closed).max())


@pytest.mark.parametrize("dt_s", [0.001, 0.01])
def test_out_of_contact_the_discretized_model_brings_x_d_back_to_the_reference_along_the_free_decay(
        dt_s: float) -> None:
    """Started off the reference, the discretized eq. (16) with F_e = 0 follows the closed form
    step for step and ends on x_c (ε → 0)."""
    phi, gam = PAPER_MODEL.discretize(dt_s)
    assert free_decay_deviation_m(phi, gam, dt_s) < FREE_DECAY_TOL_M
    end = free_decay_m(PAPER_MODEL, FREE_OFFSET_M, FREE_OFFSET_RATE_M_S, np.array([FREE_DECAY_S]))
    assert np.abs(end).max() < FREE_END_M  # and the closed form has decayed: x_d is back on x_c


def _wrong_discretization(name: str, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    m, b, k = PAPER_MODEL.mass_kg, PAPER_MODEL.damping_n_s_m, PAPER_MODEL.stiffness_n_m
    if name == "zero gains":
        return np.zeros((2, 2)), np.zeros(2)
    if name == "identity":  # x_d frozen where it started
        return np.eye(2), np.zeros(2)
    if name == "forward Euler":
        return np.eye(2) + dt_s * np.array([[0.0, 1.0], [-k / m, -b / m]]), np.array([0.0, dt_s / m])
    raise ValueError(name)


@pytest.mark.parametrize("name", ["zero gains", "identity", "forward Euler"])
def test_a_wrong_discretization_fails_the_free_decay_check(name: str) -> None:
    """Each of these kept x_d exactly on the reference when started on it (Φ·0 + Γ·0 = 0), the whole of
    the check before the free decay; started off it, each leaves the closed form (measured: zero gains
    5.0e-2 m, identity 5.3e-2 m, forward Euler 4.2e-4 m; the exact discretization 3.5e-17 m)."""
    dt_s = 0.001
    phi, gam = _wrong_discretization(name, dt_s)
    eps = np.zeros((2, 3))
    for _ in range(100):
        eps = _advance(phi, gam, eps)
    assert np.all(eps == 0.0)  # the old check: passed
    assert free_decay_deviation_m(phi, gam, dt_s) > FREE_DECAY_TOL_M


def test_integrating_eq16_against_a_fixed_reference_in_the_wall_settles_at_the_equilibrium() -> None:
    """From the verbatim start x_d = x_c = 1.3 m (240 N), the discretized eq. (16) with the wall's force
    fed back settles where the closed form says: the transient decays as e^(-B_m t / 2 M_m) = e^(-20 t)."""
    x_d, force = _steady_state_by_discretization(PAPER_MODEL, PAPER_WALL, DEEPEST_REFERENCE_M, 0.001, 3.0)
    assert abs(x_d[0] - EQUILIBRIUM_X_M) < STEADY_TOL_X_M
    assert abs(force[0] - EQUILIBRIUM_FORCE_N) < STEADY_TOL_F_N
    np.testing.assert_array_equal(x_d[1:], DEEPEST_REFERENCE_M[1:])
    assert abs(x_d[0] - PAPER_X_M) < ROUNDING_TOL_X_M and abs(force[0] - PAPER_FORCE_N) < ROUNDING_TOL_F_N


@pytest.mark.parametrize("dt_s", [0.001, 0.01])
def test_steady_state_of_the_discretized_model_does_not_depend_on_the_step(dt_s: float) -> None:
    x_d, _ = _steady_state_by_discretization(PAPER_MODEL, PAPER_WALL, DEEPEST_REFERENCE_M, dt_s, 3.0)
    assert abs(x_d[0] - EQUILIBRIUM_X_M) < STEADY_TOL_X_M


def test_discretize_matches_an_independent_integration_of_eq16(rng: np.random.Generator) -> None:
    """Eq. (16) in x_d, ``M (ẍ_c - ẍ_d) + B (ẋ_c - ẋ_d) + K (x_c - x_d) = F_e``, integrated by
    solve_ivp (DOP853) period by period with a time-varying x_c (the spiral, eq. 24) and a random F_e
    held over each period, against the exact recurrence of ``ImpedanceModel.discretize``. A coarse
    period (10 ms) makes any approximate discretization show."""
    model = ImpedanceModel(mass_kg=1.3, damping_n_s_m=25.0, stiffness_n_m=700.0)
    spiral = Spiral()
    dt_s, steps = 0.01, 150
    forces = rng.uniform(-50.0, 150.0, (steps, 3))  # [N]
    m, b, k = model.mass_kg, model.damping_n_s_m, model.stiffness_n_m

    def rhs(t: float, state: np.ndarray, force: np.ndarray) -> np.ndarray:
        x_d, dx_d = state[:3], state[3:]
        x_c, dx_c, ddx_c = spiral.evaluate(t)
        ddx_d = ddx_c + (b * (dx_c - dx_d) + k * (x_c - x_d) - force) / m
        return np.concatenate((dx_d, ddx_d))

    x_c0, dx_c0, _ = spiral.evaluate(0.0)
    offset = np.array([-0.05, 0.02, 0.0, 0.1, 0.0, -0.2])  # [m, m/s] start off the reference
    start = np.concatenate((x_c0, dx_c0)) + offset
    state = start.copy()
    phi, gam = model.discretize(dt_s)
    eps = np.vstack((x_c0 - start[:3], dx_c0 - start[3:]))
    for i in range(steps):
        t0, t1 = i * dt_s, (i + 1) * dt_s
        sol = solve_ivp(rhs, (t0, t1), state, method="DOP853", rtol=IVP_RTOL, atol=IVP_ATOL,
                        args=(forces[i],))
        assert sol.success, sol.message
        state = sol.y[:, -1]
        eps = phi @ eps + np.outer(gam, forces[i])
        x_c, dx_c, _ = spiral.evaluate(t1)
        np.testing.assert_allclose(x_c - eps[0], state[:3], rtol=0, atol=IVP_TOL_X_M)
        np.testing.assert_allclose(dx_c - eps[1], state[3:], rtol=0, atol=IVP_TOL_V_M_S)


def test_discretize_is_the_matrix_exponential_of_the_offset_dynamics() -> None:
    """Φ and Γ against the closed form of an underdamped oscillator M ε̈ + B ε̇ + K ε = F."""
    dt_s = 0.004
    phi, gam = PAPER_MODEL.discretize(dt_s)
    m, b, k = PAPER_MODEL.mass_kg, PAPER_MODEL.damping_n_s_m, PAPER_MODEL.stiffness_n_m
    sigma, omega = b / (2 * m), math.sqrt(k / m - (b / (2 * m)) ** 2)  # decay [1/s], damped rate [rad/s]
    decay, c, s = math.exp(-sigma * dt_s), math.cos(omega * dt_s), math.sin(omega * dt_s)
    phi_ref = decay * np.array([[c + sigma / omega * s, s / omega],
                                [-(k / m) / omega * s, c - sigma / omega * s]])
    gam_ref = np.array([(1.0 - phi_ref[0, 0]) / k, phi_ref[0, 1] / m])  # step response to a unit F
    np.testing.assert_allclose(phi, phi_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gam, gam_ref, rtol=1e-10, atol=1e-17)


def test_the_matrix_exponential_is_scipys_to_round_off_on_the_models_a_control_period_gives(
        rng: np.random.Generator) -> None:
    """The [13/13] Padé approximant (‖A dt‖₁ ≤ θ₁₃) against SciPy's expm on random impedance models and periods,
    and SciPy's own result beyond θ₁₃."""
    from scipy.linalg import expm

    below = beyond = 0
    for _ in range(400):
        m, b, k = rng.uniform(0.1, 10.0), rng.uniform(0.0, 500.0), rng.uniform(0.0, 1e5)
        dt_s = 10.0 ** rng.uniform(-4.0, -1.0)
        aug = np.array([[0.0, 1.0, 0.0], [-k / m, -b / m, 1.0 / m], [0.0, 0.0, 0.0]]) * dt_s
        small = np.abs(aug).sum(axis=0).max() <= 5.371920351148152
        below, beyond = below + small, beyond + (not small)
        exact = expm(aug)
        np.testing.assert_allclose(matrix_exponential(aug), exact, rtol=1e-11 if small else 0.0,
                                   atol=1e-15 * np.abs(exact).max() if small else 0.0)
    assert below > 50 and beyond > 50  # both branches taken
    paper = np.array([[0.0, 1.0, 0.0], [-900.0, -40.0, 1.0], [0.0, 0.0, 0.0]]) * 1e-3
    np.testing.assert_allclose(matrix_exponential(paper), expm(paper), rtol=0.0, atol=1e-15)


def test_impedance_acceleration_is_eq16_solved_for_the_impedance_acceleration(
        rng: np.random.Generator) -> None:
    x_d, dx_d, x_c, dx_c, ddx_c = (rng.normal(size=3) for _ in range(5))
    force = rng.normal(scale=50.0, size=3)
    ddx_d = PAPER_MODEL.acceleration(x_d, dx_d, x_c, dx_c, ddx_c, force)
    m, b, k = PAPER_MODEL.mass_kg, PAPER_MODEL.damping_n_s_m, PAPER_MODEL.stiffness_n_m
    residual = m * (ddx_c - ddx_d) + b * (dx_c - dx_d) + k * (x_c - x_d) - force
    np.testing.assert_allclose(residual, 0.0, atol=1e-12)


# --- the wall's force: sign and direction ----------------------------------------------------------
TILTED_WALL = Wall(position_m=0.4, normal=(0.6, 0.8, 0.0), stiffness_n_m=1500.0)


@pytest.mark.parametrize("wall", [PAPER_WALL, TILTED_WALL], ids=["paper", "tilted"])
def test_wall_force_is_zero_outside_the_wall_and_on_its_surface(wall: Wall, rng: np.random.Generator) -> None:
    normal = wall.normal_array
    for _ in range(50):
        x = rng.uniform(-2.0, 2.0, 3)
        excess = float(normal @ x) - wall.position_m + float(rng.uniform(0.0, 0.5))
        x = x - max(0.0, excess) * normal  # moved into n·x <= p
        assert wall.penetration_m(x) <= 0.0
        assert np.array_equal(wall.force(x), np.zeros(3))
    on_surface = wall.position_m * normal
    assert np.array_equal(wall.force(on_surface), np.zeros(3))


@pytest.mark.parametrize("wall", [PAPER_WALL, TILTED_WALL], ids=["paper", "tilted"])
def test_wall_force_inside_is_stiffness_times_depth_along_the_normal(wall: Wall,
                                                                     rng: np.random.Generator) -> None:
    """Eq. (25): ``F_e = K_e δ n``, δ = n·x - p > 0: the robot pushes the wall along +n (into it),
    never tangentially; the wall pushes the robot back along -n (the simulator applies -Jᵀ F_e)."""
    normal = wall.normal_array
    for _ in range(50):
        depth = rng.uniform(1e-6, 0.5)  # [m]
        tangent = np.cross(normal, rng.normal(size=3))
        x = (wall.position_m + depth) * normal + tangent
        assert wall.penetration_m(x) == pytest.approx(depth, rel=1e-9)
        force = wall.force(x)
        np.testing.assert_allclose(force, wall.stiffness_n_m * depth * normal, rtol=1e-9)
        assert force @ normal > 0.0
        assert abs(force @ tangent) <= 1e-9 * np.linalg.norm(force) * np.linalg.norm(tangent)
