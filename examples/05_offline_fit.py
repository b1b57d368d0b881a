"""What the RBF networks can represent: offline least-squares fits against the number of nodes.

Independent of the adaptive law: samples states in a tube around the ``paper-tuned`` scenario's path
(``rbfcontrol.sim.sampling.tube_samples``: ±5 cm around the impedance path, ±0.2 m/s around its velocity),
computes Pinocchio's D_x, C_x, G_x there, fits the networks' weights by least squares
(``fitting.fit``) for a few node counts, and prints the median relative error ‖M̂ - M‖/‖M‖ on held-out
states of the same tube (``fitting.relative_errors``). The networks are those of the scenario
(centres sampled along the path's inverse kinematics, widths 2× their spacing), built by
``rbfcontrol.scenario.build.make_controller`` with only the node count (and, if given, the width factor)
changed. The defaults reproduce the "path, b from spacing ×2" rows of
benchmarks/results/approximation.md; ``--width-factor 3`` gives its best rows (README: 0.6 % on D_x,
0.4 % on G_x with 40 nodes).

Run:

    .venv/bin/python examples/05_offline_fit.py
    .venv/bin/python examples/05_offline_fit.py --nodes 10 40 80 160 --train 500 --test 200
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from rbfcontrol import RbfControlError, Scenario
from rbfcontrol.control import fitting
from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.scenario.build import make_controller, make_robot, plan_run
from rbfcontrol.sim.sampling import tube_samples

#: Seeds [-] of the training and the held-out samples: different, so that the test states are new.
TRAIN_SEED, TEST_SEED = 1, 2


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenario", default="paper-tuned",
                        help="built-in scenario or TOML file whose path and networks are used (default: %(default)s)")
    parser.add_argument("--nodes", type=int, nargs="+", default=[5, 10, 20, 40],
                        help="node counts [-] to try (default: %(default)s; paper-tuned runs 40)")
    parser.add_argument("--width-factor", type=float, default=None,
                        help="b = factor × centre spacing [-] (default: the scenario's, 2 for paper-tuned)")
    parser.add_argument("--train", type=int, default=3000,
                        help="training states [-] (default: %(default)s, as benchmarks/bench_approximation.py)")
    parser.add_argument("--test", type=int, default=1000,
                        help="held-out states [-] (default: %(default)s, as benchmarks/bench_approximation.py)")
    args = parser.parse_args(argv)
    if min(args.nodes) < 1 or args.train < 1 or args.test < 1:
        parser.error("--nodes, --train and --test must be at least 1")
    if args.width_factor is not None and not args.width_factor > 0:
        parser.error("--width-factor must be positive")

    start = time.perf_counter()
    try:
        scenario = Scenario.load(args.scenario)
    except RbfControlError as err:  # an unknown name or a bad file: one line, naming the input
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.width_factor is not None:
        scenario = dataclasses.replace(scenario, rbf=dataclasses.replace(scenario.rbf, width_factor=args.width_factor))
    robot = make_robot(scenario)
    run_plan = plan_run(scenario, robot)  # the joint path along the impedance path: the centres
    train = tube_samples(robot, run_plan, args.train, seed=TRAIN_SEED)
    test = tube_samples(robot, run_plan, args.test, seed=TEST_SEED)
    print(f"scenario {scenario.name!r}: centres {scenario.rbf.centres!r}, widths {scenario.rbf.width_rule!r} "
          f"(factor {scenario.rbf.width_factor:g}); "
          f"{args.train} training and {args.test} held-out states ({time.perf_counter() - start:.1f} s)")
    print("median (95th percentile) held-out relative error ‖M̂ - M‖/‖M‖ [%]")
    print(f"{'nodes':>5}  {'D_x':>15}  {'C_x':>15}  {'G_x':>15}")
    for nodes in sorted(set(args.nodes)):
        sized = dataclasses.replace(scenario, rbf=dataclasses.replace(scenario.rbf, nodes=nodes))
        controller = make_controller(sized, "rbf", robot, run_plan)
        if not isinstance(controller, RBFAdaptiveController):  # "rbf" always builds one
            raise TypeError(f"make_controller('rbf') gave a {type(controller).__name__}")
        networks = controller.networks
        fitting.fit(networks, train)
        errors = fitting.relative_errors(networks, test)
        cells = [f"{100 * np.median(errors[k]):6.2f} ({100 * np.percentile(errors[k], 95):6.2f})"
                 for k in ("Dx", "Cx", "Gx")]
        print(f"{nodes:5d}  " + "  ".join(f"{c:>15}" for c in cells))
    print(f"done in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
