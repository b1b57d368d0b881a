"""The logs of three short runs against arrays stored once (``tests/data/reference_runs.npz``): a change
that is meant to move no arithmetic (a new layout, a faster loop) cannot change a result.

The stored arrays are 2 s of ``paper`` (rbf and exact) and ``paper-tuned`` (rbf) at 1 kHz, written at
git f642e13 (before the package was laid out by concept) by ``python tests/data/make_reference_runs.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

sys.path.insert(0, str(Path(__file__).with_name("data")))
from make_reference_runs import DURATION_S, KEYS, RUNS

STORED = Path(__file__).with_name("data") / "reference_runs.npz"


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(STORED, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_short_run_reproduces_the_stored_log_bit_for_bit(stored: dict[str, np.ndarray], scenario: str,
                                                         controller: str) -> None:
    sc = Scenario.load(scenario).with_overrides(controller=controller, duration_s=DURATION_S)
    log = simulate(sc).log
    for key in KEYS:
        np.testing.assert_array_equal(log[key], stored[f"{scenario}/{controller}/{key}"], err_msg=key)
