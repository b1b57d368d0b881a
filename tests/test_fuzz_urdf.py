"""URDF files fuzzed: every mutant of the committed preset URDFs is read into a ``Robot`` (as a file and as
text) or refused with the package's own error before Pinocchio can crash on it; a scenario naming a
refused one makes ``rbfcontrol simulate`` exit 2 with one error line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. Each
failure the fuzzer found is a file in ``tests/fuzz_cases/urdf/``, replayed below with the message it
must now get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import re

import pytest
from fuzz_harness import MIN_PAST_FORMAT_SHARE, Case, fuzz, regression_cases, replay, unlisted_case_files

EXAMPLES = 300  # [-] mutants in the suite's budget


def test_mutated_urdf_files_are_read_or_refused_with_our_error(fuzz_worker: object) -> None:
    stats = fuzz(fuzz_worker, "urdf", EXAMPLES)
    assert stats.count >= EXAMPLES and stats.cli_runs > 0, stats.summary()
    assert stats.accepted > 0 and stats.refused > 0, stats.summary()
    assert stats.past_format_share >= MIN_PAST_FORMAT_SHARE, stats.summary()


def test_every_urdf_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("urdf") == []


@pytest.mark.parametrize("case", regression_cases("urdf"), ids=lambda case: case.file)
def test_urdf_regression_case_is_read_or_refused_as_listed(fuzz_worker: object, case: Case) -> None:
    outcome = replay(fuzz_worker, "urdf", case.path.read_bytes())
    if not case.message:  # listed as read
        assert outcome["status"] == "ok", (case.broke, outcome)
    else:
        assert outcome["status"] == "own" and re.search(case.message, outcome["message"]), (case.broke, outcome)


def test_what_the_urdf_parser_prints_becomes_a_warning_not_terminal_output(capfd: pytest.CaptureFixture[str]) -> None:
    from rbfcontrol.model.robot import Robot

    case = next(c for c in regression_cases("urdf") if c.file == "urdf/empty-visual-geometry.urdf")
    with pytest.warns(UserWarning, match="the URDF parser skipped what it could not read: Geometry tag contains no "
                                         "child element"):
        robot = Robot.from_urdf(case.path)
    assert robot.n == 3
    assert capfd.readouterr().err == ""  # urdfdom's own "Error: ..." lines did not reach the terminal
