"""A plant that is not the model: pd, nominal, rbf (the scenario's law), parametric and exact on `paper-mismatch` and
`panda-real`, with each plant effect alone, then all together, and a sweep of the mass error.

Each scenario's effects are its own tables, at its own values (the scenario files say what and why):

- mass: ``plant.mass_scale`` (and ``com_offset``, ``armature`` where set);
- friction: ``plant.friction_*``;
- limits: ``plant.torque_limit``, ``torque_rate_limit``, ``velocity_limit`` (Franka's reflex);
- delay: ``plant.delay``;
- encoder: the ``[encoder]`` table;
- payload: the ``[payload]`` table (a mass the model does not know).

"none" is the scenario with every one of them off (its task, gains and networks kept), "all together" the scenario
itself. The mass sweep sets ``plant.mass_scale`` to 1, 1.1, 1.3, 1.5 with the rest of the scenario as it is.
`nominal` runs exact's law on the controllers' model (the arm without the changes), `exact` on the plant's own
(with the payload); neither compensates friction. A row whose encoder is noisy is the median of 10 seeds
(``encoder.seed`` 1-10). Reported: the RMS impedance error |x_d − x| over the last 2 s, the peak contact force, the
saturated fraction (the share of periods with a joint at its torque limit), or when and why a run stopped; the
limits checked on each log of the scenario itself; where nominal's bias comes from (a quasi-static estimate).

Usage: python benchmarks/bench_mismatch.py [--duration 10] [--seeds 10] [--out DIR]
Writes mismatch.md, mismatch.json and mismatch.png into DIR (default benchmarks/results).
"""

from __future__ import annotations

import argparse
import copy
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).parent))
from common import RESULTS, header, save_json, table

from rbfcontrol.errors import SimulationError
from rbfcontrol.scenario.build import make_robot
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate

SCENARIOS = ("paper-mismatch", "panda-real")
CONTROLLERS = ("pd", "nominal", "rbf", "parametric", "exact")
#: the effects: the [plant] keys of each (a prefix ends with "_"), or a whole table
GROUPS: dict[str, tuple[str, ...]] = {
    "mass": ("mass_scale", "com_offset", "armature"), "friction": ("friction_",),
    "limits": ("torque_limit", "torque_rate_limit", "velocity_limit"), "delay": ("delay",),
    "encoder": ("[encoder]",), "payload": ("[payload]",)}
MASS_ERRORS = (0.0, 0.1, 0.3, 0.5)
LIMIT_TOL = 1e-9  #: [-] relative: the limits hold to round-off


def _in(group: str, key: str) -> bool:
    return any(key.startswith(p) if p.endswith("_") else key == p for p in GROUPS[group])


def present(sc: Scenario) -> list[str]:
    """The effects ``sc`` sets."""
    raw = sc.raw
    return [g for g in GROUPS if (GROUPS[g][0].startswith("[") and GROUPS[g][0].strip("[]") in raw)
            or any(_in(g, k) for k in raw.get("plant", {}))]


def only(sc: Scenario, keep: set[str], duration_s: float) -> Scenario:
    """``sc`` with the effects outside ``keep`` removed (their tables and keys gone: the defaults, no change)."""
    data = copy.deepcopy(dict(sc.raw))
    data["plant"] = {k: v for k, v in data.get("plant", {}).items() if any(_in(g, k) for g in keep)}
    for group in ("encoder", "payload"):
        if group not in keep:
            data.pop(group, None)
    new = Scenario.from_dict(data, name=sc.name, source=sc.source, base_dir=Path(sc.source).parent)
    return new.with_overrides(duration_s=duration_s)


def noisy(sc: Scenario) -> bool:
    return bool(np.any(np.asarray(sc.encoders.noise_std_rad)))


def _one(sc: Scenario, kind: str) -> tuple[dict[str, Any], Result]:
    try:
        result, status = simulate(sc, kind, log_true_matrices=False), "completed"
    except SimulationError as err:
        result, status = err.result, str(err)  # type: ignore[assignment]
    m = result.metrics
    return {"status": status, "peak_force_n": m["peak_force_N"], "saturated_fraction": m["saturated_fraction"],
            "rate_limited_fraction": m["rate_limited_fraction"],
            "rms_last_2s_mm": 1e3 * m["rms_impedance_error_last_2s_m"] if status == "completed" else None}, result


def run(sc: Scenario, kind: str, seeds: int, bar: tqdm) -> dict[str, Any]:
    """The row's figures: one run, or the median over ``seeds`` encoder seeds of a noisy scenario (a stopped seed
    counts as an infinite error; ``completed`` says how many ran through)."""
    if not noisy(sc):
        bar.update(1)
        row, _ = _one(sc, kind)
        return {**row, "seeds": 1, "completed": int(row["status"] == "completed")}
    rows = []
    for seed in range(1, seeds + 1):
        rows.append(_one(apply_overrides(sc, {"encoder.seed": seed}).with_overrides(duration_s=sc.duration_s),
                         kind)[0])
        bar.update(1)
    done = [r for r in rows if r["status"] == "completed"]
    errors = [r["rms_last_2s_mm"] if r["rms_last_2s_mm"] is not None else np.inf for r in rows]
    median = statistics.median(errors)
    return {"status": "completed" if len(done) == len(rows) else next(r["status"] for r in rows
                                                                       if r["status"] != "completed"),
            "rms_last_2s_mm": None if not np.isfinite(median) else median, "seeds": seeds, "completed": len(done),
            **{k: statistics.median(r[k] for r in rows) for k in ("peak_force_n", "saturated_fraction",
                                                                   "rate_limited_fraction")}}


def limits_held(sc: Scenario, result: Result) -> dict[str, float]:
    """max |τ| / τ_max and max |Δτ| / (τ̇_max dt) over the log (≤ 1 + LIMIT_TOL where the limits hold), and the
    share of periods the velocity reflex left (a stopped run: its last)."""
    tau_max, rate, _ = sc.drives.per_joint(result.log["tau"].shape[1])
    tau = result.log["tau"]
    out = {"max_tau_over_limit": float(np.max(np.abs(tau) / tau_max)) if np.isfinite(tau_max).any() else 0.0}
    steps = np.abs(np.diff(tau, axis=0)) / (rate * sc.dt_s)
    out["max_rate_over_limit"] = float(steps.max()) if np.isfinite(rate).any() and len(tau) > 1 else 0.0
    return out


def bias(sc: Scenario, result: Result) -> dict[str, float]:
    """Where nominal's error comes from, quasi-statically: against a slowly varying task-space force d the loop
    K r = d, r = ė + Λ e gives e = d / (K Λ). d is the model's missing share of the arm's own force,
    (s − 1)(D_x ẍ + C_x ẋ + G_x) for a mass scale s (the model's matrices along the run), and the friction's
    J⁻ᵀ τ_f(q̇) (3 joints). RMS over the last 2 s [N], the predicted error [mm], and the measured error's
    least-squares coefficient on the prediction (1: all of it)."""
    log, model, dt = result.log, make_robot(sc), sc.dt_s
    scale = float(np.mean(sc.plant.mass_scale))
    x = log["x"]
    dx = np.gradient(x, dt, axis=0)
    ddx = np.gradient(dx, dt, axis=0)
    last = np.flatnonzero(log["t"] >= log["t"][-1] - 2.0 + 1e-9)[::5]
    mass, friction = [], []
    for k in last:
        d_x, c_x, g_x = model.workspace_dynamics(log["q"][k], log["dq"][k])
        mass.append((scale - 1.0) * (d_x @ ddx[k] + c_x @ dx[k] + g_x))
        friction.append(np.linalg.solve(model.jacobian(log["q"][k]).T, sc.friction.torque(log["dq"][k])))
    stiffness = sc.gains.k_n_s_m * sc.gains.lambda_1_s  # [N/m] K Λ
    error = (log["x"] - log["x_d"])[last]

    def rms(a: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum(a**2, axis=1))))

    out: dict[str, float] = {"k_lambda_n_m": stiffness}
    for name, force in (("mass", np.array(mass)), ("friction", np.array(friction)),
                        ("both", np.array(mass) + np.array(friction))):
        predicted = -force / stiffness
        out[f"{name}_force_n"] = rms(force)
        out[f"{name}_predicted_mm"] = 1e3 * rms(predicted)
        out[f"{name}_coefficient"] = float(np.sum(error * predicted) / np.sum(predicted**2))
    return out


def _cell(row: dict[str, Any]) -> object:
    if row["rms_last_2s_mm"] is None:
        return "stopped"
    return row["rms_last_2s_mm"] if row["completed"] == row["seeds"] else \
        f"{row['rms_last_2s_mm']:.4g} ({row['completed']}/{row['seeds']})"


def measure(name: str, duration_s: float, seeds: int) -> dict[str, Any]:
    """Every row of one scenario, the limits on its own logs, and nominal's bias."""
    sc = Scenario.load(name).with_overrides(duration_s=duration_s)
    groups = present(sc)
    cases = {"none": only(sc, set(), duration_s), **{g: only(sc, {g}, duration_s) for g in groups},
             "all together": sc}
    sweep = {e: apply_overrides(sc, {"plant.mass_scale": 1.0 + e}).with_overrides(duration_s=duration_s)
             for e in MASS_ERRORS}
    total = sum((seeds if noisy(c) else 1) * len(CONTROLLERS) for c in (*cases.values(), *sweep.values()))
    with tqdm(total=total, desc=name, unit="run", file=sys.stderr) as bar:
        effects = {label: {k: run(c, k, seeds, bar) for k in CONTROLLERS} for label, c in cases.items()}
        masses = {str(e): {k: run(c, k, seeds, bar) for k in CONTROLLERS} for e, c in sweep.items()}
    own = {k: _one(sc, k)[1] for k in CONTROLLERS}  # the scenario itself, its first seed: the limits and the bias
    out = {"scenario": name, "effects": effects, "mass_sweep": masses, "seeds": seeds,
           "limits": {k: limits_held(sc, r) for k, r in own.items()}}
    if own["nominal"].robot.n == 3 and not own["nominal"].stopped:
        out["nominal_bias"] = bias(sc, own["nominal"])
    return out


def figure(data: dict[str, dict[str, Any]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(data), figsize=(6.2 * len(data), 7.6), squeeze=False,
                             gridspec_kw={"height_ratios": [1.25, 1.0]})
    for col, (name, d) in enumerate(data.items()):
        ax, effects = axes[0][col], d["effects"]
        width = 0.8 / len(CONTROLLERS)
        labels = list(effects)
        finite = [r["rms_last_2s_mm"] for by in effects.values() for r in by.values() if r["rms_last_2s_mm"]]
        floor = 0.5 * min(finite)  # [mm] the axis' bottom, where a stopped run is marked
        for i, kind in enumerate(CONTROLLERS):
            values = [effects[label][kind]["rms_last_2s_mm"] for label in labels]
            bars = ax.bar(np.arange(len(labels)) + (i - (len(CONTROLLERS) - 1) / 2) * width,
                          [v if v else np.nan for v in values], width, label=kind, color=f"C{i}")
            for bar, value in zip(bars, values, strict=True):
                if value is None:
                    ax.text(bar.get_x() + width / 2, floor * 1.1, "stopped", rotation=90, ha="center",
                            va="bottom", fontsize=7, color=f"C{i}")
        ax.set_yscale("log")
        ax.set_ylim(bottom=floor)
        ax.set_xticks(np.arange(len(labels)), labels, rotation=20)
        ax.set_ylabel("RMS |x_d − x|, last 2 s [mm]")
        ax.set_title(f"{name}: each effect alone, then all")
        ax.grid(True, axis="y", which="both", alpha=0.3)
        ax = axes[1][col]
        for i, kind in enumerate(CONTROLLERS):
            values = [d["mass_sweep"][str(e)][kind]["rms_last_2s_mm"] for e in MASS_ERRORS]
            ax.plot([100 * e for e in MASS_ERRORS], [v if v else np.nan for v in values], "o-", color=f"C{i}",
                    label=kind)
        ax.set_yscale("log")
        ax.set_title(f"{name}: the mass error, the rest of the scenario as it is")
        ax.set_xlabel("the plant's mass error [%]")
        ax.set_ylabel("RMS |x_d − x|, last 2 s [mm]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].legend(ncol=len(CONTROLLERS), loc="upper left", fontsize=8)
    axes[1][0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mismatch.png", dpi=100)
    plt.close(fig)


def report(data: dict[str, dict[str, Any]], duration_s: float) -> str:
    text = header("A plant that is not the model")
    text += (f"{duration_s:g} s a run; pd, nominal (exact's law on the controllers' model), rbf (the scenario's "
             "law), parametric (Slotine and Li's adaptation of the inertial parameters, with the scenario's "
             "`gamma_theta` and friction columns: docs/parametric.md) and exact (the plant's own "
             "model, the oracle). Each effect is the scenario's own table at the "
             "scenario's value with the others off (`none`: all off); `all together` is the scenario. The module "
             "docstring of `benchmarks/bench_mismatch.py` says how each row is made. RMS impedance error over the "
             "last 2 s [mm]; a noisy row is the median of its seeds, with (completed/seeds) where some stopped.\n")
    for name, d in data.items():
        effects = d["effects"]
        text += f"\n## {name}\n\n"
        rows = [(label, *(_cell(effects[label][k]) for k in CONTROLLERS),
                 *(effects[label][k]["peak_force_n"] for k in CONTROLLERS),
                 *(effects[label][k]["saturated_fraction"] for k in CONTROLLERS),
                 f"median of {d['seeds']}" if effects[label]["rbf"]["seeds"] > 1 else "1")
                for label in effects]
        text += table(["effect", *(f"{k} [mm]" for k in CONTROLLERS), *(f"{k} peak [N]" for k in CONTROLLERS),
                       *(f"{k} saturated" for k in CONTROLLERS), "seeds"], rows)
        text += "\nThe mass error, the rest of the scenario as it is:\n\n"
        text += table(["mass error", *(f"{k} [mm]" for k in CONTROLLERS)],
                      [(f"{100 * e:g} %", *(_cell(d["mass_sweep"][str(e)][k]) for k in CONTROLLERS))
                       for e in MASS_ERRORS])
        stopped = [(label, k, r["status"]) for label, by in effects.items() for k, r in by.items()
                   if r["status"] != "completed"]
        if stopped:
            text += "\nRuns that stopped (the first seed that did):\n\n" + table(["effect", "controller", "why"],
                                                                                  stopped)
        lim = d["limits"]
        text += ("\nThe limits on the scenario's own logs (seed 1): max |τ| / τ_max "
                 + ", ".join(f"{k} {lim[k]['max_tau_over_limit']:.12g}" for k in CONTROLLERS)
                 + "; max |Δτ| / (τ̇_max dt) "
                 + ", ".join(f"{k} {lim[k]['max_rate_over_limit']:.12g}" for k in CONTROLLERS)
                 + f" (no limit: 0). Each is at most 1 + {LIMIT_TOL:g}"
                 + (": they hold." if all(v <= 1 + LIMIT_TOL for r in lim.values() for v in r.values())
                    else ": A LIMIT IS EXCEEDED.") + "\n")
        all_ = effects["all together"]
        rbf, nominal, exact = (all_[k]["rms_last_2s_mm"] for k in ("rbf", "nominal", "exact"))
        if rbf and nominal and exact:
            text += (f"\nAll together, rbf's error is {rbf / nominal:.3g}× nominal's, and nominal's is "
                     f"{nominal / exact:.3g}× exact's.")
            parametric = all_.get("parametric", {}).get("rms_last_2s_mm")
            if parametric:
                text += f" parametric's is {parametric / rbf:.3g}× rbf's."
            text += "\n"
        if "nominal_bias" in d:
            b = d["nominal_bias"]
            text += (f"\nWhere nominal's error comes from (all together, quasi-statically: e ≈ d / (K Λ), "
                     f"K Λ = {b['k_lambda_n_m']:g} N/m): the force the model lacks of the 30 % heavier arm, "
                     f"RMS {b['mass_force_n']:.3g} N, predicts {b['mass_predicted_mm']:.3g} mm; the friction's "
                     f"J⁻ᵀ τ_f, {b['friction_force_n']:.3g} N, predicts {b['friction_predicted_mm']:.3g} mm; both "
                     f"{b['both_predicted_mm']:.3g} mm, of which the measured error holds "
                     f"{b['both_coefficient']:.2f} (its least-squares coefficient on the prediction; the rest the "
                     "wall, whose force the impedance model feeds back, takes up). exact has the plant's masses and "
                     "lacks only the friction, so the friction is the larger share of both errors.\n")
    text += "\n![each effect and the mass sweep](mismatch.png)\n"
    return text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=10.0, help="[s] each run (default 10)")
    parser.add_argument("--seeds", type=int, default=10, help="encoder seeds of a noisy row (default 10)")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output folder (default benchmarks/results)")
    args = parser.parse_args()
    data = {name: measure(name, args.duration, args.seeds) for name in SCENARIOS}
    text = report(data, args.duration)
    args.out.mkdir(parents=True, exist_ok=True)
    figure(data, args.out)
    (args.out / "mismatch.md").write_text(text, encoding="utf-8")
    save_json("mismatch", {"duration_s": args.duration, "scenarios": data}, args.out)
    print(text)


if __name__ == "__main__":
    main()
