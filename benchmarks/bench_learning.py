"""What the adaptive laws learn: each law on the paper's circle and on the exciting multisine (`excite`), 60 s.

Laws (rbfcontrol/control/laws.py): `tracking` (the paper's eq. 23, paper-tuned's gains Γ = M = N = 100, 100,
4000), `composite` (eq. 23 with the same gains plus a normalised prediction-error gradient, γ_p = 50 1/s)
and `rls` (eq. 23 with Γ = M = N = 0 plus recursive least squares every 10 periods, as in `excite`). Every run
uses the networks of `excite` (3 × 3 × 3 Gaussians on q over the planned path's box, Ĉ_x linear in q̇) so
that the laws, not the networks, differ. "circle": the paper's circle (centre (1, 1) m, radius 0.3 m, π
rad/s) flat at z = 0.25 m in free space; "excite": the scenario.

For each run: RMS |x_d − x|; the held-out median and 90th percentile of ‖M̂ − M‖/‖M‖ for D_x, G_x and
C_x ẋ (rbfcontrol/sim/heldout.py: 1000 states around the last five sixths of the run); the networks'
offline capacity and the least-squares ceiling of the run's own input-output data on the same states
(rbfcontrol/sim/identification.py), and the ratios to them; the held-out errors against time (the weights
every 5 s). Then `paper-learned` (the paper's task warm-started from `excite`'s model) against `exact` and
against the same networks and law from zero weights over its first 2 s, and the new laws on top of
`paper-robust` (the paper's task with projection, σ-modification and a boundary layer) under its faults
(`fault-noise`: 5 N of sensor noise; `fault-payload`: 0.5 kg at 5 s): weight norm and tracking against the
fault-free run. Last, learning on real arms (benchmarks/learning_arms.py): the parametric baseline and four rbf
layouts on `excite`, `ur5-excite` (UR5, 6 joints) and `panda-excite` (Panda, 7 joints), with the excitations'
regressor condition numbers and joint-limit margins.

Usage: python benchmarks/bench_learning.py [--duration S] [--out DIR]
Writes learning.md, learning.json and learning.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table
from learning_arms import arm_runs, arm_text

from rbfcontrol.control.controllers import RBFAdaptiveController
from rbfcontrol.control.laws import make_law
from rbfcontrol.control.learned_model import LearnedModel
from rbfcontrol.control.networks import RBFNetworks
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.sim.heldout import relative_errors

SNAPSHOT_S = 5.0  # [s] between two weight snapshots of the learning curves
FIRST_S = 2.0  # [s] the window of the warm-start comparison
TIMING_S, TIMING_ROUNDS = 3.0, 5  # [s], [-] the loop-speed runs of each law (loop_timing)
LAWS = {
    "tracking": 'law = "tracking"\ngamma = 100.0\nm = 100.0\nn = 4000.0',
    "composite": 'law = "composite"\ngamma = 100.0\nm = 100.0\nn = 4000.0\ncomposite = 50.0',
    "rls": "",  # excite's own
}
CIRCLE = ('[trajectory]\nkind = "spiral"\ncenter = [1.0, 1.0, 0.25]\nradius = 0.3\nomega = 3.141592653589793\n'
          'z_rate = 0.0\n')
FAULTS = ("fault-noise", "fault-payload")  # paper-robust with 5 N of sensor noise; with a 0.5 kg payload at 5 s
# rls under noise: P(0) = 0.3 I and ρ = 0.2 (a small prior covariance: 5 N of sensor noise moves the weights less;
# with P(0) = I the weight norm grew 2.15× under the noise, past the bound of 2)
ROBUST_LAWS = {"composite": 'law = "composite"\ncomposite = 50.0',
               "rls": 'law = "rls"\ninitial_covariance = 0.3\nrls_gain = 0.2'}
QUANTITIES = (("Dx", "D_x"), ("Gx", "G_x"), ("Cx_dx", "C_x ẋ"))


def scenario(folder: Path, name: str, text: str, duration_s: float) -> Scenario:
    path = folder / f"{name}.toml"
    path.write_text(f'extends = "excite"\n\n{text}\n')
    return Scenario.load(path).with_overrides(duration_s=duration_s)


def robust(folder: Path, base: str, law: str) -> Scenario:
    """A built-in scenario on paper-robust's settings with a new law on top."""
    path = folder / f"{base}-{law}.toml"
    path.write_text(f'extends = "{base}"\n\n[controller]\n{ROBUST_LAWS[law]}\n')
    return Scenario.load(path)


def law_text(law: str, extra: str = "") -> str:
    return (f"[controller]\n{LAWS[law]}\n\n" if LAWS[law] else "") + extra


def curve(result: Result) -> list[tuple[float, dict[str, float]]]:
    """Held-out medians at each snapshot of the weights."""
    assert result.model is not None and result.heldout is not None
    net = result.model.networks
    out = []
    for t_s, flat in result.snapshots:
        errors = relative_errors(RBFNetworks(net.d.layer, net.c.layer, flat, net.c_form), result.heldout)
        out.append((t_s, {k: float(np.median(v)) for k, v in errors.items()}))
    return out


def loop_timing(folder: Path) -> dict[str, float]:
    """The control periods' wall time [s] of a TIMING_S run of each law on each reference, and of the paper's own
    run: the best of TIMING_ROUNDS rounds, the runs of a round interleaved (a shared machine's speed drifts
    within minutes; the 60 s runs above are timed once each, at different moments)."""
    names = {f"{trajectory}-{law}": folder / f"{trajectory}-{law}.toml" for trajectory in ("circle", "excite")
             for law in LAWS}
    scenarios = {key: Scenario.load(path).with_overrides(duration_s=TIMING_S) for key, path in names.items()}
    scenarios["paper"] = Scenario.load("paper").with_overrides(duration_s=TIMING_S)
    best = dict.fromkeys(scenarios, float("inf"))
    for _ in range(TIMING_ROUNDS):
        for key, sc in scenarios.items():
            best[key] = min(best[key], simulate(sc).metrics["loop_seconds"])
    return best


def rms_first(result: Result, window_s: float) -> float:
    err = np.linalg.norm(result.log["x_d"] - result.log["x"], axis=1)[result.log["t"] < window_s]
    return float(np.sqrt(np.mean(err**2)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="run length [s] (default 60)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    folder = args.out / "learning-scenarios"
    folder.mkdir(parents=True, exist_ok=True)
    runs: dict[tuple[str, str], Result] = {}
    for trajectory, text in (("circle", CIRCLE), ("excite", "")):
        for law in LAWS:
            sc = scenario(folder, f"{trajectory}-{law}", text + "\n" + law_text(law), args.duration)
            runs[(trajectory, law)] = result = simulate(sc, references=True, snapshot_period_s=SNAPSHOT_S)
            m = result.metrics
            print(f"{trajectory:7s} {law:10s} D {m['heldout_rel_err_Dx']:.2%} G {m['heldout_rel_err_Gx']:.2%} "
                  f"(ceiling {m['ceiling_rel_err_Dx']:.2%}, {m['ceiling_rel_err_Gx']:.2%}) "
                  f"{time.perf_counter() - start:.0f} s", flush=True)
    # the warm start on the paper's task, against the same networks and law from zero weights
    learned = Scenario.load("paper-learned").with_overrides(duration_s=FIRST_S)
    warm_nets = LearnedModel.load(learned.rbf.weights or "").networks
    zero_nets = RBFNetworks(warm_nets.d.layer, warm_nets.c.layer, c_form=warm_nets.c_form)
    zero_ctrl = RBFAdaptiveController(learned.gains, learned.adaptation, zero_nets,
                                      make_law(learned.law, zero_nets, learned.prediction))
    loops = loop_timing(folder)
    # excite's model with no adaptation at all (warm_nets itself: zero_nets shares only its layers)
    alone_ctrl = RBFAdaptiveController(learned.gains, replace(learned.adaptation, gamma=0.0, m=0.0, n=0.0),
                                       warm_nets, make_law(learned.law, warm_nets, learned.prediction))
    alone = simulate(learned, alone_ctrl)
    warm = {"paper-learned (warm start)": rms_first(simulate(learned), FIRST_S),
            "the same from zero weights": rms_first(simulate(learned, zero_ctrl), FIRST_S),
            "excite's model alone (Γ = M = N = 0)": rms_first(alone, FIRST_S),
            "exact": rms_first(simulate(learned, "exact"), FIRST_S)}
    # how far the models are from the true matrices on the paper's states: excite's as shipped (the run
    # without adaptation), and where eq. (23) takes it over paper-learned's whole run
    drift = simulate(Scenario.load("paper-learned")).metrics
    model_errors = {"excite's model, first 2 s": {k: alone.metrics[f"heldout_rel_err_{k}"] for k in ("Dx", "Gx")},
                    f"paper-learned after {drift['sim_seconds']:g} s": {k: drift[f"heldout_rel_err_{k}"]
                                                                         for k in ("Dx", "Gx")}}
    # the new laws with paper-robust's options, under its faults
    faults = {}
    for law in ("composite", "rls"):
        clean = simulate(robust(folder, "paper-robust", law))
        for fault in FAULTS:
            res = simulate(robust(folder, fault, law))
            faults[f"{law}, {fault}"] = (
                float(np.nanmax(res.log["weight_norm"])) / float(np.nanmax(clean.log["weight_norm"])),
                res.metrics["rms_impedance_error_m"] / clean.metrics["rms_impedance_error_m"])
    # the parametric baseline (docs/parametric.md) with excite's rls law, θ̂ from zero
    parametric = simulate(apply_overrides(Scenario.load("excite"), {
        "controller.kind": "parametric", "controller.theta_initial": "zero", "controller.gamma_theta": 0.0,
        "simulation.duration": args.duration}))
    arms = arm_runs(args.duration, parametric)  # the real arms' excitations (excite's parametric run reused)
    elapsed = time.perf_counter() - start
    write(args.out, runs, warm, model_errors, faults, args.duration, elapsed, loops, parametric, arms)
    return 0


def write(out: Path, runs: dict[tuple[str, str], Result], warm: dict[str, float],
          model_errors: dict[str, dict[str, float]], faults: dict[str, tuple[float, float]], duration_s: float,
          elapsed_s: float, loops: dict[str, float], parametric: Result, arms: dict[str, dict[str, object]]) -> None:
    rows, payload = [], {}
    arms_md, arms_json = arm_text(arms, duration_s)
    paper_rt = TIMING_S / loops["paper"]
    for (trajectory, law), result in runs.items():
        m = result.metrics
        real_time = TIMING_S / loops[f"{trajectory}-{law}"]
        cost = loops[f"{trajectory}-{law}"] / loops[f"{trajectory}-tracking"]  # against eq. (23) on the same path
        cells: list[object] = [trajectory, law, m["rms_impedance_error_m"] * 1e3, f"{real_time:.1f}×", f"{cost:.2f}"]
        for key, _ in QUANTITIES:
            med, p90 = m[f"heldout_rel_err_{key}"], m[f"heldout_rel_err_{key}_p90"]
            cap, ceil = m[f"capacity_rel_err_{key}"], m[f"ceiling_rel_err_{key}"]
            cells += [f"{med:.2%} / {p90:.2%}", f"{cap:.2%}", f"{ceil:.2%}", f"{med / ceil:.2f}"]
        rows.append(cells)
        payload[f"{trajectory}/{law}"] = {"metrics": m, "curve": curve(result)}
    columns = ["reference", "law", "RMS \\|x_d − x\\| [mm]", "loop × real time", "loop time ÷ tracking's"]
    for _, label in QUANTITIES:
        columns += [f"{label} held-out median / p90", f"{label} capacity", f"{label} ceiling", f"{label} ÷ ceiling"]
    save_json("learning", {"runs": payload, "warm_start_rms_first_2s_m": warm, "paper_states_model_errors":
                           model_errors, "faults": faults,
                           "loop_seconds": loops, "loop_timing_s": TIMING_S,
                           "parametric_excite": parametric.metrics, "arms": arms_json}, out)
    plot(payload, out / "learning.png")
    exc = runs[("excite", "rls")].metrics
    text = header("What the adaptive laws learn") + (
        f"Each run {duration_s:g} s at 1 kHz with `excite`'s networks; held-out errors on 1000 states around the "
        f"last five sixths of each run (`rbfcontrol/sim/heldout.py`); capacity = those networks fitted to "
        f"Pinocchio's matrices; ceiling = least squares on the run's own input-output data "
        f"(`rbfcontrol/sim/identification.py`); loop × real time = simulated seconds ÷ the control periods' "
        f"wall time, and a law's loop time against eq. (23)'s on the same reference, from {TIMING_S:g} s runs "
        f"of each, best of {TIMING_ROUNDS} interleaved rounds; the paper's own run (wall contact, its 7-node "
        f"networks) ran at {paper_rt:.1f}× real time in the same rounds. Total {elapsed_s:.0f} s.\n\n"
        + table(columns, rows) + "\n"
        f"**`excite` (rls) against the issue's targets:** D_x {exc['heldout_rel_err_Dx']:.2%} (target 2 %, floor 5 %), "
        f"G_x {exc['heldout_rel_err_Gx']:.2%} (target 1 %, floor 3 %); ratios to the run's own least-squares "
        f"ceiling {exc['heldout_rel_err_Dx'] / exc['ceiling_rel_err_Dx']:.2f} and "
        f"{exc['heldout_rel_err_Gx'] / exc['ceiling_rel_err_Gx']:.2f} (target at most 2).\n\n"
        + parametric_text(parametric, runs[("excite", "rls")]) + arms_md +
        "**Warm start on the paper's task** (RMS |x_d − x| over the first 2 s):\n\n"
        + table(["run", "RMS [mm]", "÷ exact"], [(k, v * 1e3, v / warm["exact"]) for k, v in warm.items()]) + "\n"
        "Held-out median errors on the paper's own states (the same protocol, on each run's states):\n\n"
        + table(["model", "D_x", "G_x"], [(k, f"{v['Dx']:.2%}", f"{v['Gx']:.2%}") for k, v in model_errors.items()])
        + "\n"
        "**The new laws with paper-robust's options (projection, σ, boundary layer) under its faults** (10 s of "
        "the paper's task; ratios to the same law without the fault; the issue's bound is 2):\n\n"
        + table(["law, fault", "max weight norm ÷ fault-free", "RMS \\|x_d − x\\| ÷ fault-free"],
                [(k, *v) for k, v in faults.items()]) + "\n"
        "![held-out errors against time](learning.png)\n")
    (out / "learning.md").write_text(text)


def parametric_text(parametric: Result, networks: Result) -> str:
    """The parametric baseline's row beside the networks' on excite with the same rls law."""
    rows = []
    for label, result, size in (("rbf networks (rls)", networks, networks.model.networks.flat.size
                                 if networks.model is not None else 0),
                                ("parametric (rls, θ̂ from zero)", parametric, 10 * parametric.robot.n)):
        m = result.metrics
        rows.append((label, size, m["rms_impedance_error_m"] * 1e3,
                     *(f"{m[f'heldout_rel_err_{k}']:.4%} / {m[f'heldout_rel_err_{k}_p90']:.4%}" for k, _ in QUANTITIES),
                     f"{m['sim_seconds'] / m['loop_seconds']:.1f}×"))
    return ("**The parametric baseline on `excite`** (docs/parametric.md: Slotine and Li's θ̂, the 10 inertial "
            "parameters of each of the 3 links, with excite's rls law, every 10 periods, Γ_θ = 0, θ̂ from zero; "
            "the reference path, so its loop is NumPy and Pinocchio's Python API). The structure is exact: only "
            "the finite-difference ẍ of the period's sample (its mean acceleration against the mid-period "
            "state, an error of order dt²) keeps it from the true matrices:\n\n"
            + table(["model", "parameters", "RMS \\|x_d − x\\| [mm]",
                     *(f"{label} held-out median / p90" for _, label in QUANTITIES), "loop × real time"], rows)
            + "\n")


def plot(payload: dict[str, dict[str, object]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), sharey=True)
    for ax, quantity, label in ((axes[0], "Dx", "$D_x$"), (axes[1], "Gx", "$G_x$")):
        for key, run in payload.items():
            points = run["curve"]  # type: ignore[index]
            ax.semilogy([t for t, _ in points], [max(e[quantity], 1e-4) for _, e in points],  # type: ignore[union-attr]
                        marker="o", ms=3, lw=1.2, ls="-" if key.startswith("excite") else "--", label=key)
        ax.set_xlabel("t [s]")
        ax.set_title(f"held-out median error of {label}")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("‖M̂ − M‖ / ‖M‖ [-]")
    axes[1].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
