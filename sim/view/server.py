"""The live Meshcat server, on 127.0.0.1 only: start, reuse and stop it."""

from __future__ import annotations

import atexit
import contextlib
import io
import os
import sys
import time
from pathlib import Path
from typing import Any

import meshcat
import zmq

__all__ = [
    "close_live",
    "close_server",
    "live_visualizer",
    "start_server",
]

_SERVER_TIMEOUT_MS = 15000  # a live server that takes longer to answer a command is gone

_LIVE: meshcat.Visualizer | None = None

# meshcat's server (meshcat.servers.zmqserver) binds ZeroMQ to 127.0.0.1 but its web server
# (tornado's Application.listen without an address) to every interface; this runs it with the
# web server on 127.0.0.1 too. Its stdin is a pipe from this process: the pipe closes when this
# process ends, however it ends (exit, SIGTERM, SIGKILL, a crash), and the server then exits
# instead of staying behind as an orphan holding the ports.
_SERVER_SCRIPT = """
import os
import sys
import threading
def _exit_with_parent():
    sys.stdin.buffer.read()  # returns at end of file: the process that started us has ended
    os._exit(0)
threading.Thread(target=_exit_with_parent, daemon=True).start()
import tornado.web
_listen = tornado.web.Application.listen
def _loopback_listen(self, port, address=None, **kwargs):
    return _listen(self, port, "127.0.0.1", **kwargs)
tornado.web.Application.listen = _loopback_listen
from meshcat.servers import zmqserver
sys.argv = ["meshcat-server"]
zmqserver.main()
"""


def start_server(timeout: float = 30.0) -> meshcat.Visualizer:
    """Start a Meshcat server on 127.0.0.1 only and return a visualizer connected to it.

    The server is a subprocess (meshcat's ``meshcat.servers.zmqserver``, with its web server
    bound to 127.0.0.1 instead of every interface): ZeroMQ on tcp://127.0.0.1:6000 or the next
    free port, the page on http://127.0.0.1:7000/static/ or the next free port. Stop it with
    :func:`close_server` (:func:`close_live` for the shared one); it is killed at exit too,
    and it ends by itself when this process ends in any other way (its stdin pipe closes).
    """
    import select
    import subprocess
    import tempfile

    stderr = tempfile.TemporaryFile()
    env = dict(os.environ)
    meshcat_root = str(Path(meshcat.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (meshcat_root, env.get("PYTHONPATH")) if p)
    proc = subprocess.Popen(
        [sys.executable, "-u", "-c", _SERVER_SCRIPT],
        bufsize=0,  # unbuffered: select() then sees every line that readline() has not read
        stdin=subprocess.PIPE,  # held open until this process ends: see _SERVER_SCRIPT
        stdout=subprocess.PIPE,
        stderr=stderr,
        env=env,
        start_new_session=True,  # not stopped by a Ctrl-C meant for the caller
    )
    atexit.register(_kill, proc)
    urls: dict[str, str] = {}
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while len(urls) < 2:
        remaining = deadline - time.monotonic()
        ready = (
            select.select([proc.stdout], [], [], max(remaining, 0.0))[0] if remaining > 0 else []
        )
        line = proc.stdout.readline().decode("utf-8", "replace").strip() if ready else ""
        if "=" in line and line.split("=", 1)[0] in ("zmq_url", "web_url"):
            key, value = line.split("=", 1)
            urls[key] = value
        elif not ready or (not line and proc.poll() is not None):
            _kill(proc)
            stderr.seek(0)
            message = stderr.read().decode("utf-8", "replace")[-2000:]
            raise RuntimeError(
                "the Meshcat server did not start"
                + (" in time" if not ready else f" (exit code {proc.returncode})")
                + (f":\n{message}" if message else "")
            )
    stderr.close()
    if not (
        urls["zmq_url"].startswith("tcp://127.0.0.1:")
        and urls["web_url"].startswith("http://127.0.0.1:")
    ):
        _kill(proc)
        raise RuntimeError(f"the Meshcat server is not on loopback: {urls}; not serving the view")
    with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints its URL; view_live does
        vis = meshcat.Visualizer(zmq_url=urls["zmq_url"])
    vis.window.server_proc = proc
    # a server that stops answering makes a command fail (zmq.Again) instead of hanging
    vis.window.zmq_socket.setsockopt(zmq.RCVTIMEO, _SERVER_TIMEOUT_MS)
    return vis


def _kill(proc: Any) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(timeout=10)
    for pipe in (proc.stdin, proc.stdout):
        if pipe is not None:
            pipe.close()


def live_visualizer() -> meshcat.Visualizer:
    """The shared live Meshcat visualizer, starting its server (:func:`start_server`, on
    127.0.0.1 only) on first use; it stops with :func:`close_live` or when the process exits.
    """
    global _LIVE
    if _LIVE is not None:
        proc = getattr(_LIVE.window, "server_proc", None)
        if proc is not None and proc.poll() is None:
            return _LIVE
        close_server(_LIVE)
        _LIVE = None
    _LIVE = start_server()
    return _LIVE


def close_server(vis: meshcat.Visualizer) -> None:
    """Close the ZeroMQ socket and stop the server process if this visualizer started it."""
    window = vis.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    proc = getattr(window, "server_proc", None)
    if proc is not None:
        _kill(proc)
        if proc.stderr is not None:
            proc.stderr.close()


def close_live() -> None:
    """Stop the shared live Meshcat server started by :func:`view_live` (if any)."""
    global _LIVE
    if _LIVE is not None:
        close_server(_LIVE)
        _LIVE = None


atexit.register(close_live)
