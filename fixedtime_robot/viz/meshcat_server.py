"""A meshcat viewer that lives in this process and listens on 127.0.0.1 only.

meshcat's own ``Visualizer()`` starts ``meshcat-server`` as a child process in a new session:
its web server calls tornado's ``listen(port)`` without an address, so it listens on 0.0.0.0
and [::], and the child outlives its parent's SIGTERM. This module replaces that server:

- :class:`SceneRecorder` is a meshcat "window" that keeps the scene tree in memory (meshcat's
  own bridge bookkeeping, called directly): :func:`recording_visualizer` gives a
  ``meshcat.Visualizer`` on it, and :meth:`SceneRecorder.static_html` the self-contained page.
  No socket is opened and no process started.
- :func:`serve_scene` serves a recorded scene to browsers from this process's own tornado
  loop, bound to ``127.0.0.1``. There is no server process to leave behind: the listening
  socket closes with the command.
"""

from __future__ import annotations

import asyncio
import errno
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["SceneRecorder", "recording_visualizer", "serve_scene", "HOST"]

#: The only address a server of this package listens on.
HOST = "127.0.0.1"
DEFAULT_PORT = 7000


class _ReplySink:
    """Stands in for the bridge's ZMQ reply socket: keeps the last reply."""

    def __init__(self) -> None:
        self.reply = b""

    def send(self, data: bytes) -> None:
        self.reply = data


class SceneRecorder:
    """A meshcat window that records the scene in memory (meshcat's bridge, without sockets).

    Attributes:
        web_url: the URL while :func:`serve_scene` serves it, else None.
    """

    def __init__(self) -> None:
        from meshcat.servers.tree import SceneTree
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

        bridge = ZMQWebSocketBridge.__new__(ZMQWebSocketBridge)  # no ports, no ZMQ socket
        bridge.tree = SceneTree()
        bridge.websocket_pool = set()
        bridge.zmq_socket = _ReplySink()
        bridge.web_url = ""
        self.bridge = bridge
        self.web_url: str | None = None

    def _handle(self, frames: list[bytes]) -> bytes:
        self.bridge.zmq_socket.reply = b""
        self.bridge.handle_zmq(frames)
        return self.bridge.zmq_socket.reply

    def send(self, command: Any) -> None:
        """Apply one meshcat command (``set_object``, ``set_transform``, ...) to the scene."""
        import umsgpack

        data = command.lower()
        reply = self._handle([data["type"].encode(), data["path"].encode(),
                              umsgpack.packb(data)])
        if reply != b"ok":
            raise RuntimeError(f"meshcat rejected {data['type']}: {reply.decode(errors='replace')}")

    def get_scene(self) -> str:
        """The self-contained static HTML of the scene (viewer JS embedded)."""
        return self._handle([b"get_scene"]).decode("utf-8")

    static_html = get_scene

    def close(self) -> None:
        """Nothing to stop: the recorder owns no process or socket."""


def recording_visualizer() -> tuple[Any, SceneRecorder]:
    """A ``meshcat.Visualizer`` drawing into a new :class:`SceneRecorder`.

    Returns:
        ``(visualizer, recorder)``.
    """
    import meshcat

    rec = SceneRecorder()
    return meshcat.Visualizer(window=rec), rec


def _listen(app: Any, port: int | None) -> tuple[Any, int]:
    """Listen on HOST, at ``port`` or the first free port from 7000."""
    ports = [port] if port is not None else range(DEFAULT_PORT, DEFAULT_PORT + 100)
    last: OSError | None = None
    for p in ports:
        try:
            return app.listen(p, address=HOST), p
        except OSError as exc:
            if exc.errno != errno.EADDRINUSE:
                raise
            last = exc
    raise OSError(errno.EADDRINUSE, f"no free port on {HOST} in {ports}: {last}")


def serve_scene(recorder: SceneRecorder, *, seconds: float | None = None,
                port: int | None = None, ready: Callable[[str], None] | None = None) -> str:
    """Serve a recorded scene to browsers on ``http://127.0.0.1:PORT/static/``.

    Runs tornado's loop in this thread until ``seconds`` have passed or KeyboardInterrupt;
    the listening socket is closed before returning (or raising). Called where an asyncio loop
    already runs (a Jupyter cell), it serves from a thread with its own loop and blocks the
    same way; an interrupt stops that thread's server before it is re-raised.

    Args:
        recorder: the scene.
        seconds: how long to serve (None: until interrupted).
        port: the port (None: the first free one from 7000).
        ready: called with the URL once listening.

    Returns:
        The URL that was served.
    """
    import tornado.web
    from meshcat.servers.zmqserver import VIEWER_HTML, VIEWER_ROOT, StaticFileHandlerNoCache
    from meshcat.servers.zmqserver import WebSocketHandler as _MeshcatWS

    class _Quiet(_MeshcatWS):  # meshcat's handler prints every connection to stderr
        def open(self) -> None:
            self.bridge.websocket_pool.add(self)
            self.bridge.send_scene(self)

        def on_close(self) -> None:
            self.bridge.websocket_pool.discard(self)

    bridge = recorder.bridge
    app = tornado.web.Application([
        (r"/static/(.*)", StaticFileHandlerNoCache,
         {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
        (r"/", _Quiet, {"bridge": bridge}),
    ])

    stop = threading.Event()

    async def run() -> str:
        server, p = _listen(app, port)
        url = f"http://{HOST}:{p}/static/"
        bridge.web_url = recorder.web_url = url
        try:
            if ready is not None:
                ready(url)
            deadline = None if seconds is None else time.monotonic() + seconds
            while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
                await asyncio.sleep(0.1)
        finally:
            server.stop()
            for ws in list(bridge.websocket_pool):
                ws.close()
            recorder.web_url = None
        return url

    try:
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # no loop here: the usual case (the CLI, a script)
            return asyncio.run(run())
        out: list[Any] = []
        worker = threading.Thread(target=lambda: out.append(_outcome(run)), daemon=True,
                                  name="fixedtime-robot-serve")
        worker.start()
        try:
            while worker.is_alive():
                worker.join(0.1)
        finally:  # an interrupt (or a normal end): stop that server and wait for its close
            stop.set()
            worker.join()
        if isinstance(out[0], BaseException):
            raise out[0]
        return str(out[0])
    finally:
        sys.stderr.flush()


def _outcome(run: Callable[[], Any]) -> Any:
    """``asyncio.run(run())`` in a fresh loop; the exception instead of raising it."""
    try:
        return asyncio.run(run())
    except BaseException as exc:  # handed to the calling thread, which re-raises it
        return exc
