"""The built-in scenario files as text, and single, checked edits of them for the tests.

A test that needs a variant of a built-in scenario (another start, a bad value, another arm) takes the
packaged TOML text and changes exactly one line of it (or one section), so the variant differs from
the shipped file by that one change and nothing else.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import rbfcontrol

SCENARIO_DIR = Path(rbfcontrol.__file__).resolve().parent / "scenario" / "scenarios"


def scenario_text(name: str) -> str:
    """The text of the built-in scenario ``name`` (``paper``, ``paper-tuned``, ...)."""
    return (SCENARIO_DIR / f"{name}.toml").read_text()


def edited(text: str, old: str, new: str) -> str:
    """``text`` with the one line that starts with ``old`` having that start replaced by ``new``.

    The match is anchored at the start of a line (so ``k = 200.0`` cannot hit ``k_s``) and must be
    unique, so a template that changes under the test fails loudly instead of testing nothing.
    """
    pattern = re.compile(rf"^{re.escape(old)}", flags=re.MULTILINE)
    found = len(pattern.findall(text))
    assert found == 1, f"{old!r} must start exactly one line of the scenario, found {found}"
    return pattern.sub(lambda _match: new, text)


def without_section(text: str, header: str) -> str:
    """``text`` without the table ``[header]`` (its header line and keys, up to the next header)."""
    pattern = re.compile(rf"^\[{re.escape(header)}\][^\n]*\n(?:(?!\[)[^\n]*\n)*", flags=re.MULTILINE)
    found = len(pattern.findall(text))
    assert found == 1, f"[{header}] must occur exactly once in the scenario, found {found}"
    return pattern.sub("", text)


def simulate_refusal(path: Path, out: Path, capsys: pytest.CaptureFixture[str], duration_s: float = 0.01
                     ) -> tuple[int, list[str]]:
    """``rbfcontrol simulate --scenario PATH`` for ``duration_s`` [s] (10 ms) into ``out``: its exit status and the
    non-blank lines it wrote to stderr (a scenario refused before the run: 2, and one line naming the key)."""
    from rbfcontrol.app.cli import main

    status = main(["simulate", "--scenario", str(path), "--duration", f"{duration_s:g}", "--no-figures",
                   "--no-viewer", "--out", str(out)])
    return status, [line for line in capsys.readouterr().err.splitlines() if line.strip()]
