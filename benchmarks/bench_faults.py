"""Faults and robust adaptation: sensor noise, a payload, sensor dropout, stiffer walls, weight drift.

For each built-in fault scenario (rbfcontrol/scenario/scenarios/fault-*.toml, all on the `paper-robust` settings),
the robust adaptive controller is run as the scenario says, then the same fault under the paper's law
with `paper-tuned`'s large gains and no robust option, then `pd` and `exact` as references. Reported:
whether the run completed (or when and why it stopped), RMS |x_d - x| over the run and its last 2 s, peak
contact force, the largest weight norm and Ĝ_x's mean relative error over the last 2 s. Then the 60 s
flat-circle drift runs: the weight norm over time under the paper's law and with σ-modification.

Usage: python benchmarks/bench_faults.py [--out DIR]
Writes faults.md, faults.json and faults.png into DIR (default benchmarks/results).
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

from rbfcontrol.errors import ScenarioError, SimulationError
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

FAULTS = ("fault-noise", "fault-payload", "fault-dropout", "fault-stiff-wall-1e4", "fault-stiff-wall-1e5")
DRIFT = ("drift-circle-60s", "drift-circle-60s-sigma")
DRIFT_TIMES_S = (1, 10, 20, 30, 40, 50, 59.9)


def paper_law(scenario: Scenario) -> Scenario:
    """The same fault under paper-tuned's adaptation (large Γ, M, N; no σ, projection, dead zone or
    boundary layer): the adaptive law as printed."""
    tuned = Scenario.load("paper-tuned")
    return dataclasses.replace(scenario, adaptation=tuned.adaptation, gains=tuned.gains, rbf=tuned.rbf)


def run(scenario: Scenario, kind: str) -> tuple[Result | None, str]:
    try:
        return simulate(scenario, kind), "completed"
    except SimulationError as err:
        return err.result, str(err)  # type: ignore[return-value]
    except ScenarioError as err:  # refused before it ran (e.g. a control period that cannot be stable)
        return None, "refused before the run: " + str(err).split(": ", 2)[-1]


def row(label: str, fault: str, result: Result | None, status: str) -> tuple[object, ...]:
    if result is None:
        return (fault, label, status, None, None, None, None, None)
    m = result.metrics
    w = result.log["weight_norm"]
    wmax = float(np.nanmax(w)) if np.any(np.isfinite(w)) else None
    return (fault, label, status, _mm(m["rms_impedance_error_m"]), _mm(m["rms_impedance_error_last_2s_m"]),
            m["peak_force_N"], wmax, m["mean_rel_err_Gx_last_2s"])


def _mm(value: float | None) -> float | None:
    return None if value is None else value * 1e3


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args()
    start = time.perf_counter()
    rows, payload = [], {}
    for fault in FAULTS:
        sc = Scenario.load(fault)
        variants = [("rbf, paper-robust (the scenario)", sc, "rbf"),
                    ("rbf, paper's law with paper-tuned gains", paper_law(sc), "rbf"),
                    ("pd", sc, "pd"), ("exact", sc, "exact")]
        if sc.dt_s < 0.001:  # the scenario raised the control rate: show why
            variants.insert(1, ("rbf, paper-robust at 1 kHz", dataclasses.replace(sc, dt_s=0.001), "rbf"))
        for label, scenario, kind in variants:
            result, status = run(scenario, kind)
            rows.append(row(label, fault, result, status))
            payload[f"{fault} · {label}"] = dict(zip(
                ("fault", "controller", "status", "rms_mm", "rms_last_2s_mm", "peak_N", "max_weight_norm",
                 "mean_rel_err_Gx_last_2s"), rows[-1], strict=True))
            print(f"{fault:<22s} {label:<42s} {status[:70]}", flush=True)
    drift_rows, drift_logs = [], {}
    for name in DRIFT:
        result, status = run(Scenario.load(name), "rbf")
        w, t = result.log["weight_norm"], result.log["t"]
        values = [float(w[min(len(w) - 1, round(s / result.scenario.dt_s))]) for s in DRIFT_TIMES_S]
        net = result.model.networks  # type: ignore[union-attr]
        parts = [float(np.linalg.norm(layer.weights)) for layer in (net.d, net.c, net.g)]  # ‖W_D‖, ‖W_C‖, ‖W_G‖
        share_g = parts[2] ** 2 / sum(p**2 for p in parts)  # Ĝ_x's share of ‖W‖², at the end
        drift_rows.append((name, status, *values, _mm(result.metrics["rms_impedance_error_last_2s_m"]), *parts,
                           f"{share_g:.0%}"))
        drift_logs[name] = (t, w)
        payload[name] = {"status": status, "weight_norm_at_s": dict(zip(map(str, DRIFT_TIMES_S), values,
                                                                         strict=True)),
                         "end_norms": dict(zip(("W_D", "W_C", "W_G"), parts, strict=True)), "share_W_G": share_g}
        print(f"{name}: weight norm {values[1]:.2f} (10 s) -> {values[-1]:.2f} (60 s)", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    save_json("faults", payload, args.out)
    plot(drift_logs, args.out / "faults.png")
    text = header("Faults and robust adaptation")
    text += ("Each fault on `paper-robust` (Γ = M = 1, N = 4000, weight projection at 20, σ = 0.05 1/s, boundary "
             "layer 0.01 m/s), then the same fault under the paper's law with `paper-tuned`'s gains (Γ = M = 100, "
             "N = 4000, none of the options). A run that stops keeps its log; its columns cover the time it ran.\n\n")
    text += table(("fault", "controller", "status", "RMS |x_d−x| [mm]", "last 2 s [mm]", "peak F_e [N]",
                   "max weight norm", "Ĝ_x error, last 2 s"), rows)
    stopped = [r for r in rows if r[1] == "rbf, paper's law with paper-tuned gains" and r[2] != "completed"]
    at_1khz = [r for r in rows if r[1] == "rbf, paper-robust at 1 kHz"]
    text += (f"\nThe paper's law with large gains stops in {len(stopped)} of {len(FAULTS)} faults "
             f"({', '.join(r[0] for r in stopped)}): the D̂_x law is driven by ẍ_r, and ẍ_d = ẍ_c − (F_e − …)/M_m "
             "carries every jump and every newton of noise of the measured force into it. Small Γ and M (with "
             "projection, σ and the boundary layer as guards) let every fault run complete.")
    if at_1khz:
        text += (" At 1e5 N/m the robust controller needs the 5 kHz control rate the scenario sets; at 1 kHz: "
                 f"{at_1khz[0][2]} (pd, with nothing to adapt, completes but bounces with peaks of "
                 f"{next(r[5] for r in rows if r[0] == 'fault-stiff-wall-1e5' and r[1] == 'pd'):.0f} N).")
    text += "\n\n"
    text += "## Weight drift over 60 s on a flat circle (2 N sensor noise)\n\n"
    text += table(("scenario", "status", *(f"‖W‖ at {s:g} s" for s in DRIFT_TIMES_S), "RMS last 2 s [mm]",
                   "‖W_D‖ at the end", "‖W_C‖", "‖W_G‖", "Ĝ_x's share of ‖W‖²"), drift_rows)
    first, second = drift_rows
    k_last = 2 + len(DRIFT_TIMES_S) - 1  # the column of ‖W‖ at the last time
    text += (f"\n`{first[0]}` runs the adaptive law without leakage or projection (paper-robust's gains and "
             f"boundary layer otherwise); `{second[0]}` adds σ = 0.05 1/s. From 10 s to 60 s the weight norm goes "
             f"{first[3]:.2f} → {first[k_last]:.2f} ({(first[k_last] / first[3] - 1):+.1%}) without σ and "
             f"{second[3]:.2f} → {second[k_last]:.2f} ({(second[k_last] / second[3] - 1):+.1%}) with it. The "
             "drift on this task is slow: the path repeats and the noise is zero-mean. At the end Ĝ_x's weights "
             f"hold {first[-1]} of ‖W‖² without σ and {second[-1]} with it (last column).\n")
    text += f"\n![weight norm](faults.png)\n\nRun time: {time.perf_counter() - start:.0f} s.\n"
    (args.out / "faults.md").write_text(text)
    print(f"wrote {args.out / 'faults.md'}")
    return 0


def plot(logs: dict[str, tuple[np.ndarray, np.ndarray]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for name, (t, w) in logs.items():
        ax.plot(t, w, lw=1, label=name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("‖W‖ (all weights) [-]")
    ax.set_title("Adaptive weights over 60 s on a flat circle, 2 N force-sensor noise")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
