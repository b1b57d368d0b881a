"""summary.png's axes and heat map (issue 34): a swept key's axis is logarithmic when its values span more than a
factor of 10 at a constant ratio; a grid of two keys is drawn as a heat map of the metric. No run is simulated:
the rows are made up, their metric a known function of the grid's values."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from sweep_text import write_spec

from rbfcontrol.sweep.figure import FIGURE, grid_cells, log_axis, write_figure
from rbfcontrol.sweep.journal import Row
from rbfcontrol.sweep.spec import load_spec

GRID_3X4 = """\
scenario = "paper"
controller = "rbf"

[grid]
"controller.gamma" = [40.0, 0.4, 4.0]
"controller.k" = [100.0, 200.0, 300.0, 400.0]
"""


@pytest.mark.parametrize(("values", "log"), [
    ([0.4, 4.0, 40.0], True),  # a factor of 100 at the ratio 10
    ([1.0, 2.0, 4.0, 8.0, 16.0], True),  # a factor of 16 at the ratio 2
    ([40.0, 0.4, 4.0, 4.0], True),  # order and repeats do not matter
    ([1.0, 3.0, 9.0], False),  # a constant ratio, but a factor of 9 only
    ([100.0, 200.0, 300.0, 400.0], False),  # evenly spaced
    ([1.0, 2.0, 50.0], False),  # a factor of 50 at no constant ratio
    ([-1.0, 10.0, -100.0], False),  # not all positive
    ([5.0], False),
    (["a", "b"], False),  # not numbers
])
def test_a_key_axis_is_logarithmic_only_beyond_a_factor_of_10_at_a_constant_ratio(values: list, log: bool) -> None:
    assert log_axis(values) is log


def _rows(spec_keys: tuple[str, str], gammas: list[float], ks: list[float]) -> list[Row]:
    """One row per pair, its metric 1e-3 × gamma + 1e-6 × k [m]; the run at gamma = 4, k = 300 stopped."""
    rows = []
    for i, (g, k) in enumerate((g, k) for g in gammas for k in ks):
        stopped = (g, k) == (4.0, 300.0)
        rows.append(Row(run_id=i, params={spec_keys[0]: g, spec_keys[1]: k}, status="stopped" if stopped else "ok",
                        error="diverged" if stopped else "",
                        metrics={} if stopped else {"rms_impedance_error_m": 1e-3 * g + 1e-6 * k},
                        wall_time_s=1.0))
    return rows


def test_a_two_key_grid_is_drawn_as_a_heat_map_of_the_metric(tmp_path: Path) -> None:
    spec = load_spec(write_spec(tmp_path, GRID_3X4))
    rows = _rows(spec.keys, [40.0, 0.4, 4.0], [100.0, 200.0, 300.0, 400.0])
    xs, ys, cells = grid_cells(spec, "rms_impedance_error_m", [r for r in rows if r.status == "ok"])
    assert xs == [0.4, 4.0, 40.0] and ys == [100.0, 200.0, 300.0, 400.0]
    expected = 1e-3 * np.array(xs)[None, :] + 1e-6 * np.array(ys)[:, None]
    expected[2, 1] = math.nan  # the stopped run has no metric: a blank cell
    np.testing.assert_allclose(cells, expected, rtol=0, atol=1e-15)
    path = write_figure(spec, rows, tmp_path)
    assert path == tmp_path / FIGURE and path.stat().st_size > 10_000
