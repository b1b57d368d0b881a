"""Write ``tests/data/reference_runs.npz``: the logs of short runs that ``tests/test_reference_runs.py``
compares every later run against.

Run only when a change is meant to alter the arithmetic of a run (and say so in its commit):

    .venv/bin/python tests/data/make_reference_runs.py
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

RUNS = (("paper", "rbf"), ("paper", "exact"), ("paper-tuned", "rbf"))
DURATION_S = 2.0  # [s] of each run
KEYS = ("t", "x_c", "x_d", "x", "F_e", "F_x", "q", "dq", "tau", "err_Dx", "err_Cx", "err_Gx")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("reference_runs.npz"))
    args = parser.parse_args(argv)
    arrays = {}
    for scenario, controller in RUNS:
        log = simulate(Scenario.load(scenario).with_overrides(controller=controller, duration_s=DURATION_S)).log
        arrays.update({f"{scenario}/{controller}/{key}": log[key] for key in KEYS})
    np.savez_compressed(args.out, **arrays)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
