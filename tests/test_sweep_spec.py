"""Bad sweep specs and flags: each is refused before any run, with one line on stderr naming the spec (or
flag) and the key, exit status 2, no traceback; and what a good spec reads as."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sweep_text import EXIT_USAGE, GRID_2X2, SEARCH, SHORT_S, run_cli, write_spec

from rbfcontrol.errors import InputError, ScenarioError, SweepSpecError
from rbfcontrol.sweep.spec import Range, load_spec

#: A scheduler that does not answer must be named within this bound [s] (the issue's 30 s).
SCHEDULER_BOUND_S = 30.0
#: The subprocess's own bound [s]: a hang fails the test instead of blocking the suite.
SUBPROCESS_TIMEOUT_S = 120.0


def _refused(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str], *flags: str) -> str:
    spec = write_spec(tmp_path, text)
    status, out, err = run_cli([str(spec), "--out", str(tmp_path / "out"), "--quiet", "--workers", "0", *flags],
                               capsys)
    assert status == EXIT_USAGE, (out, err)
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("rbfcontrol: error: "), err
    assert "Traceback" not in err and not (tmp_path / "out" / "journal.jsonl").exists()
    return lines[0]


# --- the list ------------------------------------------------------------------------------------
def test_sweep_spec_with_an_unknown_key_names_the_nearest_valid_one(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, GRID_2X2.replace("duration =", "duraton ="), capsys)
    assert "sweep.toml: duraton: unknown key (did you mean 'duration'?)" in line


def test_sweep_spec_with_an_unknown_scenario_key_names_the_nearest_valid_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, GRID_2X2.replace('"controller.gamma"', '"controller.gama"'), capsys)
    assert "grid.controller.gama: unknown key (did you mean 'controller.gamma'?)" in line


def test_sweep_spec_with_an_unknown_key_of_its_table_names_the_nearest_valid_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, SEARCH.replace("trials = 8", "trails = 8"), capsys)
    assert "search.trails: unknown key (did you mean 'trials'?)" in line


def test_sweep_spec_with_an_empty_grid_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, GRID_2X2.replace("[0.4, 40.0]", "[]"), capsys)
    assert "grid.controller.gamma: is an empty list" in line


def test_sweep_spec_with_a_grid_that_names_no_key_is_refused(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    text = GRID_2X2.split("[grid]")[0] + "[grid]\n"
    assert "grid: names no scenario key to sweep" in _refused(tmp_path, text, capsys)


def test_sweep_spec_with_a_value_of_the_wrong_type_for_its_key_is_refused(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, GRID_2X2.replace("[0.4, 40.0]", '[0.4, "big"]'), capsys)
    assert "sweep.toml: grid: controller.gamma: must be a number, got 'big'" in line


def test_sweep_spec_with_a_range_outside_its_keys_bounds_is_refused(tmp_path: Path,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    line = _refused(tmp_path, SEARCH.replace("low = 2.0, high = 20.0", "low = -1.0, high = 20.0"), capsys)
    assert "search: controller.lambda: must be > 0" in line  # the scenario schema's own bound


def test_sweep_spec_with_a_sample_count_of_0_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = SEARCH.replace("[search]", "[random]").replace("trials = 8", "samples = 0").replace(
        'minimize = "rms_impedance_error_m"\n', "")
    assert "random.samples: must be a whole number from 1 to" in _refused(tmp_path, text, capsys)


def test_sweep_spec_with_0_trials_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert "search.trials: must be a whole number from 1 to" in _refused(
        tmp_path, SEARCH.replace("trials = 8", "trials = 0"), capsys)


def test_sweep_spec_with_two_of_grid_random_search_is_refused(tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    text = GRID_2X2 + '\n[random]\nsamples = 4\n"controller.k" = { low = 100.0, high = 300.0 }\n'
    assert "give exactly one of [grid], [random], [search]; got [grid], [random]" in _refused(tmp_path, text, capsys)


def test_sweep_spec_with_none_of_grid_random_search_is_refused(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    text = GRID_2X2.split("[grid]")[0]
    assert "give exactly one of [grid], [random], [search]; found none" in _refused(tmp_path, text, capsys)


def test_a_scheduler_address_that_does_not_answer_is_named_within_30_s(tmp_path: Path) -> None:
    with socket.socket() as probe:  # a port nobody listens on: bound, then closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    spec = write_spec(tmp_path, GRID_2X2)
    start = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "rbfcontrol.app.cli", "sweep", str(spec), "--out",
                           str(tmp_path / "out"), "--quiet", "--scheduler", f"tcp://127.0.0.1:{port}"],
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, check=False)
    elapsed_s = time.monotonic() - start
    assert proc.returncode == EXIT_USAGE, proc.stderr
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"rbfcontrol: error: --scheduler tcp://127.0.0.1:{port}: no Dask scheduler answered")
    assert elapsed_s < SCHEDULER_BOUND_S + 15.0  # the bound plus the interpreter's start-up on a busy machine
    assert not (tmp_path / "out" / "journal.jsonl").exists()


def _tiny_sweep(tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str, gamma: float) -> tuple[Path, Path]:
    text = f'scenario = "paper"\nduration = 0.05\n\n[grid]\n"controller.gamma" = [{gamma}]\n'
    spec = write_spec(tmp_path, text, name)
    out = tmp_path / "out"
    status, _, err = run_cli([str(spec), "--out", str(out), "--quiet", "--workers", "0"], capsys)
    assert status == 0, err
    return spec, out


def test_an_out_folder_that_holds_another_sweeps_results_is_refused_without_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _, out = _tiny_sweep(tmp_path, capsys, "first.toml", 0.4)
    before = (out / "journal.jsonl").read_text()
    other = write_spec(tmp_path, GRID_2X2, "other.toml")
    status, _, err = run_cli([str(other), "--out", str(out), "--quiet", "--workers", "0"], capsys)
    assert status == EXIT_USAGE and len(err.splitlines()) == 1
    assert f"--out {out}: holds the results of sweep" in err and "first.toml" in err and "--resume" in err
    status, _, err = run_cli([str(other), "--out", str(out), "--quiet", "--workers", "0", "--resume"], capsys)
    assert status == EXIT_USAGE and len(err.splitlines()) == 1
    assert "holds the results of another sweep" in err
    assert (out / "journal.jsonl").read_text() == before  # nothing of the other sweep was written


def test_an_out_folder_that_holds_this_sweeps_results_is_refused_without_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    spec, out = _tiny_sweep(tmp_path, capsys, "first.toml", 0.4)
    status, _, err = run_cli([str(spec), "--out", str(out), "--quiet", "--workers", "0"], capsys)
    assert status == EXIT_USAGE and "add --resume to continue that sweep" in err


# --- more bad input -------------------------------------------------------------------------------------
BAD_SPECS = {
    "unknown metric": (SEARCH.replace('minimize = "rms_impedance_error_m"', 'minimize = "rms_impedance_err_m"'),
                       "search.minimize: unknown metric 'rms_impedance_err_m' (did you mean 'rms_impedance_error_m'?)"),
    "unknown constraint metric": (SEARCH.replace("[search]", '[search]\nconstraints = { "peak_forc_N" = 130.0 }'),
                                  "search.constraints: unknown metric 'peak_forc_N' (did you mean 'peak_force_N'?)"),
    "log range from 0": (SEARCH.replace("low = 50.0, high = 400.0", "low = 0.0, high = 400.0"),
                         "search.controller.k.low: a log scale needs low > 0"),
    "low above high": (SEARCH.replace("low = 2.0, high = 20.0", "low = 20.0, high = 2.0"),
                       "search.controller.lambda: low must be below high"),
    "unknown range key": (SEARCH.replace("low = 2.0, high = 20.0", "low = 2.0, hihg = 20.0"),
                          "search.controller.lambda.hihg: unknown key (did you mean 'high'?)"),
    "a grid value twice": (GRID_2X2.replace("[0.4, 40.0]", "[0.4, 0.4]"), "grid.controller.gamma: holds 0.4 twice"),
    "a grid that is not a list": (GRID_2X2.replace("[0.4, 40.0]", "0.4"),
                                  "grid.controller.gamma: must be a list of values, got 0.4"),
    "duration set and swept": (GRID_2X2 + '"simulation.duration" = [0.1, 0.2]\n',
                               "duration: is set here and swept as 'simulation.duration'"),
    "negative duration": (GRID_2X2.replace(f"duration = {SHORT_S}", "duration = -1.0"), "duration: must be > 0 s"),
    "unknown controller": (GRID_2X2.replace('controller = "rbf"', 'controller = "rfb"'),
                           "controller: must be one of 'rbf', 'pd', 'exact', 'nominal', 'parametric', 'python', "
                           "got 'rfb'"),
    "unknown scenario": (GRID_2X2.replace('scenario = "paper"', 'scenario = "papr"'),
                         "scenario: no built-in scenario or file 'papr' (did you mean 'paper'?)"),
    "unknown sampler": (SEARCH.replace("[search]", '[search]\nsampler = "cma"'),
                        "search.sampler: must be one of 'tpe', 'random', got 'cma'"),
    "not TOML": ("scenario = \n", "not valid TOML"),
}


@pytest.mark.parametrize("case", BAD_SPECS)
def test_bad_sweep_spec_is_refused_in_one_line_naming_the_key(case: str, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    text, expected = BAD_SPECS[case]
    line = _refused(tmp_path, text, capsys)
    assert str(tmp_path / "sweep.toml") in line and expected in line, line


@pytest.mark.parametrize(("flags", "expected"), [
    (("--workers", "-1"), "--workers: must be >= 0"),
    (("--dask-local", "0"), "--dask-local: must be >= 1 worker"),
    (("--workers", "2", "--dask-local", "2"), "--workers: goes with the local engine"),
    (("--scheduler", "nonsense"), "--scheduler nonsense: not a scheduler address"),
])
def test_bad_engine_flag_is_refused_in_one_line(flags: tuple[str, ...], expected: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    spec = write_spec(tmp_path, GRID_2X2)
    status, _, err = run_cli([str(spec), "--out", str(tmp_path / "out"), "--quiet", *flags], capsys)
    assert status == EXIT_USAGE and len(err.splitlines()) == 1 and expected in err, err


def test_a_missing_spec_file_is_refused_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = run_cli([str(tmp_path / "nowhere.toml"), "--quiet"], capsys)
    assert status == EXIT_USAGE and err.strip() == f"rbfcontrol: error: {tmp_path / 'nowhere.toml'}: file not found"


def test_bad_spec_errors_are_input_errors_in_python(tmp_path: Path) -> None:
    with pytest.raises(SweepSpecError):
        load_spec(write_spec(tmp_path, GRID_2X2.replace("[0.4, 40.0]", "[]")))
    with pytest.raises(ScenarioError):  # the scenario's own check of a swept value
        load_spec(write_spec(tmp_path, GRID_2X2.replace("[0.4, 40.0]", '["big"]')))
    assert issubclass(SweepSpecError, InputError)


# --- what a good spec reads as ----------------------------------------------------------------------------
def test_a_grid_spec_reads_its_keys_values_and_size(tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, GRID_2X2))
    assert spec.kind == "grid" and spec.count == 4 and spec.keys == ("controller.gamma", "controller.k")
    assert spec.grid["controller.gamma"] == (0.4, 40.0)
    assert spec.fixed() == {"controller.kind": "rbf", "simulation.duration": SHORT_S}
    assert spec.run_scenario({"controller.k": 150.0}).gains.k_n_s_m == 150.0
    assert spec.run_scenario({}).duration_s == SHORT_S


def test_nested_toml_keys_are_the_same_dotted_keys(tmp_path: Path) -> None:
    quoted = load_spec(write_spec(tmp_path, SEARCH, "quoted.toml"))
    nested = load_spec(write_spec(tmp_path, SEARCH.replace('"controller.k" =', "controller.k =").replace(
        '"controller.lambda" =', "controller.lambda ="), "nested.toml"))
    assert nested.ranges == quoted.ranges == {"controller.k": Range(50.0, 400.0, "log"),
                                              "controller.lambda": Range(2.0, 20.0, "uniform")}


def test_a_scenario_file_is_found_relative_to_the_spec(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / "mine.toml").write_text('extends = "paper"\n\n[impedance]\nstiffness = 1200.0\n')
    spec_path = write_spec(tmp_path / "specs", GRID_2X2.replace('scenario = "paper"', 'scenario = "mine.toml"'))
    monkeypatch.chdir(tmp_path)
    spec = load_spec(spec_path.relative_to(tmp_path))
    assert spec.base.impedance.stiffness_n_m == 1200.0 and spec.base.name == "mine"
