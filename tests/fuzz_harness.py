"""The fuzz harness: a registry of the package's readers, the worker process they run in, and the property.

The property, for every mutant file of a reader (:mod:`fuzzing`): the reader returns, or raises the
package's own exception (an :class:`~rbfcontrol.errors.RbfControlError`); never a foreign exception, a
numerical warning, a hang or a crash. On a sample of the mutants (one in :data:`CLI_EVERY`, picked by a
checksum of the bytes) the command line that reads the file runs too and must exit with status 2 and
print exactly one error line, ``rbfcontrol: error: <the reader's message>``, and no traceback (before it
only the command line's own ``rbfcontrol: warning:`` lines, e.g. an implausible published inertia); what
compiled code writes on file descriptor 2 counts too, as it reaches the user's terminal.

Readers that reach Pinocchio (all four today: a DH table, a scenario and a run log all build a
``Robot``) run in one :class:`Worker` process, restarted when it dies, so that a segfault fails the test
with the input saved in ``tests/fuzz_cases/found/`` instead of ending the test run. A reader that never
reaches compiled code can say ``isolated=False`` and run in the calling process.

Adding a reader is one :func:`register` call: a name, the mutant's file name, its valid seed files, its
structured mutation (:mod:`fuzzing`), the call, what "past the file format" means for it, and its
command line. ``python tests/fuzz_harness.py --worker`` is the worker (started by :class:`Worker`).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import io
import os
import pickle
import re
import select
import signal
import struct
import subprocess
import sys
import tempfile
import time
import tomllib
import traceback
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fuzzing
from hypothesis import HealthCheck, Verbosity, given, seed, settings

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "rbfcontrol"
CASES = Path(__file__).resolve().parent / "fuzz_cases"
FOUND = CASES / "found"  # where a failing input is saved (git-ignored: move it to CASES/<reader>/)
CLI_EVERY = 8  # [-] one mutant in CLI_EVERY also goes through the command line
READ_TIMEOUT_S = 120.0  # [s] a reader (with its command line) that takes longer has hung
MIN_PAST_FORMAT_SHARE = 1 / 3  # [-] of the mutants must get past the file format into the validation
_FRAME = struct.Struct("<Q")


# --- the readers ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Reader:
    """A file reader of the package, as the fuzzer sees it (see the module docstring)."""

    name: str
    filename: str  # the mutant's file name, in a fresh folder
    seeds: Callable[[], list[bytes]]  # the valid files the mutants start from
    structured: fuzzing.Structured  # the structure-aware mutation
    read: Callable[[Path], object]  # reads the mutant at this path: returns or raises
    parses: Callable[[Path], bool]  # does the mutant get past the file format?
    cli: Callable[[Path], list[str]] | None = None  # the command line reading it (argv)
    cli_always: bool = False  # also on mutants the reader accepts (else only on refused ones)
    companions: Callable[[], dict[str, bytes]] = dict  # files written beside the mutant
    isolated: bool = True  # run in the worker process


READERS: dict[str, Reader] = {}  # names starting with "_" are the harness's own test readers


def register(reader: Reader) -> Reader:
    READERS[reader.name] = reader
    return reader


def _files(folder: Path, pattern: str) -> list[bytes]:
    return [p.read_bytes() for p in sorted(folder.glob(pattern))]


def _toml_parses(path: Path) -> bool:
    from rbfcontrol import files
    from rbfcontrol.errors import InputError

    try:
        tomllib.loads(files.decode_text(path.read_bytes(), source="", error=InputError))
    except (InputError, ValueError, RecursionError):
        return False
    return True


def _xml_parses(path: Path) -> bool:
    from xml.etree import ElementTree

    from rbfcontrol import files
    from rbfcontrol.errors import InputError

    try:
        ElementTree.fromstring(files.decode_text(path.read_bytes(), source="", error=InputError))
    except (InputError, ElementTree.ParseError, RecursionError):
        return False
    return True


def _log_parses(path: Path) -> bool:
    from rbfcontrol.errors import InputError
    from rbfcontrol.files import read_run_log

    try:
        read_run_log(path.parent)
    except InputError:
        return False
    return True


def _read_dh(path: Path) -> object:
    from rbfcontrol.model.dh import DHTable
    from rbfcontrol.model.robot import Robot

    return Robot.from_dh(DHTable.from_toml(path))


def _read_scenario(path: Path) -> object:
    from rbfcontrol.scenario.build import make_robot, plant_robot
    from rbfcontrol.scenario.scenario import Scenario

    scenario = Scenario.load(path)
    return plant_robot(scenario, make_robot(scenario))  # the plant's arm: the model with the [plant] changes


def _read_urdf(path: Path) -> object:
    from rbfcontrol.errors import RbfControlError
    from rbfcontrol.model.robot import Robot

    try:  # the text form; the outcome is the file form's, as on the command line
        Robot.from_urdf(path.read_bytes().decode("utf-8", errors="replace"))
        text_error = None
    except RbfControlError as err:
        text_error = err
    robot = Robot.from_urdf(path)
    if text_error is not None:
        raise AssertionError(f"Robot.from_urdf refused as text what it reads as a file: {text_error}")
    return robot


class _Window:
    """Stands in for meshcat's window: turns the scene's commands into data, as the recorded page does
    before it packs them, and sends nothing."""

    web_url = ""

    def send(self, command: Any) -> None:
        command.lower()


def _crash(_path: Path) -> object:
    """A reader that segfaults, to test the worker (``tests/test_fuzz_harness.py``)."""
    import ctypes

    return ctypes.string_at(0)


def _read_log(path: Path) -> object:
    import meshcat

    from rbfcontrol.errors import RbfControlError
    from rbfcontrol.viewer.scene import ViewedRun, build_scene

    run = ViewedRun.load(path.parent)
    try:
        return build_scene(meshcat.Visualizer(window=_Window()), run, animate=True)
    except RbfControlError as err:  # the view command would have started its server by then
        raise AssertionError(f"ViewedRun.load accepted a log that the scene then refused: {err}") from err


@functools.cache
def _paper_with_robot(robot: tuple[tuple[str, str], ...]) -> bytes:
    data = tomllib.loads((PACKAGE / "scenario" / "scenarios" / "paper.toml").read_text(encoding="utf-8"))
    data["robot"] = dict(robot)
    return fuzzing.dump_toml(data).encode("utf-8")


@functools.cache
def _paper_with_plant() -> bytes:
    """The paper's scenario with a ``[plant]`` table (per link and per joint) and an ``[encoder]`` table."""
    data = tomllib.loads((PACKAGE / "scenario" / "scenarios" / "paper.toml").read_text(encoding="utf-8"))
    data["plant"] = {"mass_scale": [1.3, 1.2, 1.1], "com_offset": [[0.01, 0.0, 0.0], [0.0, 0.02, 0.0], [0.0, 0.0, 0.0]],
                     "armature": 0.01, "friction_coulomb": [1.0, 0.5, 0.2], "torque_limit": 200.0, "delay": 1}
    data["encoder"] = {"resolution": 1e-4, "noise_std": [1e-5, 1e-5, 2e-5], "velocity": "difference",
                       "velocity_cutoff": 80.0}
    return fuzzing.dump_toml(data).encode("utf-8")


def _scenario_seeds() -> list[bytes]:
    return [*_files(PACKAGE / "scenario" / "scenarios", "*.toml"), _paper_with_robot((("dh", "arm.toml"),)),
            _paper_with_robot((("urdf", "arm.urdf"), ("ee_frame", "ee"))), _paper_with_plant()]


def _arm_files() -> dict[str, bytes]:
    return {"arm.toml": (PACKAGE / "model" / "presets" / "paper-3r.toml").read_bytes(),
            "arm.urdf": (REPO / "urdf" / "paper-3r.urdf").read_bytes()}


@functools.cache
def log_seed() -> bytes:
    """The ``log.npz`` of a 0.1 s run of the ``paper`` scenario, as ``rbfcontrol simulate`` writes it."""
    from rbfcontrol.app.outputs import write_log
    from rbfcontrol.scenario.scenario import Scenario
    from rbfcontrol.scenario.simulation import simulate

    result = simulate(Scenario.load("paper").with_overrides(duration_s=0.1))
    with tempfile.TemporaryDirectory() as tmp:
        return write_log(result, Path(tmp)).read_bytes()


def _simulate(path: Path) -> list[str]:
    return ["simulate", "--scenario", str(path), "--out", str(path.parent / "out"), "--no-figures", "--no-viewer",
            "--quiet"]


def _simulate_urdf(path: Path) -> list[str]:
    scenario = path.parent / "scenario.toml"
    scenario.write_bytes(_paper_with_robot((("urdf", path.name),)))
    return _simulate(scenario)


register(Reader("dh", "arm.toml", lambda: _files(PACKAGE / "model" / "presets", "*.toml"),
                lambda draw, data: fuzzing.toml_mutation(draw, data, self_name="arm.toml"), _read_dh, _toml_parses,
                cli=lambda path: ["urdf", str(path)], cli_always=True))
register(Reader("scenario", "mutant.toml", _scenario_seeds,
                lambda draw, data: fuzzing.toml_mutation(draw, data, self_name="mutant.toml",
                                                         names=("arm.toml", "arm.urdf"), extends=True),
                _read_scenario, _toml_parses, cli=_simulate, companions=_arm_files))
register(Reader("urdf", "arm.urdf", lambda: _files(REPO / "urdf", "*.urdf"), fuzzing.urdf_mutation, _read_urdf,
                _xml_parses, cli=_simulate_urdf))
register(Reader("_crash", "crash.bin", lambda: [b""], lambda _draw, data: data, _crash, lambda _path: True))
register(Reader("log", "log.npz", lambda: [log_seed()], fuzzing.npz_mutation, _read_log, _log_parses,
                cli=lambda path: ["view", str(path.parent), "--once"]))


def _read_model(path: Path) -> object:
    from rbfcontrol.control.learned_model import LearnedModel

    scenario = path.parent / "learned.toml"  # named as the scenario that warm-starts from it names it
    model = LearnedModel.load(path, source=f"{scenario}: controller.rbf.weights ({path})")
    model.check_fits("paper_3r", 3, "ee", source=f"{scenario}: controller.rbf.weights")  # the paper's arm
    return model


def _model_parses(path: Path) -> bool:
    from rbfcontrol import files
    from rbfcontrol.errors import InputError

    try:
        files.read_npz(path, error=InputError)
    except InputError:
        return False
    return True


def _model_companions() -> dict[str, bytes]:
    """A 10 ms scenario warm-started from the mutant, as a user's own scenario would name a model file."""
    return {"learned.toml": b'extends = "paper-learned"\n\n[controller.rbf]\nweights = "model.npz"\n\n'
                            b'[simulation]\nduration = 0.01\n'}


def _read_sweep_spec(path: Path) -> object:
    from rbfcontrol.sweep.spec import load_spec

    return load_spec(path)


def _sweep_seeds() -> list[bytes]:
    return _files(REPO / "examples", "*.toml")


@functools.cache
def _real_arm(name: str) -> tuple[bytes, str, dict[str, float], bytes]:
    """example-robot-data's URDF of ``name``, its end-effector frame and locked joints (as its built-in
    scenario has them), and that scenario with ``[robot] urdf = "arm.urdf"``."""
    from rbfcontrol.model.loaders import example_robot_data_urdf

    data = tomllib.loads((PACKAGE / "scenario" / "scenarios" / f"{name}-wall.toml").read_text(encoding="utf-8"))
    robot = data["robot"]
    locked = dict(robot.get("locked_joints", {}))
    data["robot"] = {"urdf": "arm.urdf", **{k: robot[k] for k in robot if k != "example_robot_data"}}
    return (example_robot_data_urdf(name).path.read_bytes(), str(robot["ee_frame"]), locked,
            fuzzing.dump_toml(data).encode("utf-8"))


def _read_real_urdf(path: Path) -> object:
    from rbfcontrol.model.robot import Robot

    arm = "panda" if b"panda" in path.read_bytes()[:4096] else "ur5"  # the seed it was mutated from
    _, ee_frame, locked, _ = _real_arm(arm)
    return Robot.from_urdf(path, ee_frame, locked_joints=locked)


def _simulate_real_urdf(path: Path) -> list[str]:
    arm = "panda" if b"panda" in path.read_bytes()[:4096] else "ur5"
    scenario = path.parent / "scenario.toml"
    scenario.write_bytes(_real_arm(arm)[3])
    return _simulate(scenario)


register(Reader("model", "model.npz", lambda: [(PACKAGE / "scenario" / "scenarios" / "excite-model.npz").read_bytes()],
                fuzzing.npz_mutation, _read_model, _model_parses,
                cli=lambda path: _simulate(path.parent / "learned.toml"), companions=_model_companions))
register(Reader("sweep", "spec.toml", _sweep_seeds,
                lambda draw, data: fuzzing.toml_mutation(draw, data, self_name="spec.toml"), _read_sweep_spec,
                _toml_parses, cli=lambda path: ["sweep", str(path), "--out", str(path.parent / "sweep-out")]))
register(Reader("real-urdf", "arm.urdf", lambda: [_real_arm("ur5")[0], _real_arm("panda")[0]],
                fuzzing.urdf_mutation, _read_real_urdf, _xml_parses, cli=_simulate_real_urdf))


# --- one case ---------------------------------------------------------------------------------------
def run_cli(argv: list[str]) -> dict[str, Any]:
    """``rbfcontrol.app.cli.main(argv)`` with its output captured: exit status, stdout head, stderr."""
    from rbfcontrol.app.cli import main

    out, err = io.StringIO(), io.StringIO()
    saved = os.dup(2)  # what compiled code writes on descriptor 2 reaches the user's terminal too: keep it
    with tempfile.TemporaryFile() as native, contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        os.dup2(native.fileno(), 2)
        try:
            status: object = main(argv)
        except SystemExit as exc:
            status = exc.code
        except BaseException:  # the property is that nothing gets here
            status = "raised"
            err.write(traceback.format_exc())
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            native.seek(0)
            err.write(native.read().decode("utf-8", errors="replace"))
    return {"argv": argv, "status": status, "stdout": out.getvalue()[:200], "stderr": err.getvalue()[-4000:]}


def run_case(name: str, data: bytes, cli: bool) -> dict[str, Any]:
    """Write the mutant ``data`` for reader ``name`` into a fresh folder and read it (and, with ``cli``,
    run its command line): the outcome as a plain dictionary."""
    from rbfcontrol.errors import RbfControlError

    reader = READERS[name]
    with tempfile.TemporaryDirectory(prefix="rbfcontrol-fuzz-") as tmp:
        folder = Path(tmp)
        for companion, blob in reader.companions().items():
            (folder / companion).write_bytes(blob)
        path = folder / reader.filename
        path.write_bytes(data)
        outcome: dict[str, Any] = {"past_format": reader.parses(path)}
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                reader.read(path)
                outcome["status"] = "ok"
            except RbfControlError as err:
                outcome.update(status="own", type=type(err).__name__, message=str(err))
            except Exception as err:
                outcome.update(status="foreign", type=type(err).__name__, message=str(err)[:2000],
                               traceback=traceback.format_exc()[-6000:])
        outcome["warnings"] = [(w.category.__name__, str(w.message)[:300]) for w in caught]
        if cli and reader.cli is not None and (reader.cli_always or outcome["status"] == "own"):
            outcome["cli"] = run_cli(reader.cli(path))
    return outcome


def problems(reader: Reader, outcome: dict[str, Any]) -> list[str]:
    """What in ``outcome`` breaks the property (empty: it holds)."""
    found = []
    status = outcome["status"]
    if status in ("foreign", "crash", "hang"):
        what = f"{outcome.get('type', '')} {outcome.get('message', '')}".strip()
        found.append(f"{status}: {what}\n{outcome.get('traceback', '')}")
    for category, message in outcome.get("warnings", []):
        if category == "RuntimeWarning":  # numpy's overflow, invalid value, division by zero
            found.append(f"numerical warning while reading: {message}")
    cli = outcome.get("cli")
    if cli is not None:
        lines = [line for line in cli["stderr"].splitlines() if line.strip()]
        errors = [line for line in lines if line.startswith("rbfcontrol: error: ")]
        others = [line for line in lines if not line.startswith(("rbfcontrol: error: ", "rbfcontrol: warning: "))]
        # a reader that goes further than its command (DH table -> Robot) may refuse what the command accepts
        want = cli["status"] if reader.cli_always and status == "own" and cli["status"] == 0 else \
            2 if status == "own" else 0
        if cli["status"] != want or "Traceback" in cli["stderr"] or others or len(errors) != (want == 2):
            found.append(f"command line {cli['argv']} exited {cli['status']!r} (want {want}) with stderr:\n"
                         f"{cli['stderr']}")
        elif want == 2 and reader.name != "urdf" and errors[-1] != f"rbfcontrol: error: {outcome['message']}":
            found.append(f"command line said {errors[-1]!r}, the reader {outcome['message']!r}")
        elif want == 2 and lines[-1] != errors[0]:
            found.append(f"command line's error is not its last line:\n{cli['stderr']}")
    return found


# --- the worker -------------------------------------------------------------------------------------
class Worker:
    """One child process (``python tests/fuzz_harness.py --worker``) that runs :func:`run_case`; when it
    dies (a segfault in compiled code) or hangs, the case is reported as a crash or a hang and the next
    case starts a new process."""

    def __init__(self, timeout_s: float = READ_TIMEOUT_S) -> None:
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen[bytes] | None = None
        self.starts = 0
        self._log = tempfile.TemporaryFile()
        self._cwd = tempfile.TemporaryDirectory(prefix="rbfcontrol-fuzz-worker-")

    def _start(self) -> subprocess.Popen[bytes]:
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker"], bufsize=0,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log,
                                     cwd=self._cwd.name)
        self.starts += 1
        return self.proc

    def _read(self, proc: subprocess.Popen[bytes], count: int, deadline: float) -> bytes:
        assert proc.stdout is not None
        chunks, need = [], count
        while need:
            if not select.select([proc.stdout], [], [], max(deadline - time.monotonic(), 0.0))[0]:
                raise TimeoutError
            chunk = os.read(proc.stdout.fileno(), need)
            if not chunk:
                raise EOFError
            chunks.append(chunk)
            need -= len(chunk)
        return b"".join(chunks)

    def run(self, name: str, data: bytes, cli: bool) -> dict[str, Any]:
        proc = self.proc if self.proc is not None and self.proc.poll() is None else self._start()
        assert proc.stdin is not None
        message = pickle.dumps((name, data, cli))
        deadline = time.monotonic() + self.timeout_s
        try:
            proc.stdin.write(_FRAME.pack(len(message)) + message)
            reply = self._read(proc, self._read_size(proc, deadline), deadline)
            return pickle.loads(reply)
        except TimeoutError:
            self.close()
            return {"status": "hang", "message": f"no answer within {self.timeout_s:g} s", "past_format": False}
        except (BrokenPipeError, EOFError):
            code = proc.wait()
            self.proc = None
            died = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
            return {"status": "crash", "message": f"the worker died ({died})", "traceback": self._log_tail(),
                    "past_format": False}

    def _read_size(self, proc: subprocess.Popen[bytes], deadline: float) -> int:
        return int(_FRAME.unpack(self._read(proc, _FRAME.size, deadline))[0])

    def _log_tail(self) -> str:
        self._log.seek(0)
        return self._log.read().decode("utf-8", errors="replace")[-3000:]

    def close(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None


def _worker_main() -> None:
    """The worker's loop: read a framed pickled (reader, bytes, cli), answer with the outcome."""
    replies = os.fdopen(os.dup(1), "wb", buffering=0)
    os.dup2(2, 1)  # whatever the readers print goes to the log, not into the replies
    requests = sys.stdin.buffer
    while header := requests.read(_FRAME.size):
        (size,) = _FRAME.unpack(header)
        name, data, cli = pickle.loads(requests.read(size))
        reply = pickle.dumps(run_case(name, data, cli))
        replies.write(_FRAME.pack(len(reply)) + reply)


# --- the property over many mutants -----------------------------------------------------------------
@dataclass
class Stats:
    """Counts of one reader's fuzz run."""

    reader: str
    count: int = 0
    past_format: int = 0
    accepted: int = 0
    refused: int = 0
    cli_runs: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)  # (saved file, what broke)

    @property
    def past_format_share(self) -> float:
        return self.past_format / max(self.count, 1)

    def summary(self) -> str:
        return (f"{self.reader}: {self.count} mutants, {self.past_format_share:.0%} past the file format, "
                f"{self.accepted} accepted, {self.refused} refused with our error, {self.cli_runs} through the "
                f"command line, {len(self.failures)} failures")


def save_failure(name: str, data: bytes, found: list[str], *, last: bool = False) -> Path:
    """Keep a failing mutant in :data:`FOUND` (with what broke beside it); return its path. With ``last``
    it overwrites ``<reader>-failing``: Hypothesis replays the shrunk example last, so that one stays."""
    FOUND.mkdir(parents=True, exist_ok=True)
    suffix = "".join(Path(READERS[name].filename).suffixes)
    path = FOUND / f"{name}-{'failing' if last else hashlib.sha1(data).hexdigest()[:12]}{suffix}"
    path.write_bytes(data)
    path.with_name(path.name + ".txt").write_text("\n\n".join(found), encoding="utf-8")
    return path


def check_mutant(worker: Worker, name: str, data: bytes, stats: Stats, *, strict: bool = True) -> dict[str, Any]:
    """Run one mutant, count it, and (``strict``) fail with the saved input if it breaks the property."""
    reader = READERS[name]
    cli = zlib.crc32(data) % CLI_EVERY == 0
    outcome = worker.run(name, data, cli) if reader.isolated else run_case(name, data, cli)
    stats.count += 1
    stats.past_format += bool(outcome.get("past_format"))
    stats.accepted += outcome["status"] == "ok"
    stats.refused += outcome["status"] == "own"
    stats.cli_runs += "cli" in outcome
    found = problems(reader, outcome)
    if found:
        saved = save_failure(name, data, found, last=strict)
        stats.failures.append((str(saved), found[0].splitlines()[0]))
        if strict:
            raise AssertionError(f"{name} mutant saved in {saved}:\n" + "\n".join(found))
    return outcome


def fuzz(worker: Worker, name: str, examples: int, *, seed_value: int | None = None, strict: bool = True) -> Stats:
    """The property over ``examples`` mutants of reader ``name`` (Hypothesis, a fixed seed: repeatable)."""
    reader = READERS[name]
    stats = Stats(name)

    @seed(zlib.crc32(name.encode()) if seed_value is None else seed_value)
    @settings(max_examples=examples, deadline=None, database=None, suppress_health_check=list(HealthCheck),
              verbosity=Verbosity.quiet)  # the failing input is saved, not printed
    @given(fuzzing.mutants(reader.seeds(), reader.structured))
    def prop(data: bytes) -> None:
        check_mutant(worker, name, data, stats, strict=strict)

    prop()
    return stats


@dataclass(frozen=True)
class Case:
    """A failing input the fuzzer found, kept in ``tests/fuzz_cases/`` (listed in ``cases.toml``)."""

    reader: str
    file: str  # relative to tests/fuzz_cases/
    broke: str  # what it broke
    fixed: str  # what was fixed, where
    message: str  # regular expression: the error it now gets

    @property
    def path(self) -> Path:
        return CASES / self.file


def regression_cases(name: str | None = None) -> list[Case]:
    """The committed failing examples (of reader ``name``), from ``tests/fuzz_cases/cases.toml``."""
    listed = tomllib.loads((CASES / "cases.toml").read_text(encoding="utf-8"))["case"]
    return [Case(**entry) for entry in listed if name is None or entry["reader"] == name]


def unlisted_case_files(name: str) -> list[str]:
    """Files in ``tests/fuzz_cases/<name>/`` that ``cases.toml`` does not list (each must be listed)."""
    listed = {case.file for case in regression_cases(name)}
    return sorted(f"{name}/{p.name}" for p in (CASES / name).glob("*") if f"{name}/{p.name}" not in listed)


def replay(worker: Worker, name: str, data: bytes) -> dict[str, Any]:
    """Run one input of reader ``name`` through the reader and its command line; fail if the property breaks."""
    reader = READERS[name]
    outcome = worker.run(name, data, True) if reader.isolated else run_case(name, data, True)
    found = problems(reader, outcome)
    assert not found, "\n".join(found)
    return outcome


def check_property(worker: Worker, name: str, examples: int) -> Stats:
    """The property over ``examples`` mutants of reader ``name``, and what makes the run meaningful: every
    mutant run, some through the command line, some accepted and some refused, and at least
    :data:`MIN_PAST_FORMAT_SHARE` of them past the file format (each ``tests/test_fuzz_<reader>.py`` asks)."""
    stats = fuzz(worker, name, examples)
    assert stats.count >= examples and stats.cli_runs > 0, stats.summary()
    assert stats.accepted > 0 and stats.refused > 0, stats.summary()
    assert stats.past_format_share >= MIN_PAST_FORMAT_SHARE, stats.summary()
    return stats


def check_case(worker: Worker, case: Case) -> None:
    """A kept failing input of ``case.reader``: now read (an empty message), or refused with its message."""
    outcome = replay(worker, case.reader, case.path.read_bytes())
    if not case.message:  # listed as read
        assert outcome["status"] == "ok", (case.broke, outcome)
    else:
        assert outcome["status"] == "own" and re.search(case.message, outcome["message"]), (case.broke, outcome)


if __name__ == "__main__" and sys.argv[1:] == ["--worker"]:
    _worker_main()
