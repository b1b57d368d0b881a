"""Runs whose inputs moved by a last-bit amount: how much a closed loop, or 60 s of least squares, amplifies
the round-off that differs between CPUs (libm, NumPy's and OpenBLAS's SIMD paths). CI cannot change its CPU;
scaling a run's inputs by 1 + 1e-15 (a few ulps) perturbs every step's arithmetic by the same order, which is
what another CPU does. The tests that compare a rerun with a committed array (tests/test_reference_runs.py,
tests/test_learning.py) set their tolerances from these measurements and check them with a nudged run.

Measure (prints the largest change of each compared quantity, per run):

    .venv/bin/python tests/last_bits.py
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario

#: The relative nudge [-] of every input named below: a few ulps, as a different CPU's last bits.
LAST_BITS = 1e-15
#: The inputs nudged: numbers that enter every period's arithmetic (the reference, the wall, the impedance
#: model, the controller's gains). Keys absent from a scenario's tables are skipped.
NUDGED_KEYS = ("trajectory.center", "trajectory.radius", "trajectory.amplitudes", "environment.stiffness",
               "impedance.mass", "impedance.damping", "impedance.stiffness", "controller.lambda", "controller.k")


def _table_value(scenario: Scenario, dotted: str) -> Any:
    table, key = dotted.split(".")
    return scenario.raw.get(table, {}).get(key)


def nudged(scenario: Scenario, factor: float = 1.0 + LAST_BITS) -> Scenario:
    """``scenario`` with each of :data:`NUDGED_KEYS` its file holds multiplied by ``factor`` (rebuilt from its
    tables: apply ``with_overrides`` after this, not before)."""
    values: dict[str, Any] = {}
    for dotted in NUDGED_KEYS:
        value = _table_value(scenario, dotted)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            values[dotted] = float(value) * factor
        elif isinstance(value, list):
            values[dotted] = (np.asarray(value, dtype=float) * factor).tolist()
    return apply_overrides(scenario, values)


def largest_change(a: Mapping[str, np.ndarray], b: Mapping[str, np.ndarray], keys: tuple[str, ...]) -> dict[str, float]:
    """The largest absolute difference per key; NaN where both are NaN (nothing learned) counts as none."""
    out = {}
    for key in keys:
        diff = np.abs(np.asarray(a[key], dtype=float) - np.asarray(b[key], dtype=float))
        out[key] = float(np.max(np.where(np.isnan(a[key]) & np.isnan(b[key]), 0.0, diff), initial=0.0))
    return out


#: The nudges measured by ``main``: a few ulps up and down, the size of another CPU's last-bit differences.
MEASURED_FACTORS = (1.0 + 1e-15, 1.0 - 1e-15, 1.0 + 4e-15, 1.0 - 4e-15)


def main() -> int:
    from rbfcontrol.scenario.simulation import simulate

    sys.path.insert(0, str(Path(__file__).with_name("data")))
    from make_reference_runs import DURATION_S, KEYS, RUNS

    print(f"largest change over the nudges {', '.join(f'{f - 1:+.0e}' for f in MEASURED_FACTORS)}:")
    for name, controller in RUNS:
        base = Scenario.load(name)
        plain = simulate(base.with_overrides(controller=controller, duration_s=DURATION_S)).log
        worst = dict.fromkeys(KEYS, 0.0)
        for factor in MEASURED_FACTORS:
            moved = simulate(nudged(base, factor).with_overrides(controller=controller, duration_s=DURATION_S)).log
            for key, value in largest_change(plain, moved, KEYS).items():
                worst[key] = max(worst[key], value)
        print(f"{name}/{controller}, {DURATION_S:g} s: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items()))
    sc = Scenario.load("excite")
    plain_model = simulate(sc).model
    assert plain_model is not None
    w = plain_model.networks.flat
    changes = []
    for factor in MEASURED_FACTORS:
        moved_model = simulate(nudged(sc, factor)).model
        assert moved_model is not None
        changes.append(float(np.abs(moved_model.networks.flat - w).max()))
    print(f"excite, {sc.duration_s:g} s of rls: the weights' largest change {max(changes):.3g} "
          f"({max(changes) / np.abs(w).max():.3g} of the largest weight, {np.abs(w).max():.3g}; each nudge: "
          + ", ".join(f"{c:.2g}" for c in changes) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
