"""Planning in a forked child beside numba's start (:mod:`rbfcontrol.sim.overlap`): the child's plan is the
one this process computes, bit for bit; a plan that fails in the child fails here with the same message; a
daemonic process plans itself; with the compiled library (nothing to overlap) the process plans itself. The
cases of ``build`` run in a fresh interpreter, where the kernels are not loaded yet (the only case in which it
forks), with numba's just-in-time kernels (``$RBFCONTROL_KERNELS=jit``) unless a test says otherwise. Where
helpers may not be forked (off Linux, one core) there is nothing to test."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from scenario_text import edited, scenario_text

TIMEOUT_S = 300.0
pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux") or len(os.sched_getaffinity(0)) < 2,
                                reason="helpers are forked only on Linux with 2 cores or more")


#: In a fresh interpreter (pytest's own process may run threads, and then nothing is forked): a child's plan
#: against this process's, array by array; a child that raises, and one that returns a value.
FORKED = """\
import sys
import numpy as np
from rbfcontrol.errors import UnreachableTrajectoryError
from rbfcontrol.scenario.build import make_robot, plan_run
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim.overlap import Forked

sc = Scenario.load("paper").with_overrides(duration_s=2.0)
robot = make_robot(sc)
with Forked(lambda: plan_run(sc, robot), 300.0) as aside:
    answer = aside.result()
here = plan_run(sc, robot)
names = ("q0_rad", "dq0_rad_s", "x_d0_m", "dx_d0_m_s", "q_path_rad", "dq_path_rad_s")
print("plan", answer is not None and all(np.array_equal(getattr(answer[0], n), getattr(here, n)) for n in names))


def failing():
    raise UnreachableTrajectoryError("at t = 0.00 s no joint configuration reaches the start point", time_s=0.0)


with Forked(failing, 300.0) as aside:
    print("raises", aside.result())
with Forked(lambda: {"value": np.arange(3.0)}, 300.0) as aside:
    answer = aside.result()
print("value", answer is not None and answer[0]["value"].tolist() == [0.0, 1.0, 2.0])
"""


def test_a_forked_plan_is_the_plan_computed_here_and_a_child_that_raises_gives_no_answer() -> None:
    proc = subprocess.run([sys.executable, "-c", FORKED], capture_output=True, text=True, timeout=TIMEOUT_S)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    # the plan bit for bit; a child that raises: no answer (the caller plans, and raises, itself); a value
    assert proc.stdout.splitlines() == ["plan True", "raises None", "value True"]


FIRST_RUN = """\
import sys
import multiprocessing
from rbfcontrol.scenario.build import build
from rbfcontrol.scenario.scenario import Scenario
from rbfcontrol.sim import overlap

if sys.argv[2] == "daemon":
    multiprocessing.current_process().daemon = True
answers = []  # per build: None (no child), or whether the child's answer was a plan
original = overlap.Forked.result
def recorded(self):
    forked = self._proc is not None
    answer = original(self)
    answers.append(None if not forked else answer is not None)
    return answer
overlap.Forked.result = recorded
sc = Scenario.load(sys.argv[1])
try:
    parts = build(sc)
except Exception as err:
    print("error", type(err).__name__, str(err).splitlines()[0])
else:
    print("q0", *parts.plan.q0_rad.tolist(), "path", float(parts.plan.q_path_rad.sum()))
build(sc) if sys.argv[1] == "paper" else None  # the second build: kernels loaded, nothing forked
print("children", *answers)
"""


def _first_run(scenario: str, mode: str, kernels: str = "jit") -> list[str]:
    proc = subprocess.run([sys.executable, "-c", FIRST_RUN, scenario, mode], capture_output=True, text=True,
                          timeout=TIMEOUT_S, env={**os.environ, "RBFCONTROL_KERNELS": kernels})
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr  # nothing from a child either
    return proc.stdout.splitlines()


def test_the_first_build_of_a_process_plans_in_a_child_and_gets_the_same_plan_as_a_daemon_planning_itself() -> None:
    forked, daemon = _first_run("paper", "normal"), _first_run("paper", "daemon")
    assert forked[-1] == "children True"  # the first build's child answered with a plan; the second forked none
    assert daemon[-1] == "children None"  # a daemonic process may not have children: it plans itself
    assert forked[0] == daemon[0] and forked[0].startswith("q0 ")


def test_with_the_compiled_library_the_first_build_plans_here_and_gets_the_same_plan() -> None:
    here, forked = _first_run("paper", "normal", kernels="aot"), _first_run("paper", "normal")
    assert here[-1] == "children"  # the library loads in a millisecond: neither build forks a child
    assert here[0] == forked[0]


def test_an_unreachable_scenario_planned_in_a_child_fails_with_the_message_planning_here_gives(
        tmp_path: Path) -> None:
    path = tmp_path / "rising.toml"
    path.write_text(edited(scenario_text("paper"), "z_rate = ", "z_rate = 0.3  #"))  # rises out of reach
    forked, daemon = _first_run(str(path), "normal"), _first_run(str(path), "daemon")
    assert forked[0].startswith("error UnreachableTrajectoryError at t = ") and "out of reach" in forked[0]
    assert forked == [forked[0], "children False"] and daemon == [forked[0], "children None"]
