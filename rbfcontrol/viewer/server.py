"""The live viewer's meshcat server, in a child process listening on 127.0.0.1 only, and its client.

meshcat's own server (``meshcat-server``, its ``ZMQWebSocketBridge``) would serve its web page on all
interfaces (``0.0.0.0:7000``). Here it is started by :class:`Server` instead, as
``python -m rbfcontrol.viewer serve [--port N] [--parent PID]`` (:func:`main`), with its ZMQ socket and
its web server both bound to ``BIND_HOST = 127.0.0.1`` only, on free ports (or the web port asked for).
Beside meshcat's page (``/static/``) it serves the live page with the run's caption at ``/rbfcontrol/``
(:mod:`.live_page`). It prints its two addresses (``zmq_url=...``, ``web_url=...``), which the parent reads within
``SERVER_START_TIMEOUT_S`` (30 s). It is stopped by :meth:`Server.stop` (SIGTERM, then SIGKILL after
3 s), at interpreter exit, and by itself within half a second when the process that started it dies.
:class:`Client` requests time out after ``ZMQ_TIMEOUT_MS`` (10 s) instead of hanging on a dead server.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import os
import select
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Sequence
from typing import Any

from ..errors import ViewerError
from .live_page import PAGE_ROUTE, live_page

with warnings.catch_warnings():  # meshcat's server module imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import zmq
    from meshcat.visualizer import ViewerWindow

BIND_HOST = "127.0.0.1"  #: the only address the live viewer's servers listen on
SERVER_START_TIMEOUT_S = 30.0  #: [s] for the server process to report its addresses
ZMQ_TIMEOUT_MS = 10_000  #: [ms] for one request to the server


class Server:
    """meshcat's ZMQ/websocket bridge in a child process, listening on ``BIND_HOST`` only."""

    def __init__(self, port: int = 0) -> None:
        self._log = tempfile.TemporaryFile()
        cmd = [sys.executable, "-m", "rbfcontrol.viewer", "serve", "--port", str(port), "--parent", str(os.getpid())]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._log)
        atexit.register(self.stop)
        try:
            lines = _read_lines(self.proc, 2, SERVER_START_TIMEOUT_S)
            values = dict(line.split("=", 1) for line in lines if "=" in line)
            self.zmq_url, self.web_url = values["zmq_url"], values["web_url"]
        except (ViewerError, KeyError) as err:
            self._log.seek(0)
            tail = self._log.read().decode(errors="replace").strip().splitlines()[-1:]
            self.stop()
            raise ViewerError(f"the meshcat server did not start ({'; '.join(tail) or err})") from err

    @property
    def page_url(self) -> str:
        """The live page, with the run's caption (:mod:`.live_page`); ``web_url`` is meshcat's own."""
        return self.web_url.replace("/static/", PAGE_ROUTE)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        """Stop the server process (SIGTERM, then SIGKILL after 3 s) and reap it."""
        atexit.unregister(self.stop)
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=3.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self._log.close()


def _read_lines(proc: subprocess.Popen[bytes], count: int, timeout_s: float) -> list[str]:
    """The first ``count`` lines of ``proc``'s standard output, waiting at most ``timeout_s`` [s]."""
    if proc.stdout is None:
        raise ViewerError("no standard output to read")
    fd, buf = proc.stdout.fileno(), b""
    deadline = time.monotonic() + timeout_s
    while buf.count(b"\n") < count:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise ViewerError(f"no answer in {timeout_s:g} s")
        ready, _, _ = select.select([fd], [], [], remaining)
        if ready:
            chunk = os.read(fd, 4096)
            if not chunk:
                raise ViewerError(f"it exited with status {proc.wait()}")
            buf += chunk
    return buf.decode().splitlines()[:count]


class Client(ViewerWindow):
    """meshcat's viewer window talking to our server, with timeouts instead of blocking forever."""

    def __init__(self, zmq_url: str, web_url: str) -> None:  # not super(): it would start its own server
        self.server_proc, self.zmq_url, self.web_url = None, zmq_url, web_url
        self.connect_zmq()

    def connect_zmq(self) -> None:
        self.zmq_socket = self.context.socket(zmq.REQ)
        for option, value in ((zmq.RCVTIMEO, ZMQ_TIMEOUT_MS), (zmq.SNDTIMEO, ZMQ_TIMEOUT_MS), (zmq.LINGER, 0)):
            self.zmq_socket.setsockopt(option, value)
        self.zmq_socket.connect(self.zmq_url)

    def send(self, command: Any) -> None:
        try:
            super().send(command)
        except zmq.ZMQError as err:
            raise ViewerError(f"the meshcat server at {self.zmq_url} does not answer ({err})") from err

    def close(self) -> None:
        self.zmq_socket.close(linger=0)


def _serve(argv: Sequence[str]) -> int:
    """Run meshcat's bridge with both sockets on BIND_HOST; print its URLs; exit with the parent."""
    parser = argparse.ArgumentParser(prog="python -m rbfcontrol.viewer serve")
    parser.add_argument("--port", type=int, default=0, help="web server port (0: a free one)")
    parser.add_argument("--parent", type=int, default=0, help="stop when this process is gone")
    args = parser.parse_args(argv)

    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import tornado.web
    from meshcat.servers.tree import SceneTree
    from meshcat.servers.zmqserver import ZMQWebSocketBridge
    from zmq.eventloop.zmqstream import ZMQStream

    class LoopbackBridge(ZMQWebSocketBridge):
        def __init__(self, port: int) -> None:  # the parent's __init__ listens on all interfaces
            self.host, self.tree = BIND_HOST, SceneTree()
            self.websocket_pool: set[Any] = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket = self.context.socket(zmq.REP)
            zmq_port = self.zmq_socket.bind_to_random_port(f"tcp://{BIND_HOST}")
            self.zmq_url = f"tcp://{BIND_HOST}:{zmq_port}"
            self.zmq_stream = ZMQStream(self.zmq_socket)
            self.zmq_stream.on_recv(self.handle_zmq)
            sockets = tornado.netutil.bind_sockets(port, address=BIND_HOST)
            tornado.httpserver.HTTPServer(self.app).add_sockets(sockets)
            self.fileserver_port = sockets[0].getsockname()[1]
            self.web_url = f"http://{BIND_HOST}:{self.fileserver_port}/static/"

        def make_app(self) -> Any:  # meshcat's routes, and our page with the caption
            app = super().make_app()
            app.add_handlers(r".*", [(PAGE_ROUTE, LivePageHandler)])
            return app

    class LivePageHandler(tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.set_header("Cache-Control", "no-store")
            self.write(live_page())

    try:
        bridge = LoopbackBridge(args.port)
    except OSError as err:
        print(f"cannot listen on {BIND_HOST}:{args.port}: {err.strerror}", file=sys.stderr)
        return 1
    print(f"zmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}", flush=True)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)  # nobody reads our standard output any more
    if args.parent:
        def watch() -> None:
            if os.getppid() != args.parent:
                bridge.ioloop.stop()

        tornado.ioloop.PeriodicCallback(watch, 500).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


def main(argv: Sequence[str]) -> int:
    """``python -m rbfcontrol.viewer serve ...`` (``__main__``): the exit status."""
    if argv[:1] == ["serve"]:
        return _serve(argv[1:])
    print("usage: python -m rbfcontrol.viewer serve [--port N] [--parent PID]", file=sys.stderr)
    return 2

