"""Shared fixtures: seeded randomness and temporary TOML files; the kernels' mode of the whole session."""

from __future__ import annotations

import os
import textwrap
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from tables import SEED

#: The compiled kernels' library with every call's argument types checked (rbfcontrol/compiled.py), in every test
#: and every process a test starts, unless the caller chose a mode.
os.environ.setdefault("RBFCONTROL_KERNELS", "checked")


def pytest_configure(config: pytest.Config) -> None:
    """Build the kernels' library, if this source has none yet, before pytest-xdist starts its workers: one
    build (about a minute), not one test waiting for it while others time out."""
    if not hasattr(config, "workerinput"):
        from rbfcontrol.compiled import using_library

        using_library()


@pytest.fixture
def rng() -> np.random.Generator:
    """A fresh generator with the fixed seed: every test sees the same configurations."""
    return np.random.default_rng(SEED)


@pytest.fixture
def write_toml(tmp_path: Path) -> Callable[[str, str], Path]:
    """``write_toml(text, name="table.toml")`` writes a file in the test's temporary folder."""

    def _write(text: str, name: str = "table.toml") -> Path:
        path = tmp_path / name
        path.write_text(textwrap.dedent(text))
        return path

    return _write


@pytest.fixture(scope="session")
def fuzz_worker() -> Iterator[object]:
    """The one worker process of the fuzz tests (:class:`fuzz_harness.Worker`), restarted when it dies."""
    from fuzz_harness import Worker

    worker = Worker()
    yield worker
    worker.close()
