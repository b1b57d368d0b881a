"""The columns of a sweep's results table and their units: the run id, the swept scenario keys (units from
the scenario schema), the metrics of ``metrics.json`` (units from their names), the status, the error and
the wall time.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from ..scenario.overrides import key_unit
from ..sim.heldout import summary
from ..sim.metrics import compute_metrics

#: Statuses of a run: completed; stopped midway (diverged, near-singular, interrupted: ``error`` says where);
#: refused before it ran (its scenario or path was not acceptable); failed (an unexpected error, or its worker
#: process died).
STATUSES = ("ok", "stopped", "refused", "failed")
RUN_ID, STATUS, ERROR, WALL = "run_id", "status", "error", "wall_time_s"
#: The path a run took (:mod:`rbfcontrol.sim.engine.declaration`): ``compiled`` or ``reference``, the scenario key
#: that made it fall back (empty when none did), and the episodes of its batch (1: alone).
ENGINE_PATH, ENGINE_KEY, BATCH_SIZE = "engine_path", "engine_key", "batch_size"
#: Only for a search: True when the run is ok and meets every constraint.
FEASIBLE = "feasible"
#: Metrics added to ``compute_metrics``'s by :func:`rbfcontrol.scenario.simulation.simulate`: the loop's own
#: time, and for a learning controller the held-out learning errors (medians and 90th percentiles) and the
#: number of held-out states they were taken at.
EXTRA_METRICS = ("loop_seconds", *summary({}, "heldout"), "heldout_states")
#: Unit of a metric by the end of its name (the metrics carry their units in their names).
_SUFFIX_UNITS = (("_N_per_s", "N/s"), ("_seconds", "s"), ("_m", "m"), ("_N", "N"), ("_err_Dx", "kg"),
                 ("_err_Cx", "kg/s"), ("_err_Gx", "N"))


@cache
def metric_names() -> tuple[str, ...]:
    """The numbers of a run's ``metrics.json``, in their order there. Taken from the function that computes
    them (an empty log has every key, with NaN values), so the list cannot drift from the metrics."""
    empty = compute_metrics({"t": np.zeros(0)}, 1.0, 0.0)
    return (*empty, *(name for name in EXTRA_METRICS if name not in empty))


def metric_unit(name: str) -> str:
    """``m``, ``N``, ``N/s``, ``s``, the unit of a learned matrix's error, or ``-`` (counts and relative
    errors)."""
    if "rel_err" in name:
        return "-"
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    return "-"


def header(name: str) -> str:
    """A column's name with its unit, for the summary: ``controller.gamma [kg s²/m²]``,
    ``rms_impedance_error_m [m]``."""
    if name in (RUN_ID, STATUS, ERROR, FEASIBLE, ENGINE_PATH, ENGINE_KEY):
        return name
    if name == WALL:
        return "wall time [s]"
    unit = metric_unit(name) if name in metric_names() else key_unit(name)
    return f"{name} [{unit}]" if unit else name
