"""Small sweep specs for the tests, and a runner of the ``sweep`` command that returns its status and
output. Every run is short (0.3 s of the paper's task, 300 control periods)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from rbfcontrol.app.cli import main

SHORT_S = 0.3  # [s] each run of a test sweep
EXIT_USAGE = 2

GRID_2X2 = f"""\
scenario = "paper"
controller = "rbf"
duration = {SHORT_S}

[grid]
"controller.gamma" = [0.4, 40.0]
"controller.k" = [150.0, 250.0]
"""

SEARCH = f"""\
scenario = "paper"
controller = "rbf"
duration = {SHORT_S}

[search]
trials = 8
seed = 3
minimize = "rms_impedance_error_m"
"controller.k" = {{ low = 50.0, high = 400.0, scale = "log" }}
"controller.lambda" = {{ low = 2.0, high = 20.0 }}
"""


def write_spec(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``rbfcontrol sweep ARGS`` in this process: (status, stdout, stderr)."""
    capsys.readouterr()
    status = main(["sweep", *args])
    out, err = capsys.readouterr()
    return status, out, err
