"""Ctrl-C: inside the control loop, simulate() stops, keeps the log of every completed step and raises a
SimulationError ("interrupted at t = ..."); the command line writes that log and the metrics and exits
with status 2 and one line. Before the loop (planning), the command line exits with 130 and writes
nothing (nothing was simulated).

The real-signal tests run ``python -m rbfcontrol.app.cli simulate ...`` in a subprocess and send SIGINT.
When depends on where the child is, not on a guess of its speed: a ``sitecustomize`` module on the
child's PYTHONPATH starts a watcher thread that reads the main thread's stack and writes a marker file
once the child is inside the function of interest (``simulate``'s loop past step 500, or planning).
The watcher only reads; the command and its code path are unchanged. The interrupted run is 30 s of a
flat circle (``drift-circle-60s --duration 30``): after the marker at step 500, 29 500 control periods
remain, 0.6 s even at 50× real time, while the signal follows the marker within milliseconds (measured:
one step after it). No condition on the wall time.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from signals import default_sigint

from rbfcontrol.app.cli import main
from rbfcontrol.errors import SimulationError
from rbfcontrol.files import read_run_log as read_log
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import Result, simulate
from rbfcontrol.sim.loop import PROGRESS_EVERY

EXIT_USAGE, EXIT_INTERRUPTED = 2, 130
JIT_ENV = {**os.environ, "RBFCONTROL_KERNELS": "jit"}  # numba's kernels (rbfcontrol/compiled.py), for its cases
DT_S = 0.001  # [s] the control period of both scenarios
DURATION_S = 10.0  # [s] of the paper scenario (its spiral leaves the reach after about 15 s)
#: the run interrupted in its loop: a flat circle that stays in reach, long enough that the loop cannot
#: end between the marker and the signal on any machine (29 500 steps left after MIN_STEP); its planning
#: costs about 0.2 s per simulated second here, which is why it is not longer
LOOP_SCENARIO, LOOP_DURATION_S = "drift-circle-60s", 30.0
MIN_STEP = 500  # the loop is past its first 0.5 s simulated (every kernel compiled and loaded)
CHILD_TIMEOUT_S = 120.0  # [s] generous: a cold numba cache compiles the kernels first (~6 s)
WATCH_PERIOD_S = 0.002  # [s] how often the watcher looks at the child's stack
MAX_ATTEMPTS = 1  # SIGINTs tried in the loop: simulate() turns SIGINT into a flag, nothing is retried

WATCHER = '''\
"""Test instrumentation (tests/test_interrupt.py): write a marker file once the main thread is inside
the function WATCH_FUNCTION of WATCH_FILE (with local k >= WATCH_MIN_K if given). Reads only."""
import os, sys, threading, time

_function, _file = os.environ.get("WATCH_FUNCTION"), os.environ.get("WATCH_FILE", "")
_marker, _min_k = os.environ.get("WATCH_MARKER"), os.environ.get("WATCH_MIN_K")
_period_s = float(os.environ.get("WATCH_PERIOD_S", "0.002"))


def _watch():
    main_id = threading.main_thread().ident
    while True:
        frame = sys._current_frames().get(main_id)
        while frame is not None:
            code = frame.f_code
            if code.co_name == _function and code.co_filename.endswith(_file):
                k = frame.f_locals.get("k") if _min_k else None
                if _min_k is None or (isinstance(k, int) and k >= int(_min_k)):
                    with open(_marker, "w") as out:
                        out.write(str(k))
                    return
            frame = frame.f_back
        time.sleep(_period_s)


if _function and _marker:
    threading.Thread(target=_watch, daemon=True).start()
'''


def _command(out: Path, scenario: str = "paper", duration_s: float = DURATION_S) -> list[str]:
    return [sys.executable, "-m", "rbfcontrol.app.cli", "simulate", "--scenario", scenario, "--duration",
            str(duration_s), "--out", str(out), "--no-figures", "--no-viewer", "--quiet"]


def _interrupt_when(tmp_path: Path, function: str, file: str, min_k: int | None = None, scenario: str = "paper",
                    duration_s: float = DURATION_S) -> tuple[subprocess.CompletedProcess[str], Path, int | None]:
    """Run the command; send SIGINT as soon as the child is in ``function`` (at a step k >= ``min_k``).
    Returns the finished process, its --out folder and the step k the watcher saw (None without min_k)."""
    watch_dir, out, marker = tmp_path / "watch", tmp_path / "out", tmp_path / "marker"
    watch_dir.mkdir()
    (watch_dir / "sitecustomize.py").write_text(WATCHER)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, (str(watch_dir), os.environ.get("PYTHONPATH")))),
               WATCH_FUNCTION=function, WATCH_FILE=file, WATCH_MARKER=str(marker), WATCH_PERIOD_S=str(WATCH_PERIOD_S))
    if min_k is not None:
        env["WATCH_MIN_K"] = str(min_k)
    start = time.monotonic()
    proc = subprocess.Popen(_command(out, scenario, duration_s), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, preexec_fn=default_sigint)
    try:
        while not marker.exists():
            if proc.poll() is not None:
                stdout, stderr = proc.communicate()
                pytest.fail(f"the child ended (status {proc.returncode}) before reaching {function}: {stderr}")
            if time.monotonic() - start > CHILD_TIMEOUT_S:
                pytest.fail(f"the child did not reach {function} in {CHILD_TIMEOUT_S:g} s")
            time.sleep(WATCH_PERIOD_S)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=CHILD_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    seen_k = int(marker.read_text()) if min_k is not None else None
    return subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr), out, seen_k


def _is_numba_callback_crash(proc: subprocess.CompletedProcess[str]) -> bool:
    """The failure fixed by simulate()'s SIGINT flag (test_ctrl_c_landing_in_a_numba_callback_... below):
    SIGINT arriving while a compiled kernel called back into Python came out as a SystemError."""
    return proc.returncode == 1 and "KeyboardInterrupt" in proc.stderr and (
        "SystemError" in proc.stderr and "returned a result with an exception set" in proc.stderr)


@pytest.fixture(scope="module")
def interrupted_in_the_loop(tmp_path_factory: pytest.TempPathFactory
                            ) -> tuple[subprocess.CompletedProcess[str], Path, int | None]:
    """SIGINT in the loop (once: before simulate() turned SIGINT into a flag, about one signal in six landed
    inside a numba kernel's call back into Python and crashed; that outcome now fails the test)."""
    for _ in range(MAX_ATTEMPTS):
        proc, out, seen_k = _interrupt_when(tmp_path_factory.mktemp("loop"), "run", "loop.py", min_k=MIN_STEP,
                                            scenario=LOOP_SCENARIO, duration_s=LOOP_DURATION_S)
        if not _is_numba_callback_crash(proc):
            return proc, out, seen_k
    pytest.fail(f"every one of {MAX_ATTEMPTS} interrupts crashed in a numba callback: {proc.stderr}")


def _stop_time_s(stderr: str) -> float:
    found = re.search(r"interrupted at t = (\d+\.\d+) s", stderr)
    assert found, stderr
    return float(found.group(1))


def test_ctrl_c_in_the_loop_exits_2_with_one_line_and_no_traceback(
        interrupted_in_the_loop: tuple[subprocess.CompletedProcess[str], Path, int | None]) -> None:
    proc, out, _ = interrupted_in_the_loop
    assert proc.returncode == EXIT_USAGE, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    stop_s = _stop_time_s(lines[0])
    assert lines[0] == (f"rbfcontrol: error: interrupted at t = {stop_s:.3f} s; the log of the {stop_s:.3f} s "
                        f"simulated is in {out}/")


def test_ctrl_c_in_the_loop_leaves_a_log_with_one_row_per_step_up_to_the_stop(
        interrupted_in_the_loop: tuple[subprocess.CompletedProcess[str], Path, int | None]) -> None:
    proc, out, seen_k = interrupted_in_the_loop
    stop_s = _stop_time_s(proc.stderr)
    assert seen_k is not None and MIN_STEP <= seen_k <= round(stop_s / DT_S)  # stopped after the marker's step
    assert stop_s < LOOP_DURATION_S - 1.0  # [s] well before the end: the signal landed in the loop
    arrays, meta = read_log(out)
    rows = round(stop_s / DT_S)
    assert arrays["t"].shape == (rows,)
    np.testing.assert_allclose(arrays["t"], np.arange(rows) * DT_S, rtol=0, atol=1e-12)
    for key in ("x_c", "x_d", "x", "F_e", "F_x", "q", "dq", "tau"):
        assert arrays[key].shape[0] == rows and np.all(np.isfinite(arrays[key])), key
    assert meta["stopped"] == f"interrupted at t = {stop_s:.3f} s"


def test_ctrl_c_in_the_loop_writes_metrics_naming_the_interruption(
        interrupted_in_the_loop: tuple[subprocess.CompletedProcess[str], Path, int | None]) -> None:
    proc, out, _ = interrupted_in_the_loop
    stop_s = _stop_time_s(proc.stderr)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["stopped"] == f"interrupted at t = {stop_s:.3f} s"
    assert metrics["steps"] == round(stop_s / DT_S)
    assert metrics["sim_seconds"] == pytest.approx(stop_s, abs=1e-9)


def test_ctrl_c_during_planning_exits_130_with_one_line_and_writes_nothing(tmp_path: Path) -> None:
    """The loop's handler is not yet in place: KeyboardInterrupt reaches the command line, which prints
    ``rbfcontrol: interrupted`` and exits with the shell's 128 + SIGINT; no step was simulated, nothing is
    written. (The watcher's thread means no forked helper: the signal lands in this process's planning;
    the case of a forked planning child is the test after next.)"""
    proc, out, _ = _interrupt_when(tmp_path, "plan", "planning.py")
    assert proc.returncode == EXIT_INTERRUPTED, proc.stderr
    assert proc.stderr == "rbfcontrol: interrupted\n" and proc.stdout == ""
    assert not out.exists()


# --- in process: a KeyboardInterrupt at a known step -----------------------------------------------
STOP_STEP = 5 * PROGRESS_EVERY  # the progress callback runs after every PROGRESS_EVERY-th step


def _interrupt_at(step: int) -> Callable[[int, int], None]:
    """A progress callback that raises KeyboardInterrupt once, after step ``step`` (simulate calls it once
    more when the run ends, with the same count)."""
    raised: list[int] = []

    def progress(done: int, total: int) -> None:
        if done == step and not raised:
            raised.append(done)
            raise KeyboardInterrupt

    return progress


def test_keyboard_interrupt_in_the_loop_raises_simulation_error_with_the_log_so_far() -> None:
    scenario = Scenario.load("paper").with_overrides(duration_s=2.0)
    with pytest.raises(SimulationError) as info:
        simulate(scenario, progress=_interrupt_at(STOP_STEP))
    err = info.value
    assert str(err) == f"interrupted at t = {STOP_STEP * DT_S:.3f} s"
    assert err.time_s == pytest.approx(STOP_STEP * DT_S, abs=1e-12)
    result = err.result
    assert isinstance(result, Result) and result.stopped == str(err)
    assert len(result.log["t"]) == STOP_STEP == result.metrics["steps"]
    assert np.all(np.isfinite(result.log["x"])) and np.all(np.isfinite(result.log["tau"]))


def test_keyboard_interrupt_in_the_loop_on_the_command_line_writes_the_log(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    """The command line under --quiet (no progress callback): a KeyboardInterrupt from inside the plant,
    in the middle of control step STOP_STEP, stops the run there; that step is not logged, the steps
    before it are, and the error is one line."""
    import rbfcontrol.sim.plant as simulation

    real_step = simulation.Plant.step
    calls = {"n": 0}

    def step(self: simulation.Plant, q: np.ndarray, dq: np.ndarray, tau: np.ndarray, h: float
             ) -> tuple[np.ndarray, np.ndarray]:
        calls["n"] += 1
        if calls["n"] == STOP_STEP + 1:  # the plant step of control step STOP_STEP (one sub-step each)
            raise KeyboardInterrupt
        return real_step(self, q, dq, tau, h)

    monkeypatch.setattr(simulation.Plant, "step", step)
    # every plant step through Plant.step (stretches of the compiled loop call the compiled plant themselves)
    monkeypatch.setattr(simulation.Plant, "compiled_step", property(lambda self: None))
    out = tmp_path / "out"
    status = main(["simulate", "--duration", "2", "--out", str(out), "--no-figures", "--no-viewer", "--quiet"])
    _, stderr = capsys.readouterr()
    assert status == EXIT_USAGE
    assert stderr == (f"rbfcontrol: error: interrupted at t = {STOP_STEP * DT_S:.3f} s; the log of the "
                      f"{STOP_STEP * DT_S:.3f} s simulated is in {out}/\n")
    arrays, meta = read_log(out)
    assert arrays["t"].shape == (STOP_STEP,) and meta["stopped"] == f"interrupted at t = {STOP_STEP * DT_S:.3f} s"


# --- Ctrl-C in the middle of a plant step, and no compiled kernel calling back into Python -------------
#: Run in a fresh child: send SIGINT to the process from inside the plant's second RK4 stage once the loop
#: is at step WATCH_MIN_K (half-way through a step). Python's own handler would raise KeyboardInterrupt
#: right there (a half-integrated step, a traceback); simulate()'s handler only sets a flag that the loop
#: reads before the next step.
INJECT = """\
import os, signal, sys
from rbfcontrol.sim import plant

real, min_k, fired, calls = plant.Plant.accel, int(os.environ["WATCH_MIN_K"]), [], []


def _step():
    frame = sys._getframe(1)
    while frame is not None:
        if frame.f_code.co_name == "run" and frame.f_code.co_filename.endswith("loop.py"):
            return frame.f_locals.get("k")
        frame = frame.f_back
    return None


def interrupted(self, q, dq, tau):
    calls.append(None)
    if not fired and len(calls) % 4 == 2:  # the second of the step's four stages
        k = _step()
        if isinstance(k, int) and k >= min_k:
            fired.append(k)
            os.kill(os.getpid(), signal.SIGINT)
    return real(self, q, dq, tau)


plant.Plant.accel = interrupted
from rbfcontrol.app.cli import main

sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_landing_inside_a_plant_step_still_stops_the_run_cleanly(tmp_path: Path) -> None:
    out = tmp_path / "out"
    # numba's kernels: no compiled plant, so the steps run through Plant.accel, where the signal is sent
    env = dict(os.environ, WATCH_MIN_K=str(MIN_STEP), RBFCONTROL_KERNELS="jit")
    proc = subprocess.run([sys.executable, "-c", INJECT, *_command(out)[3:]], capture_output=True, text=True,
                          env=env, timeout=CHILD_TIMEOUT_S)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == EXIT_USAGE
    # the step in which the signal lands completes; the loop stops before the next one
    assert proc.stderr.startswith(f"rbfcontrol: error: interrupted at t = {(MIN_STEP + 1) * DT_S:.3f} s")
    assert read_log(out)[0]["t"].shape == (MIN_STEP + 1,)


#: A fresh child, with numba's just-in-time kernels (the compiled library has no such callback), counts the
#: loop's calls from compiled code back into Python: numba calls
#: serialize._numba_unpickle (its C helper keeps the first reference it sees, hence the child) to box each
#: array a kernel returns. The loop's kernels write into arrays they are given instead: none is made, so no
#: Ctrl-C can land inside one, and no period pays their ~1 µs each.
COUNT_CALLBACKS = """\
import sys
import numba.core.serialize as serialize

real, calls = serialize._numba_unpickle, []


def counted(*args):
    calls.append(None)
    return real(*args)


serialize._numba_unpickle = counted
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.scenario.simulation import simulate

for name in sys.argv[1:]:
    sc = Scenario.load(name).with_overrides(duration_s=0.2)
    simulate(sc)  # the first run loads the kernels (their cache's own unpickling is not the loop's)
    del calls[:]
    simulate(sc)
    print(name, len(calls))
"""


def test_the_loops_compiled_kernels_make_no_call_back_into_python() -> None:
    names = ("paper", "excite", "paper-robust", "ur5-wall")
    proc = subprocess.run([sys.executable, "-c", COUNT_CALLBACKS, *names], capture_output=True, text=True,
                          timeout=CHILD_TIMEOUT_S, env=JIT_ENV)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == [word for name in names for word in (name, "0")]


# --- Ctrl-C while a forked child plans ---------------------------------------------------------------
#: Run in a fresh child without a watcher thread (a process with threads forks no helper), with numba's
#: just-in-time kernels (the compiled library loads in a millisecond: nothing to plan beside): the command's
#: first build forks its planning child, then this process sends itself SIGINT as it starts loading the
#: kernels. It prints the child's pid at exit, so the test can check the child is gone.
INTERRUPT_WHILE_CHILD_PLANS = """\\
import atexit, os, signal, sys
from rbfcontrol.scenario import build

children = []
real_forked, real_load = build.Forked, build.load_loop_kernels


class Recorded(real_forked):
    def __init__(self, fn, timeout_s):
        super().__init__(fn, timeout_s)
        children.append(self._proc.pid if self._proc is not None else None)


def interrupted():
    os.kill(os.getpid(), signal.SIGINT)
    real_load()


build.Forked, build.load_loop_kernels = Recorded, interrupted
atexit.register(lambda: print("children", *children))
from rbfcontrol.app.cli import main

sys.exit(main(sys.argv[1:]))
"""


def test_ctrl_c_while_the_forked_child_plans_exits_130_and_ends_the_child(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-c", INTERRUPT_WHILE_CHILD_PLANS, *_command(out)[3:]],
                          capture_output=True, text=True, timeout=CHILD_TIMEOUT_S, preexec_fn=default_sigint,
                          env=JIT_ENV)
    assert proc.returncode == EXIT_INTERRUPTED, proc.stderr
    assert proc.stderr == "rbfcontrol: interrupted\n" and not out.exists()
    words = proc.stdout.split()
    assert words[0] == "children" and len(words) == 2 and words[1] != "None"  # a child was forked
    with pytest.raises(ProcessLookupError):  # and ended (killed and reaped) before the command exited
        os.kill(int(words[1]), 0)
