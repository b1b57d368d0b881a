"""How the controllers compare on the paper's task (Sect. 4: spiral, wall at x = 1 m, 10 s at 1 kHz).

Variants: `pd` (eq. 21 without model terms), `rbf` with the paper's gains (scenario `paper`), `rbf` tuned
(scenario `paper-tuned`), `rbf` tuned and warm-started from the offline least-squares fit
(`[controller.rbf] initial = "fit"`), and `exact` (eq. 21 with Pinocchio's true matrices). The `paper`
and `paper-tuned` scenarios share Λ, K and k_s, so `pd` and `exact` are the same for both.

Metrics: RMS and max of |x_d - x| (over the run and its last 2 s), RMS of |F_e - F_ideal| with
F_ideal = K_e max(n · x_d - p, 0) n (the force of a tip exactly on the impedance trajectory), peak |F_e|,
chattering (total variation of F_x per second), and the learned matrices' relative errors against
Pinocchio's at the end and averaged over the last 2 s.

Usage: python benchmarks/bench_controllers.py [--duration S] [--out DIR]
Writes controllers.md, controllers.json and controllers.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate


def variants(duration_s: float | None) -> list[tuple[str, Scenario, str]]:
    paper = Scenario.load("paper").with_overrides(duration_s=duration_s)
    tuned = Scenario.load("paper-tuned").with_overrides(duration_s=duration_s)
    warm = dataclasses.replace(tuned, rbf=dataclasses.replace(tuned.rbf, initial="fit"))
    return [("pd", paper, "pd"), ("rbf, paper's gains (paper)", paper, "rbf"),
            ("rbf, tuned (paper-tuned)", tuned, "rbf"), ("rbf, tuned, warm start (LS fit)", warm, "rbf"),
            ("exact model", paper, "exact")]


def rel_mean_last(result: Result, name: str) -> float | None:
    """Mean over the last 2 s of the log's ‖learned − true‖/‖true‖ of ``name``, or None (nothing learned)."""
    rel = result.log[f"rel_err_{name}"]
    last = result.log["t"] >= result.log["t"][-1] - 2.0
    return float(np.mean(rel[last])) if np.all(np.isfinite(rel[last])) else None


def rel_final(result: Result, name: str) -> float | None:
    """The last step's ‖learned − true‖/‖true‖ of ``name``, or None (nothing learned)."""
    value = float(result.log[f"rel_err_{name}"][-1])
    return value if np.isfinite(value) else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=None, help="run length [s] (default: the scenario's)")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    runs: list[tuple[str, Result]] = []
    for label, scenario, kind in variants(args.duration):
        result = simulate(scenario, kind)
        runs.append((label, result))
        m = result.metrics
        print(f"{label:<34s} RMS {m['rms_impedance_error_m'] * 1e3:.4f} mm, peak {m['peak_force_N']:.2f} N",
              flush=True)
    rows, payload = [], {}
    for label, r in runs:
        m = r.metrics
        entry = {
            "rms_impedance_error_mm": m["rms_impedance_error_m"] * 1e3,
            "max_impedance_error_mm": m["max_impedance_error_m"] * 1e3,
            "rms_impedance_error_last_2s_mm": m["rms_impedance_error_last_2s_m"] * 1e3,
            "rms_force_error_N": m["rms_force_error_N"],
            "peak_force_N": m["peak_force_N"],
            "chattering_N_per_s": m["chattering_N_per_s"],
            **{f"final_rel_err_{k}": rel_final(r, k) for k in ("Dx", "Cx", "Gx")},
            **{f"mean_rel_err_{k}_last_2s": rel_mean_last(r, k) for k in ("Dx", "Cx", "Gx")},
        }
        payload[label] = entry
        rows.append((label, entry["rms_impedance_error_mm"], entry["max_impedance_error_mm"],
                     entry["rms_impedance_error_last_2s_mm"], entry["rms_force_error_N"], entry["peak_force_N"],
                     entry["chattering_N_per_s"],
                     *(_pct(entry[f"final_rel_err_{k}"], entry[f"mean_rel_err_{k}_last_2s"])
                       for k in ("Dx", "Cx", "Gx"))))
    # the exact model's floor: its error against the control period (4 s each)
    floor = {}
    for dt_s in (0.001, 0.0005):
        sc = dataclasses.replace(Scenario.load("paper").with_overrides(duration_s=4.0), dt_s=dt_s)
        floor[dt_s] = simulate(sc, "exact").metrics["rms_impedance_error_m"] * 1e3
    payload["exact_rms_mm_by_dt_s"] = {str(k): v for k, v in floor.items()}
    # where the chattering comes from: the tuned rbf and exact with the switching term off, or smoothed
    tuned = Scenario.load("paper-tuned").with_overrides(duration_s=args.duration)
    switching = {}
    for label, gains in (("k_s = 1 N (the scenario)", tuned.gains),
                         ("k_s = 0", dataclasses.replace(tuned.gains, k_s_n=0.0)),
                         ("boundary layer 0.01 m/s", dataclasses.replace(tuned.gains, boundary_layer_m_s=0.01))):
        for kind in ("rbf", "exact"):
            m = simulate(dataclasses.replace(tuned, gains=gains), kind).metrics
            switching[(label, kind)] = (m["chattering_N_per_s"], m["rms_impedance_error_m"] * 1e3)
    payload["chattering_by_switching_term"] = {f"{k[1]}, {k[0]}": v for k, v in switching.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    save_json("controllers", payload, args.out)
    plot(runs, args.out / "controllers.png")
    text = header("Controllers on the paper's task")
    text += ("10 s at 1 kHz, RK4 plant (Pinocchio ABA), wall K_e = 800 N/m at x = 1 m, impedance M = 1 kg, "
             "B = 40 N s/m, K = 900 N/m, Λ = 10 1/s, K = 200 N s/m, k_s = 1 N for all. The quasi-static peak force "
             "is 127.06 N. Learned-matrix errors: ‖M̂ − M‖/‖M‖ at the end (mean over the last 2 s).\n\n")
    text += table(("controller", "RMS |x_d−x| [mm]", "max [mm]", "RMS last 2 s [mm]", "RMS force error [N]",
                   "peak F_e [N]", "chattering [N/s]", "D̂_x", "Ĉ_x", "Ĝ_x"), rows)
    rms = {label: e["rms_impedance_error_mm"] for label, e in payload.items() if isinstance(e, dict)
           and "rms_impedance_error_mm" in e}
    warm, tuned_rms, exact_rms = (rms["rbf, tuned, warm start (LS fit)"], rms["rbf, tuned (paper-tuned)"],
                                  rms["exact model"])
    text += ("\nReading: with the paper's gains the networks hardly learn in 10 s (b = 10 makes each an adaptive "
             "constant, Γ = 0.4 is slow): `rbf` is a PD with a slowly adapting bias. Tuned, `rbf` tracks to "
             f"{tuned_rms:.3f} mm against the exact model's {exact_rms:.3f} mm; warm-started from the offline fit, "
             f"{warm:.3f} mm. The exact model's error is set by the sampling, not by the model: over 4 s it is "
             f"{floor[0.001]:.3f} mm at dt = 1 ms and {floor[0.0005]:.3f} mm at 0.5 ms, and the adaptive terms "
             "can absorb part of that lag, which the exact model cannot.\n\n")
    text += "## Where the chattering comes from: the switching term k_s sgn(r)\n\n"
    text += table(("paper-tuned, switching term", "rbf chattering [N/s]", "rbf RMS [mm]", "exact chattering [N/s]",
                   "exact RMS [mm]"),
                  [(label, *switching[(label, "rbf")], *switching[(label, "exact")])
                   for label in dict.fromkeys(k[0] for k in switching)])
    base, off = switching[("k_s = 1 N (the scenario)", "rbf")][0], switching[("k_s = 0", "rbf")][0]
    text += (f"\nWith k_s = 0 the tuned rbf's chattering goes from {base:.0f} to {off:.0f} N/s "
             f"({off / base:.0%} of it): " + ("most of it is the switching term's. " if off < 0.5 * base else
                                              "the switching term is not where most of it comes from. ")
             + "A boundary layer (sat(r/φ) instead of sgn(r)) keeps the term and smooths it.\n")
    text += f"\n![controllers](controllers.png)\n\nRun time: {time.perf_counter() - start:.0f} s.\n"
    (args.out / "controllers.md").write_text(text)
    print(f"wrote {args.out / 'controllers.md'}")
    return 0


def _pct(final: float | None, mean: float | None) -> str:
    if final is None:
        return "—"
    return f"{final:.1%} ({mean:.1%})"


def plot(runs: list[tuple[str, Result]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(10, 7), sharex=True)
    for label, r in runs:
        t = r.log["t"]
        err = np.linalg.norm(r.log["x_d"] - r.log["x"], axis=1) * 1e3
        axes[0].semilogy(t, np.maximum(err, 1e-6), lw=1, label=label)
        axes[1].plot(t, np.linalg.norm(r.log["F_e"], axis=1), lw=1, label=label)
    axes[0].set_ylabel("|x_d − x| [mm]")
    axes[0].grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    axes[1].axhline(127.06, color="k", lw=0.8, alpha=0.5)
    axes[1].set_ylabel("|F_e| [N]")
    axes[1].set_xlabel("t [s]")
    axes[1].grid(alpha=0.3)
    fig.suptitle("Controllers on the paper's task: impedance tracking error and contact force")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
