"""Pacing a stream of frames to the wall clock: a frame of simulated time t [s] is shown at
``start + t / speed`` seconds of wall time, ``start`` being when the first frame was shown.

:class:`Pacer` takes its clock and its sleep as arguments, so that what it does can be tested without
waiting (an injected clock that the injected sleep advances). A stream that falls behind (a simulation
slower than ``speed`` × real time) is shown as fast as it comes, never faster than paced.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable


class Pacer:
    """Hold frames to ``speed`` simulated seconds per second of wall time (1: real time).

    Args:
        speed: simulated seconds per wall-clock second, > 0.
        clock: the wall clock [s] (default ``time.monotonic``).
        sleep: waits the given seconds (default ``time.sleep``).
    """

    def __init__(self, speed: float = 1.0, *, clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep) -> None:
        if not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"speed must be a finite number > 0, got {speed!r}")
        self.speed, self.clock, self.sleep = float(speed), clock, sleep
        self._origin: float | None = None  # wall time [s] at which the simulated time 0 is (or was) shown

    def wait(self, t_s: float) -> float:
        """Wait until the frame at simulated time ``t_s`` [s] is due; return the seconds waited."""
        now = self.clock()
        if self._origin is None:
            self._origin = now - t_s / self.speed
        delay = self._origin + t_s / self.speed - now
        if delay <= 0.0:
            return 0.0
        self.sleep(delay)
        return delay

    def restart(self) -> None:
        """Forget the origin: the next frame is shown at once and the ones after it paced from there."""
        self._origin = None
