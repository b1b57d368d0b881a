"""The logs of three short runs against arrays stored once (``tests/data/reference_runs.npz``): a change
that is meant to move no result (a new layout, a faster loop) cannot change one beyond rounding.

The stored arrays are 2 s of ``paper`` (rbf and exact) and ``paper-tuned`` (rbf) at 1 kHz, written by
``python tests/data/make_reference_runs.py``: first before the package was laid out by concept (the layout
reproduced them bit for bit), then once more when the workspace matrices became the general
operational-space formulas, which moved the 3-joint results by at most 4.4e-16 m in position and 8.1e-13 N
in force. Every logged position must stay within 1e-9 m of them and every force within 1e-6 N.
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
#: Tolerance per logged quantity, in its unit: positions [m], forces [N], angles [rad], rates [rad/s],
#: torques [N m], and the Frobenius norms of learned-minus-true matrices [kg, kg/s, N].
TOLERANCE = {"t": 0.0, "x_c": 1e-9, "x_d": 1e-9, "x": 1e-9, "F_e": 1e-6, "F_x": 1e-6, "q": 1e-9, "dq": 1e-7,
             "tau": 1e-6, "err_Dx": 1e-6, "err_Cx": 1e-6, "err_Gx": 1e-6}


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(STORED, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize(("scenario", "controller"), RUNS)
def test_short_run_reproduces_the_stored_log(stored: dict[str, np.ndarray], scenario: str, controller: str) -> None:
    sc = Scenario.load(scenario).with_overrides(controller=controller, duration_s=DURATION_S)
    log = simulate(sc).log
    assert set(TOLERANCE) == set(KEYS)
    for key in KEYS:  # NaN (nothing learned) must stay NaN
        np.testing.assert_allclose(log[key], stored[f"{scenario}/{controller}/{key}"], rtol=0.0,
                                   atol=TOLERANCE[key], err_msg=key)
