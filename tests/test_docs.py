"""The project ships its own reference (issue 15, item 5): ``docs/scenario-file.md`` is generated from the
schema's keys and agrees with them, ``docs/outputs.md`` names every array and metric a run writes, every
file name mentioned in the package's help texts, docstrings, comments and shipped files names a file that
exists (or one a run writes), and nothing points at the developers' own notes."""

from __future__ import annotations

import io
import json
import re
import subprocess
import tokenize
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import build_parser, main
from rbfcontrol.scenario.keys import SCHEMA, TOP_LEVEL
from rbfcontrol.scenario.reference import scenario_file_markdown

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
#: Files a run or a command writes (docs/outputs.md), named in help texts and docs without existing here.
WRITTEN = {"log.npz", "metrics.json", "scenario.toml", "robot.urdf", "plant.urdf", "robot_dh.toml", "initial_model.npz",
           "model.npz", "run.json", "viewer.html", "summary.md", "ur5.urdf", "offset_3r.toml", "offset_3r.urdf"}
#: Files a benchmark writes that are cited before they are committed: each is a name to commit or to drop.
PENDING = {"benchmarks/results/learning.md"}  # benchmarks/bench_learning.py's report
#: Names that stand for a user's own file in examples and help texts (never a file of the repository).
USER_FILES = {"arm.toml", "arm.urdf", "my_arm.toml", "mine.toml", "mine_dh.toml", "stiff_wall.toml",
              "exact.html", "FILE.toml", "DH.toml", "OUT.urdf", "SPEC.toml", "sweep.toml"}
FILE_NAME = re.compile(r"(?<![\w/.*{}-])((?:\.\./|\./)?[\w-]+(?:/[\w.-]+)*\.(?:md|toml|py|urdf|npz))\b")
#: The developers' notes outside the repository: no shipped text may name them.
FORBIDDEN = ("DESIGN" + ".md", "NOTES" + ".md", "../" + "shared")


def tracked() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    return [ROOT / line for line in out.splitlines() if (ROOT / line).is_file()]


def _texts_of_python(path: Path) -> list[str]:
    """The comments and string literals (docstrings, help texts, messages) of a Python file."""
    out = []
    for token in tokenize.generate_tokens(io.StringIO(path.read_text(encoding="utf-8")).readline):
        if token.type in (tokenize.COMMENT, tokenize.STRING):
            out.append(token.string)
    return out


def _texts_of(path: Path) -> list[str]:
    if path.suffix == ".py":
        return _texts_of_python(path)
    text = path.read_text(encoding="utf-8")
    if path.suffix == ".toml":  # its comments
        return [line.split("#", 1)[1] for line in text.splitlines() if "#" in line]
    return [text]


def shipped() -> list[Path]:
    """The package (code, presets, scenarios), the README, docs/ and the examples."""
    keep = []
    for path in tracked():
        rel = path.relative_to(ROOT)
        if rel.parts[0] in ("rbfcontrol", "docs", "examples") and path.suffix in (".py", ".toml", ".md"):
            keep.append(path)
        elif rel.as_posix() == "README.md":
            keep.append(path)
    return keep


def _exists(name: str, mentioned_in: Path, known: set[str], basenames: set[str]) -> bool:
    base = Path(name).name
    if base in WRITTEN or base in USER_FILES or name in PENDING:
        return True
    if "/" not in name and (ROOT / "rbfcontrol" / name.replace(".", "/")).with_suffix(".py").is_file():
        return True  # a dotted module name ("model.urdf" is rbfcontrol.model.urdf)
    candidates = [ROOT / name, mentioned_in.parent / name, ROOT / "rbfcontrol" / name]
    if any(c.resolve().relative_to(ROOT).as_posix() in known for c in candidates if c.resolve().is_relative_to(ROOT)):
        return True
    return "/" not in name and base in basenames  # a bare name: a file of that name somewhere in the repository


def test_every_file_named_in_help_texts_docstrings_comments_and_docs_exists() -> None:
    files = tracked()
    known = {p.relative_to(ROOT).as_posix() for p in files}
    basenames = {p.name for p in files}
    missing = []
    for path in shipped():
        for text in _texts_of(path):
            for name in FILE_NAME.findall(text):
                if not _exists(name, path, known, basenames):
                    missing.append(f"{path.relative_to(ROOT)}: {name}")
    helps = [action.help or "" for sub in build_parser()._subparsers._group_actions[0].choices.values()
             for action in sub._actions]
    for text in helps:
        missing += [f"--help: {name}" for name in FILE_NAME.findall(text)
                    if not _exists(name, ROOT / "x", known, basenames)]
    assert not missing, "names of files that do not exist:\n" + "\n".join(sorted(set(missing)))


def test_the_file_name_check_catches_a_missing_file() -> None:
    files = tracked()
    known, basenames = {p.relative_to(ROOT).as_posix() for p in files}, {p.name for p in files}
    gone = FORBIDDEN[0]  # a name of a file the repository does not hold
    assert FILE_NAME.findall(f"format in {gone}; see docs/dh-file.md and rbfcontrol/units.py") == [
        gone, "docs/dh-file.md", "rbfcontrol/units.py"]
    assert not _exists(gone, ROOT / "README.md", known, basenames)
    assert _exists("docs/dh-file.md", ROOT / "README.md", known, basenames)
    assert not FILE_NAME.findall("f'{name}.toml', scenarios/*.toml, path.with_suffix('.py')")


def test_nothing_in_the_repository_points_at_the_developers_notes() -> None:
    hits = []
    for path in tracked():
        if path.suffix in (".png", ".npz", ".urdf"):
            continue
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        hits += [f"{path.relative_to(ROOT)}: {word}" for word in FORBIDDEN if word in text]
    assert not hits, "\n".join(hits)


def test_the_scenario_file_reference_is_generated_from_the_keys() -> None:
    committed = (DOCS / "scenario-file.md").read_text(encoding="utf-8")
    assert committed == scenario_file_markdown(), (
        "docs/scenario-file.md is out of date: rbfcontrol scenarios --keys --markdown > docs/scenario-file.md")
    sections = dict(re.findall(r"^## `\[([\w.]+)\]`\n\n\| key.*?\n\| ---.*?\n((?:\|.*\n)+)", committed, flags=re.M))
    assert set(sections) == set(SCHEMA)
    for table, keys in SCHEMA.items():
        rows = re.findall(r"^\| `(\w+)` \| ([^|]*) \|", sections[table], flags=re.M)
        assert [key for key, _ in rows] == list(keys), table
        for key, unit in rows:
            text = keys[key]
            want = text[1:].split("]")[0] if text.startswith("[") else "–"
            assert unit.strip() == want, f"[{table}] {key}: unit {unit!r}, keys.py says {want!r}"
    for key in TOP_LEVEL:
        assert f"| `{key}` |" in committed


def test_scenarios_keys_markdown_prints_the_reference(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios", "--keys", "--markdown"]) == 0
    assert capsys.readouterr().out == (DOCS / "scenario-file.md").read_text(encoding="utf-8")


def test_the_outputs_reference_names_every_array_and_metric_a_run_writes(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "--duration", "0.05", "--no-viewer", "--quiet", "--out", str(out)]) == 0
    reference = (DOCS / "outputs.md").read_text(encoding="utf-8")
    with np.load(out / "log.npz", allow_pickle=False) as log:
        arrays, meta = log.files, json.loads(str(log["meta"]))
    metrics = json.loads((out / "metrics.json").read_text())
    written = [p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()]
    for name in [*arrays, *metrics, *meta, *(Path(w).name for w in written)]:
        assert f"`{name}`" in reference or f"{name}`" in reference, f"docs/outputs.md does not name {name!r}"


@pytest.mark.parametrize("name", ["dh-file.md", "scenario-file.md", "outputs.md", "paper.md", "plant.md"])
def test_the_readme_links_every_reference_page(name: str) -> None:
    assert f"docs/{name}" in (ROOT / "README.md").read_text(encoding="utf-8")
