"""URDF files fuzzed: every mutant of the committed preset URDFs is read into a ``Robot`` (as a file and as
text) or refused with the package's own error before Pinocchio can crash on it; a scenario naming a
refused one makes ``rbfcontrol simulate`` exit 2 with one error line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. Each
failure the fuzzer found is a file in ``tests/fuzz_cases/urdf/``, replayed below with the message it
must now get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import pytest
from fuzz_harness import Case, Worker, check_case, check_property, regression_cases, unlisted_case_files

EXAMPLES = 300  # [-] mutants in the suite's budget


def test_mutated_urdf_files_are_read_or_refused_with_our_error(fuzz_worker: Worker) -> None:
    check_property(fuzz_worker, "urdf", EXAMPLES)


def test_every_urdf_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("urdf") == []


@pytest.mark.parametrize("case", regression_cases("urdf"), ids=lambda case: case.file)
def test_urdf_regression_case_is_read_or_refused_as_listed(fuzz_worker: Worker, case: Case) -> None:
    check_case(fuzz_worker, case)


def test_what_the_urdf_parser_prints_becomes_a_warning_not_terminal_output(capfd: pytest.CaptureFixture[str]) -> None:
    from rbfcontrol.model.robot import Robot

    case = next(c for c in regression_cases("urdf") if c.file == "urdf/empty-visual-geometry.urdf")
    with pytest.warns(UserWarning, match="the URDF parser skipped what it could not read: Geometry tag contains no "
                                         "child element"):
        robot = Robot.from_urdf(case.path)
    assert robot.n == 3
    assert capfd.readouterr().err == ""  # urdfdom's own "Error: ..." lines did not reach the terminal
