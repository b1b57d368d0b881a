"""The example scripts run: each in a subprocess with small arguments, exit status 0, key output.

Every ``examples/0*.py`` must have an entry in ``RUNS`` (a new example without one fails
``test_every_example_is_run``), a module docstring that says how to run it, and a ``main()``.
Outputs go to pytest's temporary folder; nothing touches the network.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: Per-example bound [s]: a run that hangs fails instead of blocking the suite (each takes 1-4 s).
TIMEOUT_S = 120
#: Peak force of example 04 against the quasi-static K_m K_e/(K_m + K_e) δ: the README's "within 1 %".
PEAK_FORCE_RTOL = 0.01

# name: (arguments, with {tmp} for the output folder; fragments the standard output must contain)
RUNS: dict[str, tuple[list[str], list[str]]] = {
    "01_workspace_matrices.py": (["--q-deg", "30", "45", "-60", "--seed", "1"],
                                 ["D_x [kg] =", "C_x [kg/s] =", "G_x [N] =", "(ok)"]),
    "02_custom_arm.py": (["--out", "{tmp}"], ["FK at q = 0", "D(q = 0) [kg m²]", "positive definite"]),
    "03_compare_controllers.py": (["--duration", "0.5", "--out", "{tmp}/compare.png"],
                                  ["RMS |x_d-x| [mm]", "pd ", "rbf ", "exact ", "compare.png"]),
    "04_custom_scenario.py": (["--duration", "2", "--out", "{tmp}"],
                              ["extends paper-tuned", "quasi-static peak F_e", "viewer.html"]),
    "05_offline_fit.py": (["--nodes", "5", "20", "--train", "300", "--test", "100"],
                          ["held-out relative error", "D_x", "G_x"]),
    "06_loop_by_hand.py": (["--controller", "exact", "--duration", "2"],
                           ["2000 control periods", "RMS |x_d - x|", "quasi-static peak"]),
    "07_joint_torque_controller.py": (["--duration", "0.3"], ["300 periods of 1 ms on the wall clock (rbf)",
                                                              "deadlines missed", "RMS |x_d - x|"]),
}
# files each run must leave in {tmp}
OUTPUTS: dict[str, list[str]] = {
    "02_custom_arm.py": ["offset_3r.toml", "offset_3r.urdf"],
    "03_compare_controllers.py": ["compare.png"],
    "04_custom_scenario.py": ["stiff_wall.toml", "metrics.json", "viewer.html"],
}


def run_example(name: str, tmp_path: Path) -> str:
    args = [a.replace("{tmp}", str(tmp_path)) for a in RUNS[name][0]]
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                          timeout=TIMEOUT_S, cwd=tmp_path, check=False)
    assert proc.returncode == 0, f"{name} exited {proc.returncode}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc.stdout


def test_every_example_is_run() -> None:
    scripts = sorted(p.name for p in EXAMPLES.glob("0*.py"))
    assert scripts == sorted(RUNS), f"examples {scripts} vs tested {sorted(RUNS)}"


@pytest.mark.parametrize("name", sorted(RUNS))
def test_example_says_how_to_run_it_and_has_main(name: str) -> None:
    tree = ast.parse((EXAMPLES / name).read_text(encoding="utf-8"))
    doc = ast.get_docstring(tree) or ""
    assert f".venv/bin/python examples/{name}" in doc
    assert any(isinstance(node, ast.FunctionDef) and node.name == "main" for node in tree.body)


@pytest.mark.parametrize("name", sorted(RUNS))
def test_example_runs(name: str, tmp_path: Path) -> None:
    out = run_example(name, tmp_path)
    for fragment in RUNS[name][1]:
        assert fragment in out, f"{fragment!r} not in the output of {name}:\n{out}"
    for file in OUTPUTS.get(name, []):
        assert (tmp_path / file).is_file(), f"{name} did not write {file}"
    if name in ("04_custom_scenario.py", "06_loop_by_hand.py"):  # the peak the impedance model should reach
        ratio = float(re.search(r"run / expected = ([0-9.]+)", out).group(1))  # type: ignore[union-attr]
        assert ratio == pytest.approx(1.0, rel=PEAK_FORCE_RTOL)
