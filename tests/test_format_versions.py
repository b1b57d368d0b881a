"""The files a run writes carry a format version (log.npz's meta, model.npz's meta, run.json), and each reader
refuses a newer one in one line that says so, so that a file of a later rbfcontrol is never misread. A file
written before versions existed reads as version 1."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rbfcontrol.app.cli import main
from rbfcontrol.app.manifest import claim
from rbfcontrol.control.learned_model import LearnedModel
from rbfcontrol.errors import InputError, ModelFileError
from rbfcontrol.files import FORMAT_VERSIONS, read_run_log
from rbfcontrol.scenario.extends import SCENARIO_DIR

DURATION_S = "0.02"  #: [s] of the run whose files are read back


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("formats") / "run"
    assert main(["simulate", "--duration", DURATION_S, "--no-figures", "--no-viewer", "--quiet", "--out",
                 str(out)]) == 0
    return out


def _rewrite_log_meta(src: Path, dst: Path, **changes: object) -> None:
    with np.load(src / "log.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta.update(changes)
    meta = {k: v for k, v in meta.items() if v is not None}
    arrays["meta"] = np.array(json.dumps(meta))
    dst.mkdir(parents=True, exist_ok=True)
    np.savez(dst / "log.npz", **arrays)


def test_every_file_of_a_run_names_its_format_version(run_dir: Path) -> None:
    _, meta = read_run_log(run_dir)
    assert meta["format_version"] == FORMAT_VERSIONS["log.npz"] == 1
    assert json.loads((run_dir / "run.json").read_text())["format_version"] == FORMAT_VERSIONS["run.json"]
    with np.load(run_dir / "model.npz", allow_pickle=False) as model:
        assert json.loads(str(model["meta"]))["format_version"] == FORMAT_VERSIONS["model.npz"]


def test_a_log_of_a_newer_format_is_refused_in_one_line_and_one_without_a_version_is_read(
        run_dir: Path, tmp_path: Path) -> None:
    _rewrite_log_meta(run_dir, tmp_path / "newer", format_version=2)
    with pytest.raises(InputError, match=r"log\.npz is of format version 2, newer than this rbfcontrol reads \(1\)"
                       ) as err:
        read_run_log(tmp_path / "newer")
    assert "\n" not in str(err.value)
    _rewrite_log_meta(run_dir, tmp_path / "older", format_version=None)
    assert "format_version" not in read_run_log(tmp_path / "older")[1]
    _rewrite_log_meta(run_dir, tmp_path / "bad", format_version="2")
    with pytest.raises(InputError, match="format_version must be a whole number"):
        read_run_log(tmp_path / "bad")


def test_a_model_of_a_newer_format_is_refused_and_the_shipped_one_without_a_version_is_read(
        run_dir: Path, tmp_path: Path) -> None:
    with np.load(run_dir / "model.npz", allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    arrays["meta"] = np.array(json.dumps(dict(meta, format_version=3)))
    np.savez(tmp_path / "model.npz", **arrays)
    with pytest.raises(ModelFileError, match=r"format version 3, newer than this rbfcontrol reads \(1\)"):
        LearnedModel.load(tmp_path / "model.npz")
    with np.load(SCENARIO_DIR / "excite-model.npz", allow_pickle=False) as shipped:
        assert "format_version" not in json.loads(str(shipped["meta"]))  # written before versions: read as 1
    assert LearnedModel.load(SCENARIO_DIR / "excite-model.npz").n == 3


def test_a_folder_whose_run_json_is_newer_is_not_written_into(run_dir: Path, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "run"
    folder.mkdir()
    manifest = json.loads((run_dir / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps(dict(manifest, format_version=2)))
    with pytest.raises(InputError, match=r"run\.json is of format version 2, newer"):
        claim(folder, "paper", "rbf")
    assert main(["simulate", "--duration", DURATION_S, "--no-figures", "--no-viewer", "--out", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "newer than this rbfcontrol reads" in err[0], err
    assert sorted(p.name for p in folder.iterdir()) == ["run.json"]  # nothing written
