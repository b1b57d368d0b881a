"""Real arms' URDF files fuzzed: every mutant of example-robot-data's UR5 and Panda URDFs is read into a
``Robot`` (the Panda with its fingers locked, as in ``panda-wall``) or refused with the package's own error
before Pinocchio can crash on it; a scenario naming a refused one makes ``rbfcontrol simulate`` exit 2.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. A failure the
fuzzer finds is kept as a file in ``tests/fuzz_cases/real-urdf/``, replayed below with the message it must
get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import pytest
from fuzz_harness import Case, Worker, check_case, check_property, regression_cases, unlisted_case_files

EXAMPLES = 150  # [-] mutants in the suite's budget


def test_mutated_real_urdf_files_are_read_or_refused_with_our_error(fuzz_worker: Worker) -> None:
    check_property(fuzz_worker, "real-urdf", EXAMPLES)


def test_every_real_urdf_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("real-urdf") == []


@pytest.mark.parametrize("case", regression_cases("real-urdf"), ids=lambda case: case.file)
def test_real_urdf_regression_case_is_read_or_refused_as_listed(fuzz_worker: Worker, case: Case) -> None:
    check_case(fuzz_worker, case)
