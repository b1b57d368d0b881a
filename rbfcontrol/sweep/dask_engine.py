"""The Dask engine (``dask.distributed``): an existing cluster (``--scheduler ADDRESS``: the same command,
many machines) or a local cluster of N worker processes (``--dask-local N``).

A local cluster listens on 127.0.0.1 only (scheduler, nannies, workers) and has no dashboard (the
scheduler's HTTP server, which Dask always starts, serves only its health and metrics routes, on a free
port of 127.0.0.1). Each worker
runs one run at a time (one thread). Dask reschedules the runs of a worker that dies; a run that has killed
:data:`ALLOWED_FAILURES` workers comes back as a ``failed`` row. The workers of an existing cluster need
rbfcontrol installed (the runs travel as pickled scenarios; a scenario's ``dh``/``urdf`` files must exist
at the same paths on the workers).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Collection, Iterator
from typing import Any

from ..errors import InputError, RbfControlError
from .engines import LOST, WorkerLost
from .groups import RunGroup, execute
from .journal import Row
from .runner import Writer, lost_row

#: How long to wait for a scheduler to answer [s] before saying so (a hang is never the answer).
SCHEDULER_TIMEOUT_S = 10.0
#: Workers a run may kill before it is a failed row (Dask's ``distributed.scheduler.allowed-failures``).
ALLOWED_FAILURES = 3
#: How often the count of the cluster's worker threads is asked again [s] (workers may join or leave).
SLOTS_REFRESH_S = 5.0
LOCALHOST = "127.0.0.1"


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise RbfControlError(f"the Dask engine needs dask.distributed ({err}): pip install 'rbfcontrol[sweep]'") \
            from err
    return distributed


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Dask's own log lines (connection retries, a closing cluster) stay off the user's terminal."""
    loggers = [logging.getLogger(name) for name in ("distributed", "tornado", "asyncio")]
    levels = [log.level for log in loggers]
    for log in loggers:
        log.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for log, level in zip(loggers, levels, strict=True):
            log.setLevel(level)


class DaskEngine:
    """Runs on a Dask cluster: ``scheduler`` (an address) or ``local_workers`` (a local cluster)."""

    def __init__(self, *, scheduler: str | None = None, local_workers: int | None = None,
                 writer: Writer | None = None, timeout_s: float = SCHEDULER_TIMEOUT_S) -> None:
        if (scheduler is None) == (local_workers is None):
            raise ValueError("give scheduler or local_workers")
        distributed = _distributed()
        self.writer = writer
        self.cluster: Any = None
        self._slots, self._slots_at = 1, -float("inf")
        import dask  # present with distributed

        with _quiet_dask(), dask.config.set({"distributed.scheduler.allowed-failures": ALLOWED_FAILURES}):
            if scheduler is not None:
                self.client = self._connect(distributed, scheduler, timeout_s)
            else:
                self.cluster = distributed.LocalCluster(
                    n_workers=local_workers, threads_per_worker=1, processes=True, host=LOCALHOST,
                    dashboard_address=None, worker_dashboard_address=None, silence_logs=logging.CRITICAL,
                    # the scheduler's HTTP server (health and metrics routes; no dashboard) on a free port
                    scheduler_kwargs={"dashboard": False, "dashboard_address": f"{LOCALHOST}:0"})
                self.client = distributed.Client(self.cluster, timeout=timeout_s)
        self.address = self.client.scheduler.address

    @staticmethod
    def _connect(distributed: Any, address: str, timeout_s: float) -> Any:
        source = f"--scheduler {address}"
        try:
            return distributed.Client(address, timeout=timeout_s)
        except (OSError, TimeoutError) as err:
            raise InputError(f"no Dask scheduler answered within {timeout_s:g} s ({type(err).__name__})",
                             source=source) from err
        except ValueError as err:  # a malformed address
            raise InputError(f"not a scheduler address, e.g. tcp://HOST:8786 ({err})", source=source) from err

    @property
    def slots(self) -> int:
        now = time.monotonic()
        if now - self._slots_at > SLOTS_REFRESH_S:
            self._slots, self._slots_at = max(1, sum(self.client.nthreads().values())), now
        return self._slots

    def submit(self, group: RunGroup) -> Any:
        return self.client.submit(execute, group, self.writer, pure=False)

    def wait(self, handles: Collection[Any], timeout_s: float) -> set[Any]:
        distributed = _distributed()
        try:
            done, _ = distributed.wait(list(handles), timeout=timeout_s, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return set()
        return set(done)

    def rows(self, handle: Any) -> list[Row]:
        from distributed import KilledWorker

        try:
            return list(handle.result())
        except KilledWorker as err:  # Dask has rerun it already: it is not rerun again
            raise WorkerLost(f"{LOST} {ALLOWED_FAILURES} times", retry=False) from err

    def run_alone(self, group: RunGroup) -> list[Row]:
        try:
            return self.rows(self.submit(group))
        except WorkerLost as err:
            return [lost_row(task, str(err)) for task in group.tasks]

    def close(self, *, cancel: bool = False) -> None:
        with _quiet_dask():
            self.client.close()
            if self.cluster is not None:
                self.cluster.close()
