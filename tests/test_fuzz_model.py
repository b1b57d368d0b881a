"""Learned model files fuzzed: every mutant of the shipped ``excite-model.npz`` is read into a
``LearnedModel`` (and checked against the paper's arm) or refused with the package's own error; a scenario
warm-started from a refused one makes ``rbfcontrol simulate`` exit 2 with one error line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. A failure the
fuzzer finds is kept as a file in ``tests/fuzz_cases/model/``, replayed below with the message it must
get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import pytest
from fuzz_harness import Case, Worker, check_case, check_property, regression_cases, unlisted_case_files

EXAMPLES = 200  # [-] mutants in the suite's budget


def test_mutated_model_files_are_read_or_refused_with_our_error(fuzz_worker: Worker) -> None:
    check_property(fuzz_worker, "model", EXAMPLES)


def test_every_model_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("model") == []


@pytest.mark.parametrize("case", regression_cases("model"), ids=lambda case: case.file)
def test_model_regression_case_is_read_or_refused_as_listed(fuzz_worker: Worker, case: Case) -> None:
    check_case(fuzz_worker, case)
