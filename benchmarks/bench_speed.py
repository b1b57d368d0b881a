"""How fast the 1 kHz loop runs, and how it compares with Robotics Toolbox dynamics.

Measured in one run on one machine (the machines are shared and noisy: compare the ratios, not the
absolute times across runs):

0. whole processes, start-up included (benchmarks/process_timing.py): `rbfcontrol simulate` with and without
   figures and viewer page against the same scenario as a plain NumPy + Pinocchio script
   (benchmarks/plain_loop.py), median of 5 with peak memory; and the import of the simulator against
   `import numpy, pinocchio`;
1. latency of one control period's halves, one Python call each, after a warm-up, with perf_counter_ns:
   `control` (measure x, J, F_e; the controller's step: impedance model, control law, τ = Jᵀ F_x, the impedance
   state and adaptive weights advanced; log row) and `advance` (RK4 plant on ABA); p50 / p95 / p99 in µs, for
   pd, rbf and exact. The rbf row without
   the true-matrix logging is the controller proper; then the paper's loop as it runs (stretches of periods in
   one compiled call, rbfcontrol/sim/engine/fused_period.py): the time per period within each stretch between two
   progress calls, p50 / p99, in the best of 3 runs (the lowest median, as `loop_seconds` is the best of 3) and the
   others' medians beside it;
2. the real-time factor of the whole 10 s paper scenario (`simulate`, planning included), best of 3, and of
   its loop alone (`loop_seconds`: the control periods, without planning and the pass after the run), for
   the paper's 3 joints, the UR5's 6 (`ur5-wall`) and the Panda's 7 (`panda-wall`); and one run's phases
   (build with planning, loop, the learned-vs-true log's true matrices after the run);
3. the control-step cost against the number of RBF nodes (paper-tuned networks);
4. the same closed loop with the plant integrated on Robotics Toolbox for Python's `DHRobot.accel`
   (benchmarks/rtb_plant.py, same DH table, same RK4), and the per-step dynamics quantities (FK, J, J̇, D,
   C, G and four forward dynamics) in both libraries: ratios. RTB's rne is first checked against
   Pinocchio's rnea on every preset.

Usage: python benchmarks/bench_speed.py [--rtb-duration S] [--out DIR]
Writes speed.md and speed.json into DIR (default benchmarks/results). Needs the `bench` extra
(pip install -e ".[bench]") for part 4; without it that part is skipped and says so.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.scenario.build import build, make_robot
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate
from rbfcontrol.sim.loop import PROGRESS_EVERY

WARMUP_STEPS = 500
NODE_COUNTS = (10, 20, 40, 80, 160, 320)
STRETCH_RUNS = 3  # runs of the paper's loop timed in stretches; the best is reported (section 1's last paragraph)


def percentiles(ns: np.ndarray) -> tuple[float, float, float]:
    us = ns / 1e3
    return float(np.percentile(us, 50)), float(np.percentile(us, 95)), float(np.percentile(us, 99))


def halves(scenario: Scenario, kind: str, log_true: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-step ns of control() and advance() over the run, after WARMUP_STEPS."""
    loop = build(scenario, kind).loop(log_true_matrices=log_true)
    clock = time.perf_counter_ns
    ctl = np.empty(loop.steps, dtype=np.int64)
    adv = np.empty(loop.steps, dtype=np.int64)
    for k in range(loop.steps):
        t0 = clock()
        tau = loop.control(k)
        t1 = clock()
        loop.advance(tau)
        t2 = clock()
        ctl[k], adv[k] = t1 - t0, t2 - t1
    return ctl[WARMUP_STEPS:], adv[WARMUP_STEPS:]


def stretch_periods(scenario: Scenario) -> tuple[np.ndarray, bool]:
    """µs per period within each stretch of PROGRESS_EVERY periods of one run (between two progress calls), and
    whether the run took the stretches (the fused period on the compiled plant)."""
    loop = build(scenario, "rbf").loop()
    stretches = loop._fused is not None and getattr(loop.plant, "compiled_step", None) is not None
    stamps: list[float] = []
    loop.run(progress=lambda done, total: stamps.append(time.perf_counter()))
    return np.diff(np.array(stamps[:-1])) / PROGRESS_EVERY * 1e6, stretches  # the last call is the run's end


def stepping_seconds(scenario: Scenario, plant: object | None) -> tuple[float, int]:
    """Wall time [s] of the stepping alone (no planning) and the step count."""
    loop = build(scenario, "rbf", plant=plant).loop()  # type: ignore[arg-type]
    t0 = time.perf_counter()
    for k in range(loop.steps):
        loop.advance(loop.control(k))
    return time.perf_counter() - t0, loop.steps


def run_phases(scenario: Scenario) -> dict[str, float]:
    """Wall time [s] of one run's phases (the section 2c text says which) and its steps without true D_x."""
    t0 = time.perf_counter()
    loop = build(scenario, "rbf").loop()
    build_s = time.perf_counter() - t0
    run = loop.run()
    run_s = time.perf_counter() - t0 - build_s
    return {"build_s": build_s, "loop_s": run.loop_seconds, "after_s": run_s - run.loop_seconds,
            "nan_rows": float(np.count_nonzero(np.isnan(run.log["err_Dx"])))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--rtb-duration", type=float, default=2.0, help="simulated seconds for part 4 (default 2)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    paper = Scenario.load("paper")
    tuned = Scenario.load("paper-tuned")
    simulate(paper.with_overrides(duration_s=0.1), "rbf")  # build or load the kernels, warm the caches
    payload: dict[str, object] = {}

    # 0. whole processes
    from process_timing import whole_process

    processes, import_times = whole_process()
    payload["processes"], payload["imports"] = processes, import_times

    # 1. latency
    lat_rows = []
    for label, sc, kind, log_true in (("pd", paper, "pd", True), ("rbf (paper)", paper, "rbf", True),
                                      ("rbf (paper-tuned, 40 nodes)", tuned, "rbf", True),
                                      ("rbf (paper-tuned), no true-matrix logging", tuned, "rbf", False),
                                      ("exact", paper, "exact", True)):
        ctl, adv = halves(sc, kind, log_true)
        c, a, total = percentiles(ctl), percentiles(adv), percentiles(ctl + adv)
        payload[f"latency {label}"] = {"control_us": c, "advance_us": a, "period_us": total}
        lat_rows.append((label, *c, *a, total[0], total[2]))
        print(f"{label:<44s} control p50 {c[0]:.1f} µs, p99 {c[2]:.1f} µs; advance p50 {a[0]:.1f} µs", flush=True)
    runs = sorted(((float(np.median(us)), us, compiled) for us, compiled in
                   (stretch_periods(paper) for _ in range(STRETCH_RUNS))), key=lambda run: run[0])
    medians = [median for median, _, _ in runs]
    _, stretch_us, stretched = runs[0]  # the best run: the lowest median (the other runs' medians are reported too)
    stretch = (medians[0], float(np.percentile(stretch_us, 99)), len(stretch_us))
    payload["stretches rbf (paper)"] = {"period_us_p50": stretch[0], "period_us_p99": stretch[1],
                                        "stretches": stretch[2], "compiled": stretched, "runs_p50": medians}
    print(f"rbf (paper) as it runs: {stretch[0]:.1f} µs a period (p50), p99 {stretch[1]:.1f} µs; medians of the "
          f"{STRETCH_RUNS} runs {', '.join(f'{m:.1f}' for m in medians)} µs", flush=True)

    # 2. real-time factor of the whole paper scenario
    rtf_rows = []
    for label, sc in (("paper (rbf)", paper), ("paper-tuned (rbf)", tuned)):
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            simulate(sc)
            walls.append(time.perf_counter() - t0)
        best = min(walls)
        rtf_rows.append((label, sc.duration_s, best, float(np.median(walls)), sc.duration_s / best))
        payload[f"rtf {label}"] = {"best_s": best, "median_s": float(np.median(walls)),
                                   "real_time_factor": sc.duration_s / best}
        print(f"{label}: {sc.duration_s:g} s simulated in {best:.3f} s (×{sc.duration_s / best:.1f} real time)",
              flush=True)

    # 2b. the loop alone, against the number of joints
    joint_rows = []
    for label, name in (("paper (3 joints)", "paper"), ("ur5-wall (6 joints)", "ur5-wall"),
                        ("panda-wall (7 joints)", "panda-wall")):
        sc = Scenario.load(name)
        loops = [simulate(sc).metrics["loop_seconds"] for _ in range(3)]
        best = min(loops)
        periods = round(sc.duration_s / sc.dt_s)
        joint_rows.append((label, sc.duration_s, best, sc.duration_s / best, 1e6 * best / periods))
        payload[f"loop {name}"] = {"loop_s": loops, "real_time_factor": sc.duration_s / best}
        print(f"{label}: loop {best:.3f} s (×{sc.duration_s / best:.1f})", flush=True)

    # 2c. where one run's time goes, in this process (the kernels loaded: planning is not overlapped here)
    phase_rows = []
    for label, sc in (("paper (rbf)", paper), ("paper-tuned (rbf)", tuned)):
        runs = [run_phases(sc) for _ in range(3)]
        best = {key: min(r[key] for r in runs) for key in runs[0]}
        phase_rows.append((label, best["build_s"], best["loop_s"], best["after_s"], int(best["nan_rows"])))
        payload[f"phases {label}"] = best
        print(f"{label}: build {best['build_s']:.3f} s, loop {best['loop_s']:.3f} s, after {best['after_s']:.3f} s",
              flush=True)

    # 3. cost against nodes
    node_rows = []
    short = tuned.with_overrides(duration_s=2.0)
    for nodes in NODE_COUNTS:
        sc = dataclasses.replace(short, rbf=dataclasses.replace(short.rbf, nodes=nodes))
        ctl, _ = halves(sc, "rbf", False)
        p = percentiles(ctl)
        node_rows.append((nodes, *p))
        payload[f"nodes {nodes}"] = {"control_us": p}
        print(f"{nodes:4d} nodes: control p50 {p[0]:.1f} µs", flush=True)

    # 4. Robotics Toolbox
    rtb_text = ""
    try:
        from rtb_plant import RTBPlant, dh_robot
    except ImportError as err:
        rtb_text = f"\n## Robotics Toolbox comparison\n\nSkipped: {err} (install the `bench` extra).\n"
    else:
        rtb_text = rtb_section(args.rtb_duration, payload)
        del RTBPlant, dh_robot
    args.out.mkdir(parents=True, exist_ok=True)
    save_json("speed", payload, args.out)
    text = header("Speed of the closed loop")
    base = processes["plain NumPy + Pinocchio script (baseline)"]["wall_s"]
    text += "## 0. Whole processes (median of 5 after a warm-up, the commands taking turns; GNU time)\n\n"
    text += table(("command", "wall [s]", "÷ plain script", "peak memory [MiB]"),
                  [(k, v["wall_s"], v["wall_s"] / base, v["peak_mib"]) for k, v in processes.items()])
    imp = list(import_times.values())
    text += "\n" + table(("import", "wall [s]", "peak memory [MiB]"),
                         [(k, v["wall_s"], v["peak_mib"]) for k, v in import_times.items()])
    text += ("\nPeak memory is GNU time's `%M`: the largest resident set of one process. The command's helpers are "
             "processes of their own beside it: the figures' worker (rbfcontrol/app/figure_workers.py: forked when "
             "the command starts, after NumPy and before Pinocchio; it imports matplotlib and, once the loop's "
             "log is complete, draws one share of the figures and forks a child for the other) and, with numba's "
             "kernels, the first run's planning child (forked, sharing most of its pages). The kernels come from "
             "the library compiled ahead of time (rbfcontrol/compiled.py: loaded in about a millisecond, without "
             "numba or LLVM); the `RBFCONTROL_KERNELS=jit` rows are the same commands with numba's just-in-time "
             "kernels loaded from its cache, as before the library.\n")
    text += (f"\nThe simulator's import costs {imp[1]['wall_s'] - imp[0]['wall_s']:.2f} s beyond "
             "`import numpy, pinocchio` (yourdfpy, scipy and matplotlib load only when a run needs them, numba "
             "only without the compiled library).\n\n")
    text += "## 1. One control period, split in its halves (µs)\n\n"
    text += table(("loop", "control p50", "p95", "p99", "advance p50", "p95", "p99", "period p50", "period p99"),
                  lat_rows)
    text += ("\n`control` = measure (FK, J), contact force, impedance model, control law, τ = Jᵀ F_x, the log row "
             "(`exact` also Pinocchio's true D_x, C_x, G_x, which its law needs; for the others the learned-vs-true "
             "log's are computed after the run, section 2c, and \"no true-matrix logging\" skips that too); "
             "`advance` = RK4 plant (4 × ABA with the wall's reaction), impedance state, adaptive weights. Every "
             "row takes the fused period (rbfcontrol/sim/engine/fused_period.py: the control half in one compiled "
             "call, the impedance state and the weights with it; exact reads D, C, G and J̇ from the C++ copy of the "
             "arm) and, where it was built, the compiled plant (rbfcontrol/sim/engine/native_plant.py: Pinocchio's "
             "ABA in C++, one call a step), each half called from Python here to time it apart.\n\n")
    how = ("in stretches of periods, each one compiled call with the plant's steps (the fused period on the "
           "compiled plant)" if stretch_us.size and stretched else "one fused call a period (no compiled plant)")
    text += (f"The paper's rbf loop as `simulate` runs it, {how}: {stretch[0]:.1f} µs a period at the median and "
             f"{stretch[1]:.1f} µs at p99, over the {stretch[2]} stretches of {PROGRESS_EVERY} periods between two "
             f"progress calls of a 10 s run, the best of {STRETCH_RUNS} (the lowest median, as the loop's time below "
             f"is the best of 3; the medians of the {STRETCH_RUNS} runs: "
             f"{', '.join(f'{m:.1f}' for m in medians)} µs). A period inside a stretch cannot be timed from Python; "
             "these are each stretch's mean.\n\n")
    text += "## 2. Whole paper scenario (10 s at 1 kHz, RK4, planning included), best of 3\n\n"
    text += table(("scenario", "simulated [s]", "best wall [s]", "median wall [s]", "real-time factor"), rtf_rows)
    text += "\nThe loop alone (`loop_seconds`: the control periods, best of 3), against the number of joints:\n\n"
    text += table(("scenario", "simulated [s]", "loop [s]", "real-time factor", "per period [µs]"), joint_rows)
    text += ("\nOne run's time by phase (best of 3 each, in this process with the kernels loaded): `build` = "
             "the arm, planning (inverse kinematics and feasibility along the path), the networks and the plant; "
             "`loop` = the control periods (`loop_seconds`); `after the run` = the learned-vs-true log's true "
             "D_x, C_x, G_x at every logged state, in one compiled call on the C++ copy of the arm "
             "(model_matrices). The last column counts "
             "the logged steps whose true matrices are missing (0: the log is complete).\n\n")
    text += table(("scenario", "build [s]", "loop [s]", "after the run [s]", "steps without true D_x"),
                  phase_rows)
    text += "\n## 3. Control-step cost against RBF nodes (paper-tuned networks, no true-matrix logging, µs)\n\n"
    text += table(("nodes", "p50", "p95", "p99"), node_rows)
    text += rtb_text
    text += f"\nRun time: {time.perf_counter() - start:.0f} s.\n"
    (args.out / "speed.md").write_text(text)
    print(f"wrote {args.out / 'speed.md'}")
    return 0


def rtb_section(duration_s: float, payload: dict[str, object]) -> str:
    import pinocchio as pin
    from rtb_plant import RTBPlant, dh_robot

    from rbfcontrol.model.dh import DHTable
    from rbfcontrol.model.presets import preset_names
    from rbfcontrol.model.robot import Robot
    from rbfcontrol.sim.plant import Plant

    rng = np.random.default_rng(0)
    agreement = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in preset_names():
            tab = DHTable.from_preset(name)
            rob, rtbr = Robot.from_dh(tab), dh_robot(tab)
            worst = 0.0
            for _ in range(20):
                q, dq, ddq = (rng.uniform(-1, 1, tab.n) for _ in range(3))
                tau = pin.rnea(rob.model, rob.data, q, dq, ddq)
                worst = max(worst, float(np.abs(tau - rtbr.rne(q, dq, ddq)).max() / np.abs(tau).max()))
            agreement.append((name, worst))
    sc = Scenario.load("paper").with_overrides(duration_s=duration_s)
    table_ = DHTable.from_preset("paper-3r")
    robot = make_robot(sc)
    pin_s, steps = stepping_seconds(sc, Plant(robot, sc.wall, sc.integrator))
    rtb_s, _ = stepping_seconds(sc, RTBPlant(table_, sc.wall))
    loop_ratio = rtb_s / pin_s
    # the per-step dynamics quantities alone, at the same states
    rtbr = dh_robot(table_)
    model, data, fid = robot.model, robot.data, robot.ee_id
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    states = [(rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)) for _ in range(200)]

    def pin_quantities(q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> None:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, fid)
        pin.getFrameJacobian(model, data, fid, lwa)
        pin.computeJointJacobiansTimeVariation(model, data, q, dq)
        pin.getFrameJacobianTimeVariation(model, data, fid, lwa)
        pin.crba(model, data, q)
        pin.computeCoriolisMatrix(model, data, q, dq)
        pin.computeGeneralizedGravity(model, data, q)
        for _ in range(4):
            pin.aba(model, data, q, dq, tau)

    def rtb_quantities(q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> None:
        rtbr.fkine(q)
        rtbr.jacob0(q)
        rtbr.jacob0_dot(q, dq)
        rtbr.inertia(q)
        rtbr.coriolis(q, dq)
        rtbr.gravload(q)
        for _ in range(4):
            rtbr.accel(q, dq, tau)

    timings = {}
    for label, fn in (("pinocchio", pin_quantities), ("roboticstoolbox", rtb_quantities)):
        for s in states[:20]:
            fn(*s)
        t0 = time.perf_counter_ns()
        for s in states:
            fn(*s)
        timings[label] = (time.perf_counter_ns() - t0) / len(states) / 1e3
    quantity_ratio = timings["roboticstoolbox"] / timings["pinocchio"]
    payload["rtb"] = {"loop_pin_s": pin_s, "loop_rtb_s": rtb_s, "loop_ratio": loop_ratio, "steps": steps,
                      "quantities_us": timings, "quantity_ratio": quantity_ratio,
                      "rne_vs_rnea_max_rel": dict(agreement)}
    print(f"RTB plant loop {rtb_s:.2f} s vs Pinocchio {pin_s:.2f} s: ×{loop_ratio:.1f}; quantities "
          f"×{quantity_ratio:.1f}", flush=True)
    text = "\n## 4. Robotics Toolbox for Python (roboticstoolbox-python) on the same DH table\n\n"
    text += ("RTB's `rne` against Pinocchio's `rnea` (20 random states each, max relative difference of τ): "
             + ", ".join(f"{n} {w:.1e}" for n, w in agreement) + ".\n\n")
    text += table(("measure", "Pinocchio", "Robotics Toolbox", "ratio"), [
        (f"closed loop, {duration_s:g} s at 1 kHz, plant on each library (s)", pin_s, rtb_s, loop_ratio),
        ("per-step dynamics quantities: FK, J, J̇, D, C, G, 4 forward dynamics (µs)", timings["pinocchio"],
         timings["roboticstoolbox"], quantity_ratio),
    ])
    text += ("\nIn the closed-loop row only the plant changes library (the controller side stays on Pinocchio), "
             "so the ratio understates what a loop written wholly on RTB would cost; the second row is that "
             "per-step cost.\n")
    return text


if __name__ == "__main__":
    sys.exit(main())
