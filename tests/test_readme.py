"""The README runs (issue 15, item 1): every ```toml block (a scenario, loaded and simulated for
``SCENARIO_S``; a DH table, loaded and turned into a URDF; a sweep spec, loaded and checked), every
```python block, and every command line of it after the two set-up commands at the top (which CI runs):
the lines of its ```bash blocks and the concrete ``rbfcontrol ...`` commands quoted in its text, in the
README's order, in one temporary folder that holds a link to the repository's ``examples/``.

What is changed to run them in the suite: a ``simulate`` gets ``--duration COMMAND_S`` (or keeps a
shorter one) and, after the first, ``--no-figures``, a ``--live`` run ``--once``, a ``view`` ``--once
--speed VIEW_SPEED``, and a ``sweep`` runs a shortened copy of its spec (``duration = COMMAND_S``, the
first ``SWEEP_POINTS`` values of each grid key, ``SWEEP_POINTS`` samples or trials).
A quoted command with a placeholder (``DIR``, ``FILE.toml``,
``[--once]``, ``a|b``) is a syntax line, not a command, and so is a quoted command's bare name whose
command needs an argument (``rbfcontrol sweep`` in prose). A block that genuinely cannot run here (a Dask
cluster's address, say) opts out with a first line ``# readme-test: skip (why)``, one line of a block with
that marker in its comment (``... # a cluster (readme-test: skip (why))``).

The harness is generic: a section added to the README is run without a change here.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
SKIP_MARKER = "# readme-test: skip"
LINE_SKIP = "readme-test: skip ("  # in a command line's comment: that line only
SETUP_BLOCKS = 2  #: the set-up commands at the top, run by CI itself
SCENARIO_S = 2.0  #: [s] a scenario block's run: two turns of the spiral, past the return into the wall (1.5 s)
COMMAND_S = 0.5  #: [s] the longest ``simulate`` a command line runs
VIEW_SPEED = 20.0  #: a ``view --once`` plays this many times faster than real time
SWEEP_POINTS = 2  #: runs of a sweep command: grid values per key, samples or trials
TIMEOUT_S = 300  #: one command or block; a hang fails instead of blocking the suite
PLACEHOLDER = re.compile(r"[\[\]|…]|\b[A-Z][A-Z0-9_]*\b")  # DIR, NAME, FILE.toml, S, [--once], rbf|pd


@dataclass(frozen=True)
class Block:
    """A fenced block of the README: its language, text and first line number."""

    lang: str
    text: str
    line: int

    @property
    def skipped(self) -> bool:
        return self.text.lstrip().startswith(SKIP_MARKER)

    def __str__(self) -> str:
        return f"README.md:{self.line} ({self.lang})"


def blocks(text: str) -> list[Block]:
    out = []
    for match in re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M):
        out.append(Block(match.group(1), match.group(2), text[: match.start()].count("\n") + 2))
    return out


def commands(text: str) -> list[tuple[int, str]]:
    """(line, command) of every command line after the set-up blocks, in the README's order."""
    found: list[tuple[int, str]] = []
    shell = [b for b in blocks(text) if b.lang in ("bash", "sh", "console")]
    for block in shell[SETUP_BLOCKS:]:
        if block.skipped:
            continue
        for k, line in enumerate(block.text.splitlines()):
            if line.strip() and not line.lstrip().startswith("#") and LINE_SKIP not in line:
                found.append((block.line + k, line.strip()))
    after = shell[SETUP_BLOCKS - 1].line if len(shell) >= SETUP_BLOCKS else 0
    fenced = [(b.line, b.line + b.text.count("\n")) for b in blocks(text)]
    for number, line in enumerate(text.splitlines(), start=1):
        if number <= after or any(start <= number <= end for start, end in fenced):
            continue
        for quoted in re.findall(r"`(rbfcontrol [^`]+)`", line):
            if not PLACEHOLDER.search(quoted.removeprefix("rbfcontrol ")) and not _bare_name(quoted):
                found.append((number, quoted))
    return sorted(found)


def _bare_name(quoted: str) -> bool:
    """Whether ``quoted`` is only the name of a command that needs an argument (prose, not a command line)."""
    words = quoted.split()
    if len(words) != 2:
        return False
    from rbfcontrol.app.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    command = sub.choices[words[1]]  # type: ignore[index]  # a misspelled name fails here
    return any(a.required and not a.option_strings for a in command._actions)


def shortened_spec(path: Path, folder: Path) -> Path:
    """A copy of the sweep spec ``path`` in ``folder`` with ``SWEEP_POINTS`` runs of ``COMMAND_S`` each."""
    from rbfcontrol.scenario.dump import dumps

    data = tomllib.loads(path.read_text(encoding="utf-8"))
    data["duration"] = COMMAND_S
    if isinstance(data.get("scenario"), str) and data["scenario"].endswith(".toml"):
        data["scenario"] = str((path.parent / data["scenario"]).resolve())
    for kind, count in (("grid", None), ("random", "samples"), ("search", "trials")):
        table = data.get(kind)
        if isinstance(table, dict):
            if count:
                table[count] = SWEEP_POINTS
            else:
                data[kind] = {k: v[:SWEEP_POINTS] if isinstance(v, list) else v for k, v in table.items()}
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / path.name  # the same name: the same default output folder
    copy.write_text(dumps(data), encoding="utf-8")
    return copy


def shortened(args: list[str], cwd: Path | None = None, *, figures: bool = True) -> list[str]:
    """A command's arguments as run in the suite (module docstring); ``cwd`` is where a sweep's spec is;
    ``figures`` false: a ``simulate`` draws none (``--no-figures``)."""
    args = list(args)
    if args and args[0].endswith("/rbfcontrol"):  # .venv/bin/rbfcontrol
        args[0] = "rbfcontrol"
    if args[:2] == ["rbfcontrol", "sweep"] and cwd is not None:
        spec = next(k for k, a in enumerate(args) if k > 1 and not a.startswith("-"))
        args[spec] = str(shortened_spec(cwd / args[spec], cwd / "_readme_specs"))
    if args[:2] == ["rbfcontrol", "simulate"]:
        if not figures and "--no-figures" not in args:
            args.append("--no-figures")
        if "--duration" in args:
            k = args.index("--duration") + 1
            args[k] = str(min(float(args[k]), COMMAND_S))
        else:
            args += ["--duration", str(COMMAND_S)]
        if "--live" in args and "--once" not in args:
            args.append("--once")
    if args[:2] == ["rbfcontrol", "view"]:
        args += [a for a in ("--once",) if a not in args] + ["--speed", str(VIEW_SPEED)]
    return args


def _run(argv: list[str], cwd: Path, where: str) -> None:
    """Run a command line in ``cwd``: ``rbfcontrol`` in this process (``main``, as the entry point calls it;
    it saves an interpreter and the kernels' loading per line), anything else in a child process."""
    if argv[0] == "rbfcontrol":
        from rbfcontrol.app.cli import main

        previous = Path.cwd()
        os.chdir(cwd)
        try:
            status = main(argv[1:])
        finally:
            os.chdir(previous)
        assert status == 0, f"{where}: `{shlex.join(argv)}` exited {status} (its stderr is above)"
        return
    if argv[0] in ("python", "python3"):
        argv = [sys.executable, *argv[1:]]
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    proc = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT_S, env=env,
                          stdin=subprocess.DEVNULL, check=False)
    assert proc.returncode == 0, (f"{where}: `{shlex.join(argv)}` exited {proc.returncode}\n"
                                  f"stdout:\n{proc.stdout[-2000:]}\nstderr:\n{proc.stderr[-2000:]}")


TEXT = README.read_text(encoding="utf-8")
TOML = [b for b in blocks(TEXT) if b.lang == "toml"]
PYTHON = [b for b in blocks(TEXT) if b.lang == "python"]


def test_the_readme_has_what_this_harness_runs() -> None:
    assert TOML and PYTHON and len(commands(TEXT)) >= 5
    assert [b for b in blocks(TEXT) if b.lang in ("bash", "sh")][:SETUP_BLOCKS], "the set-up commands moved"


def test_no_block_opts_out_without_saying_why() -> None:
    for block in blocks(TEXT):
        if block.skipped:
            reason = block.text.lstrip().splitlines()[0].removeprefix(SKIP_MARKER).strip()
            assert reason.startswith("(") and len(reason) > 5, f"{block}: say why it cannot run"


@pytest.mark.parametrize("block", TOML, ids=str)
def test_every_toml_block_of_the_readme_loads_and_a_scenario_runs(block: Block, tmp_path: Path) -> None:
    if block.skipped:
        pytest.skip(f"{block}: {block.text.splitlines()[0]}")
    data = tomllib.loads(block.text)
    if "link" in data:  # a DH table
        from rbfcontrol.model.dh import DHTable
        from rbfcontrol.model.urdf import dh_to_urdf

        assert "<robot" in dh_to_urdf(DHTable.from_dict(data, source=str(block)))
        return
    if "scenario" in data:  # a sweep spec: loaded and checked (its runs are the sweep commands')
        from rbfcontrol.sweep.spec import load_spec

        spec = tmp_path / f"readme_{block.line}.toml"
        spec.write_text(block.text)
        assert load_spec(spec).kind in data
        return
    from rbfcontrol.scenario.scenario import Scenario
    from rbfcontrol.scenario.simulation import simulate

    path = tmp_path / f"readme_{block.line}.toml"
    path.write_text(block.text)
    result = simulate(Scenario.load(path).with_overrides(duration_s=SCENARIO_S))  # raises if it stops
    assert result.stopped is None and result.metrics["sim_seconds"] == pytest.approx(SCENARIO_S)


@pytest.mark.parametrize("block", PYTHON, ids=str)
def test_every_python_block_of_the_readme_runs(block: Block, tmp_path: Path) -> None:
    if block.skipped:
        pytest.skip(f"{block}: {block.text.splitlines()[0]}")
    script = tmp_path / f"readme_{block.line}.py"
    script.write_text(block.text)
    _run(["python", str(script)], tmp_path, str(block))


def test_every_command_line_of_the_readme_runs_in_order(tmp_path: Path) -> None:
    (tmp_path / "examples").symlink_to(README.parent / "examples", target_is_directory=True)
    drawn = False  # the first simulate draws the figures; the others skip them (4 s each; test_outputs.py)
    for number, line in commands(TEXT):
        args = shortened(shlex.split(line, comments=True), tmp_path, figures=not drawn)
        drawn = drawn or args[:2] == ["rbfcontrol", "simulate"]
        _run(args, tmp_path, f"README.md:{number}")


# --- the harness itself ------------------------------------------------------------------------------
def test_the_harness_finds_blocks_commands_and_skips_what_says_so() -> None:
    text = ("```bash\nsetup one\n```\n```bash\nsetup two\n```\nRun `rbfcontrol scenarios` or "
            "`rbfcontrol view DIR`.\n```bash\nrbfcontrol simulate --duration 3  # a comment\n# a comment line\n```\n"
            "```toml\n# readme-test: skip (needs a cluster)\nx = 1\n```\n")
    assert commands(text) == [(7, "rbfcontrol scenarios"), (9, "rbfcontrol simulate --duration 3  # a comment")]
    assert [b.skipped for b in blocks(text) if b.lang == "toml"] == [True]
    assert shortened(shlex.split(commands(text)[1][1], comments=True)) == ["rbfcontrol", "simulate", "--duration",
                                                                           str(COMMAND_S)]
    assert shortened(["rbfcontrol", "view", "results/paper"])[-3:] == ["--once", "--speed", str(VIEW_SPEED)]
    assert commands("```bash\na\n```\n```bash\nb\n```\n```bash\nrbfcontrol x  # y (readme-test: skip (z))\n```\n") == []
    assert commands("```bash\na\n```\n```bash\nb\n```\nfor `rbfcontrol sweep` and `rbfcontrol scenarios`\n") == [
        (7, "rbfcontrol scenarios")]  # a bare name that needs its spec is prose


def test_a_sweep_command_runs_a_shortened_copy_of_its_spec(tmp_path: Path) -> None:
    from rbfcontrol.sweep.spec import load_spec

    spec = tmp_path / "grid.toml"
    spec.write_text('scenario = "paper"\nduration = 10.0\n\n[grid]\n"controller.gamma" = [1.0, 2.0, 3.0]\n'
                    '"controller.m" = [1.0, 2.0]\n')
    args = shortened([".venv/bin/rbfcontrol", "sweep", "grid.toml", "--workers", "0"], tmp_path)
    assert args[:2] == ["rbfcontrol", "sweep"] and args[3:] == ["--workers", "0"]
    short = load_spec(args[2])
    assert Path(args[2]).name == "grid.toml" and short.duration_s == COMMAND_S
    assert short.grid == {"controller.gamma": (1.0, 2.0), "controller.m": (1.0, 2.0)}
