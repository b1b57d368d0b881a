"""Run logs fuzzed: every mutant of a run's ``log.npz`` is loaded by the viewer and drawn (on a recording
window, no server) or refused with the package's own error, before the scene is built; ``rbfcontrol
view`` on a refused one exits 2 with that error in one line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. Each
failure the fuzzer found is a file in ``tests/fuzz_cases/log/``, replayed below with the message it
must now get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import pytest
from fuzz_harness import Case, Worker, check_case, check_property, regression_cases, unlisted_case_files

EXAMPLES = 300  # [-] mutants in the suite's budget


def test_mutated_log_files_are_read_or_refused_with_our_error(fuzz_worker: Worker) -> None:
    check_property(fuzz_worker, "log", EXAMPLES)


def test_every_log_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("log") == []


@pytest.mark.parametrize("case", regression_cases("log"), ids=lambda case: case.file)
def test_log_regression_case_is_read_or_refused_as_listed(fuzz_worker: Worker, case: Case) -> None:
    check_case(fuzz_worker, case)
