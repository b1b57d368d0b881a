"""Sweep specs fuzzed: every mutant of the example specs in ``examples/`` is loaded (its scenario and every
swept value checked) or refused with the package's own error; ``rbfcontrol sweep`` on a refused one exits 2
with one error line.

The mutations are :mod:`fuzzing`'s, the property and the worker process :mod:`fuzz_harness`'s. A failure the
fuzzer finds is kept as a file in ``tests/fuzz_cases/sweep/``, replayed below with the message it must
get; ``benchmarks/bench_fuzz.py`` runs the same property at 10,000 mutants.
"""

from __future__ import annotations

import re

import pytest
from fuzz_harness import MIN_PAST_FORMAT_SHARE, Case, fuzz, regression_cases, replay, unlisted_case_files

EXAMPLES = 200  # [-] mutants in the suite's budget


def test_mutated_sweep_spec_files_are_read_or_refused_with_our_error(fuzz_worker: object) -> None:
    stats = fuzz(fuzz_worker, "sweep", EXAMPLES)
    assert stats.count >= EXAMPLES and stats.cli_runs > 0, stats.summary()
    assert stats.accepted > 0 and stats.refused > 0, stats.summary()
    assert stats.past_format_share >= MIN_PAST_FORMAT_SHARE, stats.summary()


def test_every_sweep_spec_case_file_is_listed_with_its_expected_message() -> None:
    assert unlisted_case_files("sweep") == []



@pytest.mark.parametrize("case", regression_cases("sweep"), ids=lambda case: case.file)
def test_sweep_spec_regression_case_is_read_or_refused_as_listed(fuzz_worker: object, case: Case) -> None:
    outcome = replay(fuzz_worker, "sweep", case.path.read_bytes())
    if not case.message:  # listed as read
        assert outcome["status"] == "ok", (case.broke, outcome)
    else:
        assert outcome["status"] == "own" and re.search(case.message, outcome["message"]), (case.broke, outcome)
