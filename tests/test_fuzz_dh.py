"""DH table files fuzzed: every mutant of the built-in presets is read into a ``Robot`` or refused with
the package's own error, and ``rbfcontrol urdf`` on it exits 0 or 2 with one error line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. Each
failure the fuzzer found is a file in ``tests/fuzz_cases/dh/``, replayed below with the message it must
now get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import pytest
from fuzz_harness import Case, Worker, check_case, check_property, regression_cases, unlisted_case_files

EXAMPLES = 300  # [-] mutants in the suite's budget


def test_mutated_dh_files_are_read_or_refused_with_our_error(fuzz_worker: Worker) -> None:
    check_property(fuzz_worker, "dh", EXAMPLES)


def test_every_dh_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("dh") == []


@pytest.mark.parametrize("case", regression_cases("dh"), ids=lambda case: case.file)
def test_dh_regression_case_is_read_or_refused_as_listed(fuzz_worker: Worker, case: Case) -> None:
    check_case(fuzz_worker, case)
