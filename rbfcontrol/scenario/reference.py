"""The scenario file's reference, ``docs/scenario-file.md``, generated from :mod:`.keys` (every table and
key with its unit), so that the two cannot drift apart: ``rbfcontrol scenarios --keys --markdown``
prints it, and a test compares it with the committed file."""

from __future__ import annotations

from .keys import SCHEMA, TOP_LEVEL

_INTRO = """\
# The scenario file

<!-- Generated from rbfcontrol/scenario/keys.py: regenerate with
     rbfcontrol scenarios --keys --markdown > docs/scenario-file.md -->

A scenario describes one run: the arm, the reference, the wall, the impedance model, the controller and
the run's settings, as TOML tables. The built-in scenarios (`rbfcontrol scenarios` lists them) are files
of this format in `rbfcontrol/scenario/scenarios/`; `rbfcontrol simulate --scenario FILE.toml` runs a
file of your own. Every key below is optional unless its table says otherwise (`[robot]`, `[trajectory]`,
`[impedance]`, `[controller]` and `[simulation]` must be present, possibly through `extends`); the
values are SI units, angles in radians unless the key ends in `_deg`.

A file usually starts from a built-in one and changes a few keys:

```toml
extends = "paper"           # a built-in name, or a file relative to this one

[environment]
stiffness = 2000.0          # [N/m] K_e
```

The base's tables are updated key by key; a `[robot]` table that names an arm (`preset`, `dh`, `urdf` or
`example_robot_data`) replaces the base's whole `[robot]` table. Files a scenario names (`dh`, `urdf`,
`extends`) are relative to the scenario file. In Python, `Scenario.load(name_or_path)` reads a file and
`Scenario.from_dict(tables, base_dir=...)` takes the tables themselves, `extends` included.

Checks before the run: unknown keys and bad values are one error naming the file and the key (and the
nearest valid key); a value in a plausible wrong unit loads with a warning naming the key, the value and
the likely unit (`rbfcontrol/units.py`); a reference the arm cannot follow (out of reach, beyond a joint
limit, near a singularity) is refused with the time at which it fails; a control period `simulation.dt`
that cannot be stable is refused with the largest one that can (`rbfcontrol/scenario/stability.py`: the
sampled impedance model against the wall, and `K dt / Λ_min < 2` along the planned path, Λ_min the
smallest eigenvalue of the workspace inertia D_x); a period with `K dt / Λ_min` between 1 and 2 runs with a
warning (the loop overshoots every period and may diverge).

A run writes its scenario resolved (`extends` merged, the command line's overrides applied, files
copied or made absolute) as `scenario.toml` in its folder (`docs/outputs.md`).
"""


def _split(text: str) -> tuple[str, str]:
    """``"[m] along the normal"`` -> (``"m"``, ``"along the normal"``); no bracket: (``"–"``, text)."""
    if text.startswith("["):
        unit, _, rest = text[1:].partition("]")
        return unit, rest.strip()
    return "–", text


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def scenario_file_markdown() -> str:
    """The text of ``docs/scenario-file.md``."""
    lines = [_INTRO, "## Top-level keys", "", "| key | meaning |", "| --- | --- |"]
    lines += [f"| `{key}` | {_cell(text)} |" for key, text in TOP_LEVEL.items()]
    for table, keys in SCHEMA.items():
        lines += ["", f"## `[{table}]`", "", "| key | unit | meaning |", "| --- | --- | --- |"]
        for key, text in keys.items():
            unit, meaning = _split(text)
            lines.append(f"| `{key}` | {_cell(unit)} | {_cell(meaning)} |")
    return "\n".join(lines) + "\n"
