"""Three controllers on the paper's task: PD, the adaptive RBF controller, and the exact model.

Runs the ``paper`` scenario (3R arm, spiral reference, 800 N/m wall, impedance model of Sect. 4) once
per controller with ``simulate``, prints the RMS impedance error |x_d - x| [mm] and the peak contact
force [N] of each, and saves a plot of |x_d - x| over time for the three.

- ``pd``: eq. (21) without the networks (the baseline);
- ``rbf``: eq. (21) with the RBF networks adapted online by eq. (23);
- ``exact``: eq. (21) with Pinocchio's true D_x, C_x, G_x (the best a model-based law can do).

Run:

    .venv/bin/python examples/03_compare_controllers.py
    .venv/bin/python examples/03_compare_controllers.py --scenario paper-tuned --duration 10 --out tuned.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rbfcontrol import Result, Scenario, simulate
from rbfcontrol.errors import RbfControlError, SimulationError

CONTROLLERS = ("pd", "rbf", "exact")
M_TO_MM = 1e3  # [mm/m]
#: Plot floor [mm] (0.1 µm): the error starts at 0 at t = 0, which a log axis cannot show.
PLOT_FLOOR_MM = 1e-4


def run(scenario: Scenario, controller: str) -> Result:
    """One run; a run that stops early (divergence, singularity) still gives its log so far."""
    try:
        return simulate(scenario, controller)
    except SimulationError as err:
        print(f"{controller}: {err}", file=sys.stderr)
        if not isinstance(err.result, Result):  # simulate attaches it; anything else is a bug upstream
            raise
        return err.result


def plot(results: dict[str, Result], path: Path, title: str) -> None:
    import matplotlib  # imported here: the table above does not need it

    matplotlib.use("Agg")  # files only, no display
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))  # [in]
    for name, result in results.items():
        error_mm = np.linalg.norm(result.log["x_d"] - result.log["x"], axis=1) * M_TO_MM
        ax.semilogy(result.log["t"], np.maximum(error_mm, PLOT_FLOOR_MM), label=name, lw=1)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("|x_d − x| [mm]")
    ax.set_title(title)
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)  # [dots per inch]
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper", help="built-in scenario name or TOML file (default: paper)")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="simulated time [s] (default: %(default)s, two turns of the spiral)")
    parser.add_argument("--out", type=Path, default=Path("examples_output/compare.png"),
                        help="plot file (default: %(default)s)")
    args = parser.parse_args(argv)
    try:
        scenario = Scenario.load(args.scenario).with_overrides(duration_s=args.duration)
    except RbfControlError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    results = {name: run(scenario, name) for name in CONTROLLERS}
    print(f"scenario {scenario.name!r}, {scenario.duration_s:g} s at {1 / scenario.dt_s:g} Hz")
    print(f"{'controller':<10} {'RMS |x_d-x| [mm]':>17} {'max [mm]':>9} {'peak F_e [N]':>13} {'run [s]':>8}")
    for name, result in results.items():
        m = result.metrics
        print(f"{name:<10} {m['rms_impedance_error_m'] * M_TO_MM:17.4f} {m['max_impedance_error_m'] * M_TO_MM:9.3f} "
              f"{m['peak_force_N']:13.2f} {m['wall_seconds']:8.2f}" + ("  (stopped)" if result.stopped else ""))
    plot(results, args.out, f"{scenario.name}: impedance error per controller")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
