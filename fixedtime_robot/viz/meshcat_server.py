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
  socket closes with the command. It answers only requests whose ``Host:`` is the address
  and the name it serves (``127.0.0.1:PORT``, ``localhost:PORT``: a DNS-rebinding page names
  its own host), and websockets only from its own origin (``http://`` and one of those).
  A viewer that disconnects, or sends a message that is not JSON, is one line on stderr
  (:func:`note`), never a traceback.
"""

from __future__ import annotations

import asyncio
import errno
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

__all__ = ["SceneRecorder", "recording_visualizer", "serve_scene", "HOST", "allowed_hosts",
           "MAX_MESSAGE_BYTES", "note"]

#: The only address a server of this package listens on.
HOST = "127.0.0.1"
DEFAULT_PORT = 7000
#: the largest websocket message [bytes] a viewer may send (meshcat's viewer sends none but
#: captured images, which this server does not ask for)
MAX_MESSAGE_BYTES = 64 * 2**10


def allowed_hosts(port: int) -> frozenset[str]:
    """The ``Host:`` values (and origins' ``host:port``) the server at ``port`` answers."""
    return frozenset({f"{HOST}:{port}", f"localhost:{port}"})


def note(text: str) -> None:
    """One line on stderr about the server (a viewer that left, a refused request)."""
    print(f"fixedtime-robot: play: {' '.join(str(text).split())}", file=sys.stderr,
          flush=True)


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

    bridge = recorder.bridge
    hosts: set[str] = set()  # filled in once the port is known
    app = tornado.web.Application([
        (r"/static/(.*)", _static_handler(StaticFileHandlerNoCache, hosts),
         {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
        (r"/", _scene_handler(hosts), {"bridge": bridge}),
    ], default_handler_class=_refusing_handler(hosts),
        websocket_max_message_size=MAX_MESSAGE_BYTES,
        log_function=lambda handler: None)  # refusals are said by note(), once

    stop = threading.Event()

    async def run() -> str:
        server, p = _listen(app, port)
        hosts.update(allowed_hosts(p))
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


def _host_ok(handler: Any, hosts: set[str]) -> bool:
    """The request's ``Host:`` is one the server serves; else a 403 and one line."""
    host = handler.request.headers.get("Host", "")
    if host.lower() in hosts:
        return True
    note(f"refused a request for Host {host[:80]!r} from {handler.request.remote_ip}: this "
         f"server answers {' and '.join(sorted(hosts))} only")
    handler.set_status(403)
    handler.finish("403: this playback server answers its own address only")
    return False


def _static_handler(base: type, hosts: set[str]) -> type:
    """meshcat's static files, for requests whose ``Host:`` is the server's only."""
    class Static(base):  # type: ignore[misc, valid-type]
        def prepare(self) -> None:
            if _host_ok(self, hosts):
                super().prepare()

        def log_exception(self, *args: Any) -> None:  # a viewer that left mid-file: no trace
            note(f"a viewer's request ended early ({args[1] if len(args) > 1 else ''})")

    return Static


def _refusing_handler(hosts: set[str]) -> type:
    """Every other path: 404 (403 for a foreign ``Host:``)."""
    import tornado.web

    class Other(tornado.web.RequestHandler):
        def prepare(self) -> None:
            if _host_ok(self, hosts):
                self.set_status(404)
                self.finish("404: not found")

    return Other


def _scene_handler(hosts: set[str]) -> type:
    """The scene's websocket: its own host and origin only, the scene sent once (a viewer that
    leaves mid-scene stops the sending), one line for a disconnect or a bad message."""
    import json
    from urllib.parse import urlsplit

    import tornado.web
    import tornado.websocket
    from meshcat.servers.tree import walk
    from tornado.iostream import StreamClosedError

    class Scene(tornado.websocket.WebSocketHandler):
        def initialize(self, bridge: Any) -> None:
            self.bridge = bridge

        def prepare(self) -> None:
            if not _host_ok(self, hosts):
                raise tornado.web.Finish()
            origin = self.request.headers.get("Origin")  # checked here whatever Sec-Fetch-Site
            if origin is not None and not self.check_origin(origin):  # says (a rebound page
                self.set_status(403)  # is "same-origin" to the browser)
                raise tornado.web.Finish("403: only this server's own pages may connect")

        def check_origin(self, origin: str) -> bool:
            parts = urlsplit(origin)
            ok = parts.scheme == "http" and parts.netloc.lower() in hosts
            if not ok:
                note(f"refused a websocket from origin {origin[:80]!r} "
                     f"({self.request.remote_ip}): only this server's own pages may connect")
            return ok

        async def open(self) -> None:
            self.bridge.websocket_pool.add(self)
            try:
                for node in walk(self.bridge.tree):
                    for msg in (node.object, *node.properties, node.transform, node.animation):
                        if msg is not None:
                            await self.write_message(msg, binary=True)
            except (tornado.websocket.WebSocketClosedError, StreamClosedError):
                pass  # on_close says it, once

        def on_message(self, message: str | bytes) -> None:
            try:
                json.loads(message)
            except (ValueError, TypeError) as exc:
                note(f"ignored a viewer's message that is not JSON ({len(message)} bytes: "
                     f"{type(exc).__name__}) from {self.request.remote_ip}")
                return
            # meshcat's viewer sends JSON only for captured images, which are not asked for

        def log_exception(self, *args: Any) -> None:  # one line, never a traceback
            note(f"a viewer's connection failed ({args[1] if len(args) > 1 else ''})")

        def on_close(self) -> None:
            self.bridge.websocket_pool.discard(self)
            note(f"a viewer disconnected ({self.request.remote_ip}, code "
                 f"{self.close_code})")

    return Scene


def _outcome(run: Callable[[], Any]) -> Any:
    """``asyncio.run(run())`` in a fresh loop; the exception instead of raising it."""
    try:
        return asyncio.run(run())
    except BaseException as exc:  # handed to the calling thread, which re-raises it
        return exc
