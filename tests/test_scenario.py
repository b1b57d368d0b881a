"""Bad scenario input is refused before the run, with a message naming the bad key (or, for a reference
out of reach, the time at which it leaves): in Python as an :mod:`rbfcontrol.errors` exception, and on
the command line (``rbfcontrol simulate --scenario BAD.toml``) as one line on stderr and exit status 2,
without a traceback and without writing anything.

Every bad file is the packaged ``paper.toml`` with one change (``scenario_text.edited``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from scenario_text import edited, scenario_text, without_section

from rbfcontrol.app.cli import main
from rbfcontrol.errors import (
    InputError,
    RbfControlError,
    ScenarioError,
    UnknownNameError,
    UnreachableTrajectoryError,
)
from rbfcontrol.scenario.extends import scenario_names
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.feasibility import TRACKING_MARGIN_M

EXIT_USAGE = 2  # the README: every user error exits with status 2
SHOULDER_M = np.array([0.0, 0.0, 0.5])  # paper-3r: joint 2 sits at the base height d_1 = 0.5 m
REACH_M = 1.0 + 0.8  # l_2 + l_3 [m]
FEASIBILITY_SAMPLE_S = 0.01  # [s] the path is checked at 100 Hz (rbfcontrol.sim.feasibility)
QUIET = ("--no-figures", "--no-viewer", "--quiet")  # nothing but the run and its error


def _one(old: str, new: str) -> Callable[[str], str]:
    return lambda text: edited(text, old, new + "  #")


def _given_centres(centres_q: str, centres_z: str | None) -> Callable[[str], str]:
    def make(text: str) -> str:
        lines = f'centres = "given"  #\ncentres_q = {centres_q}\n' + (
            f"centres_z = {centres_z}\n" if centres_z is not None else "")
        return edited(text, 'centres = "line"', lines)
    return make


@dataclass(frozen=True)
class Bad:
    """A bad variant of paper.toml and how it must be refused.

    Attributes:
        make: paper.toml's text -> the bad text.
        error: the exception class expected.
        key: the key the message must name (None: none, e.g. a time instead).
        match: a regular expression the message must contain.
        stage: ``load`` (Scenario.load refuses it) or ``plan`` (simulate refuses it before step 0).
    """

    make: Callable[[str], str]
    error: type[RbfControlError]
    key: str | None
    match: str
    stage: str = "load"


_E, _U = ScenarioError, UnreachableTrajectoryError
Z6 = "[[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]]"  # one good centre on z = [q; q̇]
BAD: dict[str, Bad] = {
    # unknown keys, with the nearest valid one suggested
    "unknown key": Bad(
        _one("damping = ", "dampng = 40.0"), _E, "impedance.dampng",
        r"unknown key \(did you mean 'damping' \[N s/m\]\?\)"),
    "unknown section": Bad(
        _one("[simulation]", "[simulaton]"), _E, "simulaton", r"unknown key \(did you mean 'simulation'\?\)"),
    "unknown rbf key": Bad(
        _one("width = ", "widht = 10.0"), _E, "controller.rbf.widht",
        r"unknown key \(did you mean 'width' \[rad or rad/s\]\?\)"),
    # values that are not finite numbers
    "nan damping": Bad(
        _one("damping = ", "damping = nan"), _E, "impedance.damping", "must be a finite number"),
    "infinite wall stiffness": Bad(
        _one("stiffness = 800.0", "stiffness = inf"), _E, "environment.stiffness", "must be a finite number"),
    "nan in the centre": Bad(
        _one("center = ", "center = [nan, 1.0, 0.0]"), _E, "trajectory.center", "must hold finite numbers"),
    "text for a number": Bad(
        _one("radius = ", 'radius = "big"'), _E, "trajectory.radius", "must be a number"),
    # negative stiffnesses and gains
    "negative wall stiffness": Bad(
        _one("stiffness = 800.0", "stiffness = -800.0"), _E, "environment.stiffness",
        "must be >= 0 N/m, got -800"),
    "negative impedance stiffness": Bad(
        _one("stiffness = 900.0", "stiffness = -900.0"), _E, "impedance.stiffness",
        "must be >= 0 N/m, got -900"),
    "zero impedance mass": Bad(
        _one("mass = 1.0", "mass = 0.0"), _E, "impedance.mass", "must be > 0 kg"),
    "negative K": Bad(
        _one("k = 200.0", "k = -200.0"), _E, "controller.k", "must be > 0 N s/m, got -200"),
    "zero lambda": Bad(
        _one("lambda = ", "lambda = 0.0"), _E, "controller.lambda", "must be > 0 1/s"),
    "negative robust gain": Bad(
        _one("k_s = ", "k_s = -1.0"), _E, "controller.k_s", "must be >= 0"),
    "negative gamma": Bad(
        _one("gamma = ", "gamma = -0.4"), _E, "controller.gamma", "must be >= 0 kg s²/m², got -0.4"),
    "negative N": Bad(
        _one("n = ", "n = -0.6"), _E, "controller.n", "must be >= 0 N/m, got -0.6"),
    # the time grid
    "zero dt": Bad(
        _one("dt = ", "dt = 0.0"), _E, "simulation.dt", "must be > 0 s, got 0"),
    "negative dt": Bad(
        _one("dt = ", "dt = -0.001"), _E, "simulation.dt", "must be > 0 s, got -0.001"),
    "dt beyond the duration": Bad(
        _one("dt = ", "dt = 20.0"), _E, "simulation.dt",
        r"must not exceed simulation\.duration \(10 s\), got 20 s"),
    "zero duration": Bad(
        _one("duration = ", "duration = 0.0"), _E, "simulation.duration", "must be > 0 s"),
    # names
    "unknown controller": Bad(
        _one('kind = "rbf"', 'kind = "rfb"'), _E, "controller.kind",
        r"must be one of 'rbf', 'pd', 'exact', 'nominal', 'parametric', 'python', got 'rfb' \(did you mean 'rbf'\?\)"),
    "unknown start": Bad(
        _one('start = "equilibrium"', 'start = "verbatim"'), _E, "simulation.start",
        "must be one of 'equilibrium', 'reference'"),
    # sections that are not tables
    "non-table environment": Bad(
        lambda t: 'environment = "wall"\n' + without_section(t, "environment"), _E, "environment",
        "must be a table"),
    "non-table rbf options": Bad(
        lambda t: edited(without_section(t, "controller.rbf"), 'kind = "rbf"', 'kind = "rbf"\nrbf = 3'), _E,
        "controller.rbf", "must be a table"),
    # RBF network options
    "zero nodes": Bad(
        _one("nodes = ", "nodes = 0"), _E, "controller.rbf.nodes", "must be a whole number from 1"),
    "fractional nodes": Bad(
        _one("nodes = ", "nodes = 7.5"), _E, "controller.rbf.nodes", "must be a whole number"),
    "zero width": Bad(
        _one("width = ", "width = 0.0"), _E, "controller.rbf.width", "must be > 0"),
    "negative width": Bad(
        _one("width = ", "width = -10.0"), _E, "controller.rbf.width", "must be > 0"),
    "unknown centre rule": Bad(
        _one('centres = "line"', 'centres = "hexagonal"'), _E, "controller.rbf.centres",
        "must be one of 'line', 'grid', 'path', 'path_grid', 'kmeans', 'given', got 'hexagonal'"),
    "unknown width rule": Bad(
        _one('width_rule = "fixed"', 'width_rule = "auto"'), _E, "controller.rbf.width_rule",
        "must be one of 'fixed', 'spacing'"),
    "empty box": Bad(
        _one("q_box = ", "q_box = [1.5, -1.5]"), _E, "controller.rbf.q_box", "low must be below high"),
    "ragged given centres": Bad(
        _given_centres("[[0.0, 0.0, 0.0], [0.0, 0.0]]", Z6), _E, "controller.rbf.centres_q",
        "equal-length lists of finite numbers"),
    "given centres without centres_z": Bad(
        _given_centres("[[0.0, 0.0, 0.0]]", None), _E, "controller.rbf.centres",
        "needs both centres_q and centres_z"),
    "given centres of the wrong width": Bad(
        _given_centres("[[0.0, 0.0], [1.0, 1.0]]", Z6), _E, "controller.rbf.centres_q",
        "centres must have 3 columns, got 2", "plan"),
    # references out of the reachable workspace: refused by the feasibility check before step 0
    "radius of 3 m": Bad(
        _one("radius = ", "radius = 3.0"), _U, None,
        r"at t = 0\.00 s .*reaches the start point \[2\.588\d*, 1\.0, 0\.0\] m", "plan"),
    "rising out of reach": Bad(
        _one("z_rate = ", "z_rate = 0.3"), _U, None, r"at t = \d+\.\d\d s .*out of reach", "plan"),
    "sinking out of reach": Bad(
        _one("z_rate = ", "z_rate = -0.3"), _U, None, r"at t = \d+\.\d\d s .*out of reach", "plan"),
}


def _never(done: int, total: int) -> None:
    raise AssertionError(f"the run started ({done}/{total} steps) although its input is bad")


def _write(tmp_path: Path, case: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(BAD[case].make(scenario_text("paper")))
    return path


def _refuse(path: Path | str, bad: Bad) -> RbfControlError:
    """Scenario.load (stage ``load``) or simulate (stage ``plan``, before any step) refuses ``path``."""
    if bad.stage == "load":
        with pytest.raises(bad.error) as info:
            Scenario.load(path)
    else:
        scenario = Scenario.load(path)
        with pytest.raises(bad.error) as info:
            simulate(scenario, progress=_never)
    return info.value


@pytest.mark.parametrize("case", BAD)
def test_bad_scenario_is_refused_in_python_naming_the_key(case: str, tmp_path: Path) -> None:
    bad = BAD[case]
    path = _write(tmp_path, case)
    err = _refuse(path, bad)
    message = str(err)
    assert re.search(bad.match, message), message
    if bad.key is not None:
        assert isinstance(err, InputError) and err.key == bad.key
        assert f"{path}: {bad.key}: " in message  # the file and the key open the message


@pytest.mark.parametrize("case", BAD)
def test_bad_scenario_is_refused_on_the_command_line_in_one_line(case: str, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    bad = BAD[case]
    path, out = _write(tmp_path, case), tmp_path / "out"
    expected = str(_refuse(path, bad))
    capsys.readouterr()
    status = main(["simulate", "--scenario", str(path), "--out", str(out), *QUIET])
    stdout, stderr = capsys.readouterr()
    assert status == EXIT_USAGE
    assert stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0] == f"rbfcontrol: error: {expected}"
    assert "Traceback" not in stderr
    assert not out.exists()  # refused before the run: nothing written


# --- names and command-line values ---------------------------------------------------------------
CLI_BAD = {
    "unknown scenario name": (["--scenario", "papr"], r"unknown scenario 'papr' \(did you mean 'paper'"),
    "missing scenario file": (["--scenario", "no/such/file.toml"], r"no/such/file\.toml: file not found"),
    "unknown controller": (["--controller", "rfb"],
                           r"--controller: must be one of 'rbf', 'pd', 'exact', 'nominal', 'parametric', 'python', "
                           r"got 'rfb'"),
    "zero duration": (["--duration", "0"], r"--duration: must be > 0, got 0"),
    "negative duration": (["--duration", "-1"], r"--duration: must be > 0, got -1"),
    "duration below dt": (["--duration", "0.0001"],
                          r"--duration: must be at least the control period 0\.001 s"),
    "nan duration": (["--duration", "nan"], r"--duration: must be a finite number"),
}


@pytest.mark.parametrize("case", CLI_BAD)
def test_bad_command_line_value_is_refused_in_one_line(case: str, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    args, match = CLI_BAD[case]
    out = tmp_path / "out"
    status = main(["simulate", *args, "--out", str(out), *QUIET])
    stdout, stderr = capsys.readouterr()
    assert status == EXIT_USAGE and stdout == ""
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith("rbfcontrol: error: ") and "Traceback" not in stderr
    assert re.search(match, lines[0]), lines[0]
    assert not out.exists()


def test_unknown_scenario_name_is_refused_listing_the_known_ones() -> None:
    with pytest.raises(UnknownNameError, match=r"did you mean 'paper'") as info:
        Scenario.load("papr")
    assert {"paper", "paper-tuned"} <= set(info.value.known) == set(scenario_names())


def test_scenario_file_that_is_not_toml_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[robot\npreset = 'paper-3r'\n")
    with pytest.raises(ScenarioError, match=rf"{re.escape(str(path))}: not valid TOML"):
        Scenario.load(path)


@pytest.mark.parametrize("override", [{"controller": "rfb"}, {"duration_s": -1.0}, {"duration_s": math.nan}])
def test_bad_override_in_python_is_refused(override: dict[str, object]) -> None:
    with pytest.raises(ScenarioError):
        Scenario.load("paper").with_overrides(**override)  # type: ignore[arg-type]


def test_unknown_controller_name_in_python_is_refused() -> None:
    scenario = Scenario.load("paper").with_overrides(duration_s=0.01)
    with pytest.raises(RbfControlError, match="rfb"):
        simulate(scenario, "rfb", progress=_never)


# --- references out of reach: the time at which they leave --------------------------------------
def _quasi_static_path(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Times [s] and the quasi-static impedance path [m] (x_d = (K_m x_c + K_e x_e)/(K_m + K_e) in the
    wall, x_c outside), computed here from the scenario's numbers."""
    ref, wall, imp = scenario.trajectory, scenario.wall, scenario.impedance
    assert wall is not None and wall.normal == (1.0, 0.0, 0.0)
    times = np.arange(0.0, scenario.duration_s + 1e-12, FEASIBILITY_SAMPLE_S)
    path = np.array([ref.evaluate(float(t))[0] for t in times])
    k_m, k_e, x_e = imp.stiffness_n_m, wall.stiffness_n_m, wall.position_m
    inside = path[:, 0] > x_e
    path[inside, 0] = (k_m * path[inside, 0] + k_e * x_e) / (k_m + k_e)
    return times, path


@pytest.mark.parametrize("case", ["rising out of reach", "sinking out of reach"])
def test_reference_leaving_the_reach_is_refused_at_the_time_it_leaves(case: str, tmp_path: Path) -> None:
    scenario = Scenario.load(_write(tmp_path, case))
    times, path = _quasi_static_path(scenario)
    # first sample within the planner's tracking margin of l_2 + l_3 from the shoulder
    beyond = np.linalg.norm(path - SHOULDER_M, axis=1) > REACH_M - TRACKING_MARGIN_M
    assert beyond.any()
    leaves_s = float(times[np.argmax(beyond)])
    with pytest.raises(UnreachableTrajectoryError) as info:
        simulate(scenario, progress=_never)
    err = info.value
    # the check may stop one sample early (near-singular at full stretch), never later
    assert leaves_s - 2 * FEASIBILITY_SAMPLE_S - 1e-9 <= err.time_s <= leaves_s + 1e-9
    assert f"at t = {err.time_s:.2f} s" in str(err)


def test_reference_out_of_reach_from_the_start_is_refused_at_time_zero(tmp_path: Path) -> None:
    err = _refuse(_write(tmp_path, "radius of 3 m"), BAD["radius of 3 m"])
    assert isinstance(err, UnreachableTrajectoryError) and err.time_s == 0.0


def test_reference_out_of_reach_from_the_start_says_so_with_the_time(tmp_path: Path) -> None:
    err = _refuse(_write(tmp_path, "radius of 3 m"), BAD["radius of 3 m"])
    assert "t = 0" in str(err)


def test_given_centres_of_the_wrong_width_name_their_key(tmp_path: Path) -> None:
    case = "given centres of the wrong width"
    err = _refuse(_write(tmp_path, case), BAD[case])
    assert isinstance(err, InputError) and err.key == "controller.rbf.centres_q"


# --- good files ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["paper", "paper-tuned"])
def test_built_in_scenario_loads_by_name_and_by_path(name: str, tmp_path: Path) -> None:
    by_name = Scenario.load(name)
    path = tmp_path / f"{name}.toml"
    path.write_text(scenario_text(name))
    by_path = Scenario.load(path)
    assert by_name.name == by_path.name == name
    for field in ("trajectory", "wall", "impedance", "controller", "gains", "adaptation", "rbf", "dt_s",
                  "duration_s"):
        assert getattr(by_name, field) == getattr(by_path, field), field
