"""The figures' worker (rbfcontrol/app/figure_workers.py): forked before the run, it draws the figures with a
child of its own per share; second implementation: the same figures drawn in this process.

Each check runs in a fresh interpreter (:func:`_fresh`): the worker is forked only from a process without other
threads (:func:`rbfcontrol.sim.overlap.can_fork`), and a test process may have some left by earlier tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rbfcontrol.app import plots
from rbfcontrol.app.figure_workers import SHARES, FigureJob, FigureWorkers, _die_with_parent

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                reason="the worker is forked (Linux, two cores or more: sim.overlap.can_fork)")
TIMEOUT_S = 300.0


def _fresh(check: str, tmp_path: Path) -> None:
    """Run ``check(tmp_path)`` of this module in a new interpreter; its assertion, if any, fails the test."""
    code = (f"import sys; from pathlib import Path; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
            "from rbfcontrol.sim.overlap import can_fork; assert can_fork(), 'cannot fork here'; "
            f"import test_figure_workers as m; m.{check}(Path(sys.argv[1]))")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                          timeout=TIMEOUT_S)
    assert proc.returncode == 0, proc.stderr[-3000:]


def _job(out: Path, steps: int = 2000) -> FigureJob:
    """A run's figure job: a circle against a wall at x = 1.1 m, errors falling over time."""
    t = np.arange(steps) * 1e-3
    x = np.c_[1.0 + 0.2 * np.cos(np.pi * t), 1.0 + 0.2 * np.sin(np.pi * t), 0.05 * t]
    force = np.c_[np.maximum(800.0 * (x[:, 0] - 1.1), 0.0), np.zeros((steps, 2))]
    rel = np.exp(-t)
    log = {"t": t, "x_c": x, "x_d": x, "x": x + 1e-4, "F_e": force, "rel_err_Dx": rel, "rel_err_Cx": rel,
           "rel_err_Gx": rel}
    matrices = {"Dx": np.ones((steps, 3, 3)), "Dx_hat": np.ones((steps, 3, 3)), "Gx": np.ones((steps, 3)),
                "Gx_hat": 1.0 + np.c_[rel, rel, rel]}
    return FigureJob(log, matrices, {"scenario": "s", "controller": "rbf", "stopped": None}, out, 1.1, 80.0)


def _pixels(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("RGBA"))


def test_the_worker_and_its_child_draw_every_figure_as_this_process_does(tmp_path: Path) -> None:
    _fresh("_the_worker_and_its_child_draw_every_figure_as_this_process_does", tmp_path)


def _the_worker_and_its_child_draw_every_figure_as_this_process_does(tmp_path: Path) -> None:
    here = sorted(_job(tmp_path / "here").draw())
    with FigureWorkers() as workers:
        assert workers.start(_job(tmp_path / "worker" / "figures"))
        drawn = workers.collect()
    assert drawn is not None
    assert sorted(p.name for p in drawn) == sorted(name for name, _ in plots.FIGURES.values())
    assert [p.name for p in drawn] == [plots.FIGURES[key][0] for share in SHARES for key in share]
    for path in here:
        np.testing.assert_array_equal(_pixels(tmp_path / "worker" / "figures" / path.name), _pixels(path),
                                      err_msg=path.name)


def test_the_primed_labels_are_every_label_drawn_and_a_forked_child_starts_without_them(tmp_path: Path) -> None:
    _fresh("_the_primed_labels_are_every_label_drawn_and_a_forked_child_starts_without_them", tmp_path)


def _the_primed_labels_are_every_label_drawn_and_a_forked_child_starts_without_them(tmp_path: Path) -> None:
    """plots.prime parses what the figures draw (no label is parsed again while they are drawn), stops when told
    after the first label, which builds mathtext's grammar (a child forked then has it), and a child forked after
    it has none of the parsed labels, whose fonts read the parent's open files (two processes drawing with them
    failed half the time with FreeType's "failed to load glyph")."""
    from matplotlib.mathtext import MathTextParser

    cache = MathTextParser._parse_cached
    assert MathTextParser._parser is None and cache.cache_info().currsize == 0  # a fresh process
    plots.prime(stop=lambda: True)
    assert cache.cache_info().currsize == 1
    assert MathTextParser._parser is not None
    plots.prime()
    primed = cache.cache_info()
    assert primed.currsize == sum(len(texts) for _, texts in plots.MATH_TEXTS) == 13
    _job(tmp_path).draw()
    assert cache.cache_info().misses == primed.misses  # every mathtext label drawn was primed
    assert cache.cache_info().hits > primed.hits
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.write(write, str(cache.cache_info().currsize).encode())
        os._exit(0)
    os.close(write)
    in_child = int(os.read(read, 64))
    os.waitpid(pid, 0)
    assert in_child == 0
    assert cache.cache_info().currsize == primed.currsize  # the parent keeps them


def test_figures_drawn_before_the_folder_is_cleared_are_not_lost(tmp_path: Path) -> None:
    _fresh("_figures_drawn_before_the_folder_is_cleared_are_not_lost", tmp_path)


def _figures_drawn_before_the_folder_is_cleared_are_not_lost(tmp_path: Path) -> None:
    """The job goes out when the loop is done, before the replaced run's files are deleted: the worker draws
    into a scratch folder, moved into place when collected."""
    target = tmp_path / "run" / "figures"
    with FigureWorkers() as workers:
        assert workers.start(_job(target))
        scratch = workers._folders[0] if workers._folders else tmp_path
        deadline = time.monotonic() + 120.0
        while len(list(scratch.glob("*.png"))) < len(plots.FIGURES) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not target.exists(), "the worker drew into the output folder before it was cleared"
        drawn = workers.collect()
    assert drawn is not None and len(drawn) == len(plots.FIGURES)
    assert all(p.parent == target and p.stat().st_size > 1000 for p in drawn)


def test_a_failing_share_hands_the_figures_back_and_leaves_no_scratch_folder(tmp_path: Path) -> None:
    _fresh("_a_failing_share_hands_the_figures_back_and_leaves_no_scratch_folder", tmp_path)


def _a_failing_share_hands_the_figures_back_and_leaves_no_scratch_folder(tmp_path: Path) -> None:
    job = _job(tmp_path / "figures")
    broken = FigureJob({k: v for k, v in job.log.items() if k != "rel_err_Dx"}, job.matrices, job.meta,
                       job.out_dir, job.wall_position_m, job.ideal_peak_n)  # fig6 (the child's share) fails
    with FigureWorkers() as workers:
        assert workers.start(broken)
        scratch = workers._folders[0] if workers._folders else None
        assert workers.collect() is None
    assert scratch is not None and not scratch.exists()
    assert not (tmp_path / "figures").exists()


def test_ending_the_worker_ends_its_children_before_they_write(tmp_path: Path) -> None:
    _fresh("_ending_the_worker_ends_its_children_before_they_write", tmp_path)


def _ending_the_worker_ends_its_children_before_they_write(tmp_path: Path) -> None:
    """Ctrl-C or a timeout ends the worker while its child draws: nothing of theirs may appear later."""
    with FigureWorkers() as workers:
        assert workers.start(_job(tmp_path / "figures", steps=20_000))
        scratch = workers._folders[0] if workers._folders else None
        time.sleep(0.2)
    assert scratch is not None
    time.sleep(3.0)  # longer than the figures take
    assert not scratch.exists() and not (tmp_path / "figures").exists()


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not reaped by a container's init, does not)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, IndexError):
        return False
    return state not in ("Z", "X")


def test_a_drawing_process_dies_with_its_parent_however_that_ends() -> None:
    read, write = os.pipe()
    middle = os.fork()
    if middle == 0:  # the worker: forks a drawing child, then waits to be killed
        child = os.fork()
        if child == 0:
            _die_with_parent()
            time.sleep(60.0)
            os._exit(0)
        os.write(write, str(child).encode())
        time.sleep(60.0)
        os._exit(0)
    os.close(write)
    child = int(os.read(read, 32).decode())
    os.close(read)
    assert _alive(child)
    os.kill(middle, signal.SIGKILL)
    os.waitpid(middle, 0)
    deadline = time.monotonic() + 10.0
    while _alive(child) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not _alive(child), "the drawing child outlived its parent"
