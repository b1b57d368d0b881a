"""bench_learning.py's rows for real arms: the parametric baseline and the rbf layouts on `excite` (3R),
`ur5-excite` (6 joints) and `panda-excite` (7 joints), each run 60 s with the rls law (docs/learning.md).

For each scenario: the excitation's figures along the parametric run's logged states (rbfcontrol/sim/excitation.py:
cond of the column-normalised stacked base regressor, the smallest joint-limit margin); the parametric controller
(θ̂ from zero, Γ_θ = 0, rls, and the other laws; compiled); the rbf networks in four layouts, two centre rules (`kmeans`:
k-means of the planned joint path's samples; `path`: farthest-point samples of it) at two sizes (16 and 64
Gaussians on q), widths 4 × the centre spacing, Ĉ_x linear in q̇ with constant C_i (`c_nodes = 1`), each with its
weights, capacity and ceiling (rbfcontrol/sim/identification.py); and each run's loop speed (simulated seconds ÷
the control periods' wall time, of that one run).
"""

from __future__ import annotations

import copy
from pathlib import Path

from common import table

from rbfcontrol.control.learned_model import LearnedModel
from rbfcontrol.control.parameter_file import LearnedParameters
from rbfcontrol.model.regressor import base_parameters
from rbfcontrol.scenario.overrides import apply_overrides
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.sim.excitation import Excitation, excitation

SCENARIOS = ("excite", "ur5-excite", "panda-excite")
#: the layouts compared: (centre rule, nodes). Widths 4 × the spacing on every one: on panda-excite at 0.6 × its
#: amplitudes (60 s, 16 kmeans nodes) 1 ×, 2 ×, 4 ×, 8 × gave D_x 49 %, 13 %, 6.1 %, 9.1 % (with narrow Gaussians
#: in 7 dimensions the run's data could not identify D_x: the least-squares ceiling was as high)
LAYOUTS = (("kmeans", 16), ("kmeans", 64), ("path", 16), ("path", 64))
WIDTH_FACTOR = 4.0
PARAMETRIC = {"controller.kind": "parametric", "controller.theta_initial": "zero", "controller.gamma_theta": 0.0}
#: the parametric controller's other rows: (label: overrides on PARAMETRIC). composite learns from the prediction
#: error's normalised gradient alone (Γ_θ = 0, γ_p = 10 1/s); tracking is Slotine and Li's own law from the
#: controllers' model (from zero the arm starts with no gravity model, and falls), at Γ_θ = 1: on the excitations
#: of 2026-12-25, 10 diverged on panda-excite (|q̇| > 100 rad/s at t = 11.5 s); 3 and 1 complete on all three
#: scenarios, 1 with the lower held-out errors on each (panda-excite D_x 9.3 %, G_x 17 % against 14 %, 23 %)
RLS_KEYS = ("rls_gain", "forgetting", "rls_every", "initial_covariance", "max_covariance")  # the scenarios' own
PARAMETRIC_LAWS = {
    "parametric, rls on base parameters": {"controller.theta_base": True},
    "parametric, composite": {"controller.law": "composite", "controller.composite": 10.0},
    "parametric, tracking from the model": {"controller.law": "tracking", "controller.theta_initial": "model",
                                            "controller.gamma_theta": 1.0},
}
QUANTITIES = (("Dx", "D_x"), ("Gx", "G_x"))


def layout(rule: str, nodes: int) -> dict[str, object]:
    """The overrides of an rbf layout (module docstring), on top of a scenario's rls law."""
    return {"controller.kind": "rbf", "controller.rbf.centres": rule, "controller.rbf.nodes": nodes,
            "controller.rbf.width_rule": "spacing", "controller.rbf.width_factor": WIDTH_FACTOR,
            "controller.rbf.c_form": "linear_dq", "controller.rbf.c_nodes": 1}


def arm_runs(duration_s: float, excite_parametric: Result | None = None, progress: bool = True
             ) -> dict[str, dict[str, object]]:
    """Every scenario's excitation and runs: {scenario: {"excitation": Excitation, "runs": {label: Result}}}.
    ``excite_parametric``: bench_learning's own parametric run on excite, not run again."""
    out: dict[str, dict[str, object]] = {}
    for name in SCENARIOS:
        base = apply_overrides(Scenario.load(name), {"simulation.duration": duration_s})
        runs: dict[str, Result] = {}
        if name == "excite" and excite_parametric is not None:
            runs["parametric"] = excite_parametric
        else:
            runs["parametric"] = simulate(apply_overrides(base, PARAMETRIC))
        for label, law in PARAMETRIC_LAWS.items():  # the other laws, and rls on the base parameters
            runs[label] = simulate(apply_overrides(_law_of(base, law), {**PARAMETRIC, **law}))
        for rule, nodes in LAYOUTS:
            runs[f"rbf {rule} {nodes}"] = simulate(apply_overrides(base, layout(rule, nodes)), references=True)
            if progress:
                m = runs[f"rbf {rule} {nodes}"].metrics
                print(f"{name:13s} {rule:7s} {nodes:3d} D {m['heldout_rel_err_Dx']:.2%} G "
                      f"{m['heldout_rel_err_Gx']:.2%} (ceiling {m['ceiling_rel_err_Dx']:.2%}, "
                      f"{m['ceiling_rel_err_Gx']:.2%})", flush=True)
        parametric = runs["parametric"]
        out[name] = {"excitation": excitation(parametric.robot, parametric.log, base.dt_s), "runs": runs}
    return out


def _law_of(scenario: Scenario, law: dict[str, object]) -> Scenario:
    """``scenario`` without its rls keys where ``law`` names another law (a key of one law is refused with another)."""
    if law.get("controller.law", "rls") == "rls":
        return scenario
    data = copy.deepcopy(dict(scenario.raw))
    for key in RLS_KEYS:
        data.get("controller", {}).pop(key, None)
    return Scenario.from_dict(data, name=scenario.name, source=scenario.source,
                              base_dir=Path(scenario.source).parent)


def weights(result: Result) -> int:
    """The adapted numbers: the networks' weights, or θ̂'s parameters (10 per body, or the base ones, and the
    friction coefficients)."""
    model = result.model
    if isinstance(model, LearnedParameters):
        friction = model.friction.size if model.friction is not None else 0
        bodies = base_parameters(result.robot).rank if model.parameters == "base" else model.theta.size
        return bodies + friction
    if isinstance(model, LearnedModel):
        return int(model.networks.flat.size)
    return 10 * result.robot.n


def arm_rows(arms: dict[str, dict[str, object]]) -> tuple[list[str], list[list[object]], dict[str, object]]:
    """The table's columns and rows, and the JSON payload."""
    columns = ["scenario", "model", "nodes", "weights", "loop × real time"]
    for _, label in QUANTITIES:
        columns += [f"{label} median / p90", f"{label} capacity", f"{label} ceiling", f"{label} ÷ ceiling"]
    rows: list[list[object]] = []
    payload: dict[str, object] = {}
    for name, entry in arms.items():
        figures: Excitation = entry["excitation"]  # type: ignore[assignment]
        runs: dict[str, Result] = entry["runs"]  # type: ignore[assignment]
        payload[name] = {"condition": figures.condition, "base_rank": figures.rank, "rows": figures.rows,
                         "margin_deg": figures.margin_deg, "runs": {k: r.metrics for k, r in runs.items()}}
        for label, result in runs.items():
            m = result.metrics
            nodes = result.model.networks.d.layer.size if isinstance(result.model, LearnedModel) else "–"
            cells: list[object] = [name, label, nodes, weights(result), f"{m['sim_seconds'] / m['loop_seconds']:.1f}×"]
            for key, _ in QUANTITIES:
                med, p90 = m[f"heldout_rel_err_{key}"], m[f"heldout_rel_err_{key}_p90"]
                cap, ceil = m.get(f"capacity_rel_err_{key}"), m.get(f"ceiling_rel_err_{key}")
                cells += [f"{med:.3%} / {p90:.3%}" if med is not None else "–",
                          f"{cap:.2%}" if cap is not None else "–", f"{ceil:.2%}" if ceil is not None else "–",
                          f"{med / ceil:.2f}" if med is not None and ceil else "–"]
            rows.append(cells)
    return columns, rows, payload


def arm_text(arms: dict[str, dict[str, object]], duration_s: float) -> tuple[str, dict[str, object]]:
    """learning.md's section on the real arms, and its JSON payload."""
    columns, rows, payload = arm_rows(arms)
    figures = [(name, f"{entry['excitation'].condition:.0f}", entry["excitation"].rank,  # type: ignore[attr-defined]
                f"{entry['excitation'].margin_deg:.1f}") for name, entry in arms.items()]  # type: ignore[attr-defined]
    text = (
        f"**Learning on 6 and 7 joints** (`ur5-excite`, `panda-excite`, and `excite` for comparison; "
        f"docs/learning.md; {duration_s:g} s each, the rls law). The excitations, along the parametric run's logged "
        "states: cond = the condition number of Pinocchio's regressor Y(q, q̇, q̈) stacked every 10 periods (q̈ the "
        "central difference of the logged q̇), on the base columns a pivoted QR of that stack finds, each scaled to "
        "unit norm (target ≤ 100); margin = the smallest distance of any joint to its limit:\n\n"
        + table(["scenario", "cond", "base parameters", "joint-limit margin [deg]"], figures) + "\n"
        "The models: parametric = Slotine and Li's θ̂ (10 parameters per body, or the base parameters) from zero, "
        "Γ_θ = 0, with the rls law, or the composite law alone (γ_p = 10 1/s), or Slotine and Li's tracking law from "
        "the controllers' model (Γ_θ = 1), compiled; rbf = Gaussians on q, `kmeans` or farthest-point (`path`) "
        f"centres, widths {WIDTH_FACTOR:g} × their spacing, Ĉ_x linear in q̇, compiled; loop × real time from each "
        "60 s run alone:\n\n"
        + table(columns, rows) + "\n")
    return text, payload
