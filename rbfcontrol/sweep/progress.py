"""The sweep's progress bar (tqdm, on stderr): runs done of the total, how many failed, the elapsed and the
estimated remaining time. A resumed sweep starts from the rows it already has."""

from __future__ import annotations

import sys
from typing import Any

from .journal import Row


def failed(row: Row) -> bool:
    """A run that did not complete, or (in a search) broke a constraint."""
    return row.status != "ok" or row.feasible is False


class Progress:
    """``update(row)`` per finished run; ``close()`` at the end. ``enabled = False``: prints nothing."""

    def __init__(self, total: int, *, done: int = 0, failed_before: int = 0, enabled: bool = True) -> None:
        self.failed = failed_before
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc="sweep", unit="run", file=sys.stderr, leave=False,
                            dynamic_ncols=True,
                            bar_format="{desc}: {n}/{total} runs{postfix} |{bar}| [{elapsed} elapsed, "
                                       "{remaining} left]")  # tqdm puts ", " before the postfix
            self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"{self.failed} failed", refresh=False)

    def update(self, row: Row) -> None:
        self.failed += failed(row)
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def refresh(self) -> None:
        """Redraw (the elapsed time moves while the runs do)."""
        if self.bar is not None:
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
