"""For tests that send Ctrl-C (SIGINT) to a child process."""

from __future__ import annotations

import signal


def default_sigint() -> None:
    """In the child before exec (``preexec_fn``): SIGINT's default action, which makes Python install its
    KeyboardInterrupt handler. A child of a shell's background job (``cmd &`` without job control, ``nohup``)
    would otherwise inherit SIGINT ignored, and a Ctrl-C test would wait for an exit that never comes."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
