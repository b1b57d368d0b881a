"""A scenario file of your own: start from a built-in one, change a few keys, run it, view it.

Writes ``stiff_wall.toml``, which ``extends = "paper-tuned"`` (the paper's task with the tuned RBF
networks) and changes three keys: a stiffer wall K_e (``--wall-stiffness``, default 3000 N/m instead of
800), a softer impedance spring K_m (``--impedance-stiffness``, default 600 N/m instead of 900) and a
heavier impedance mass M_m (``--impedance-mass``, default 2 kg instead of 1). The last one is needed:
against the stiffer wall, with paper-tuned's large adaptation gains and M_m = 1 kg, the run diverges
when the reference comes back into the wall at t ≈ 1.54 s (try ``--impedance-mass 1``); a heavier model
halves how hard each newton of contact force drives ẍ_d, and so ẍ_r, which drives the D̂_x law.

Runs it with ``simulate``, prints the metrics, and compares the peak contact force with the quasi-static
one the impedance model should reach: in steady contact the model's spring K_m and the wall's K_e are in
series, so the reference pressed δ past the wall gives

    F_e = K_m K_e / (K_m + K_e) · δ,   δ = max over the run of (n · x_c - p)   (0.3 m here).

Then writes ``metrics.json`` (``rbfcontrol.app.outputs``) and the offline viewer page ``viewer.html``
(``rbfcontrol.viewer.record``; open it in a browser, ``viewer.html?t=2`` opens paused at 2 s).

Run:

    .venv/bin/python examples/04_custom_scenario.py
    .venv/bin/python examples/04_custom_scenario.py --wall-stiffness 2000 --duration 10 --out stiff
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from rbfcontrol import Scenario, simulate
from rbfcontrol.app.outputs import write_metrics
from rbfcontrol.errors import RbfControlError

#: Time step [s] at which the reference is sampled to find its deepest point past the wall (1 ms,
#: the control period: the spiral moves 0.9 mm per step).
SAMPLE_PERIOD_S = 1e-3
M_TO_MM = 1e3  # [mm/m]


def scenario_text(wall_stiffness_n_m: float, impedance_stiffness_n_m: float, impedance_mass_kg: float,
                  duration_s: float) -> str:
    """The scenario file: only the keys that differ from ``paper-tuned``."""
    return f"""\
# The paper's task with the tuned networks, against a stiffer wall, with a softer, heavier impedance model.
extends = "paper-tuned"

[environment]
stiffness = {wall_stiffness_n_m!r:<12} # [N/m] K_e (paper-tuned: 800)

[impedance]
stiffness = {impedance_stiffness_n_m!r:<12} # [N/m] K_m (paper-tuned: 900)
mass = {impedance_mass_kg!r:<17} # [kg] M_m (paper-tuned: 1)

[simulation]
duration = {duration_s!r:<13} # [s]
"""


def quasi_static_peak_force_n(scenario: Scenario) -> tuple[float, float]:
    """(δ [m], F [N]): the reference's deepest point past the wall and the series-spring force there."""
    wall = scenario.wall
    if wall is None:
        return 0.0, 0.0
    times_s = np.arange(0.0, scenario.duration_s, SAMPLE_PERIOD_S)
    x_c_m = scenario.trajectory.evaluate_many(times_s)[0]
    depth_m = max(float(np.max(x_c_m @ wall.normal_array - wall.position_m)), 0.0)
    k_m, k_e = scenario.impedance.stiffness_n_m, wall.stiffness_n_m
    return depth_m, k_m * k_e / (k_m + k_e) * depth_m


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--wall-stiffness", type=float, default=3000.0,
                        help="K_e [N/m] (default: %(default)s, almost 4× the paper's 800)")
    parser.add_argument("--impedance-stiffness", type=float, default=600.0,
                        help="K_m [N/m] (default: %(default)s, two thirds of the paper's 900)")
    parser.add_argument("--impedance-mass", type=float, default=2.0,
                        help="M_m [kg] (default: %(default)s, twice the paper's 1; see above)")
    parser.add_argument("--duration", type=float, default=4.0,
                        help="simulated time [s] (default: %(default)s, two turns of the spiral)")
    parser.add_argument("--out", type=Path, default=Path("examples_output/stiff_wall"),
                        help="folder for the scenario file, metrics.json and viewer.html (default: %(default)s)")
    parser.add_argument("--no-viewer", action="store_true", help="skip viewer.html (it takes about a second)")
    args = parser.parse_args(argv)

    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "stiff_wall.toml"
    path.write_text(scenario_text(args.wall_stiffness, args.impedance_stiffness, args.impedance_mass,
                                   args.duration))
    try:
        scenario = Scenario.load(path)  # validated: a bad value is refused here, naming its key
        result = simulate(scenario)
    except RbfControlError as err:  # ScenarioError, UnreachableTrajectoryError, SimulationError, ...
        print(f"error: {err}", file=sys.stderr)
        return 2

    m = result.metrics
    depth_m, expected_n = quasi_static_peak_force_n(scenario)
    k_e = f"{scenario.wall.stiffness_n_m:g} N/m" if scenario.wall is not None else "no wall"
    print(f"wrote {path} (extends paper-tuned): K_e = {k_e}, K_m = {scenario.impedance.stiffness_n_m:g} N/m, "
          f"M_m = {scenario.impedance.mass_kg:g} kg, {scenario.duration_s:g} s, controller {result.controller!r}, "
          f"{result.meta['substeps']} plant sub-step(s) per period")
    print(f"RMS |x_d - x|            {m['rms_impedance_error_m'] * M_TO_MM:9.4f} mm")
    print(f"RMS |x_d - x|, last 2 s  {m['rms_impedance_error_last_2s_m'] * M_TO_MM:9.4f} mm")
    print(f"RMS force error          {m['rms_force_error_N']:9.4f} N  (F_e against K_e · depth of x_d)")
    print(f"peak F_e                 {m['peak_force_N']:9.2f} N")
    if expected_n > 0:
        print(f"quasi-static peak F_e    {expected_n:9.2f} N  (K_m K_e/(K_m + K_e) · {depth_m:.4f} m; "
              f"run / expected = {m['peak_force_N'] / expected_n:.4f})")
    else:
        print("quasi-static peak F_e         0 N  (the reference never enters the wall)")
    if m["final_rel_err_Gx"] is not None:  # None for the pd and exact controllers, which learn nothing
        print(f"|Ĝ_x - G_x| / |G_x|      {m['final_rel_err_Gx']:9.1%}    at the end")
    print(f"wrote {write_metrics(result, args.out)}")
    if not args.no_viewer:
        from rbfcontrol.viewer import record  # imports meshcat, so only when asked for

        print(f"wrote {record(result, args.out / 'viewer.html')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
