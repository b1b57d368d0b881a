"""What stops a run: a diverging state, a runaway weight, Ctrl-C.

:class:`InterruptFlag` turns Ctrl-C into a flag the loop reads between steps; :func:`guard` checks each
step's state and command; :class:`Diverged` is what both raise for the loop to stop on.
"""

from __future__ import annotations

import math
import signal
import threading
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
#: A run stops when the joint rates' norm exceeds this [rad/s], the tracking error exceeds MAX_ERROR_M
#: [m] or the adaptive weights' norm exceeds MAX_WEIGHT_NORM [-] (a drifting or diverging adaptive law).
MAX_JOINT_RATE_RAD_S = 100.0
MAX_ERROR_M = 1.0
MAX_WEIGHT_NORM = 1.0e6


class Diverged(Exception):
    """The run diverged (its message says how)."""


class InterruptFlag:
    """Ctrl-C (SIGINT) during the loop sets a flag that the loop reads between steps, instead of raising
    KeyboardInterrupt wherever the signal lands: inside a compiled kernel's call back into Python that
    would surface as a SystemError with a half-written step. Off the main thread (where signal handlers
    cannot be set) Ctrl-C raises KeyboardInterrupt as usual."""

    def __init__(self) -> None:
        self.raised = False
        self._previous: Any = None

    def _handler(self, signum: int, frame: Any) -> None:
        self.raised = True

    def __enter__(self) -> InterruptFlag:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


def guard(q: FloatArray, dq: FloatArray, x: FloatArray, x_d: FloatArray, f_x: FloatArray) -> None:
    """Stop on a non-finite or runaway state or command, naming the quantity. One cheap test per
    step (NaN fails every comparison); the diagnosis only when it fails."""
    err = x_d - x
    if (dq.dot(dq) < MAX_JOINT_RATE_RAD_S**2 and err.dot(err) < MAX_ERROR_M**2
            and math.isfinite(q.dot(q) + f_x.dot(f_x))):
        return
    for name, value in (("joint angles q", q), ("joint rates dq", dq), ("command F_x", f_x),
                        ("impedance trajectory x_d", x_d)):
        if not np.all(np.isfinite(value)):
            raise Diverged(f"{name} became non-finite")
    if not dq.dot(dq) < MAX_JOINT_RATE_RAD_S**2:
        raise Diverged(f"the joint rates' norm |dq| exceeded {MAX_JOINT_RATE_RAD_S:g} rad/s "
                        f"(dq = {np.round(dq, 2).tolist()} rad/s)")
    raise Diverged(f"the tracking error |x_d - x| = {np.linalg.norm(err):.3g} m exceeded {MAX_ERROR_M:g} m")
