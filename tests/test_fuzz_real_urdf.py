"""Real arms' URDF files fuzzed: every mutant of example-robot-data's UR5 and Panda URDFs is read into a
``Robot`` (the Panda with its fingers locked, as in ``panda-wall``) or refused with the package's own error
before Pinocchio can crash on it; a scenario naming a refused one makes ``rbfcontrol simulate`` exit 2.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. A failure the
fuzzer finds is kept as a file in ``tests/fuzz_cases/real-urdf/``, replayed below with the message it must
get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import re

import pytest
from fuzz_harness import MIN_PAST_FORMAT_SHARE, Case, fuzz, regression_cases, replay, unlisted_case_files

EXAMPLES = 150  # [-] mutants in the suite's budget


def test_mutated_real_urdf_files_are_read_or_refused_with_our_error(fuzz_worker: object) -> None:
    stats = fuzz(fuzz_worker, "real-urdf", EXAMPLES)
    assert stats.count >= EXAMPLES and stats.cli_runs > 0, stats.summary()
    assert stats.accepted > 0 and stats.refused > 0, stats.summary()
    assert stats.past_format_share >= MIN_PAST_FORMAT_SHARE, stats.summary()


def test_every_real_urdf_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("real-urdf") == []



@pytest.mark.parametrize("case", regression_cases("real-urdf"), ids=lambda case: case.file)
def test_real_urdf_regression_case_is_read_or_refused_as_listed(fuzz_worker: object, case: Case) -> None:
    outcome = replay(fuzz_worker, "real-urdf", case.path.read_bytes())
    if not case.message:  # listed as read
        assert outcome["status"] == "ok", (case.broke, outcome)
    else:
        assert outcome["status"] == "own" and re.search(case.message, outcome["message"]), (case.broke, outcome)
