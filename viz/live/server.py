"""Live viewing: a meshcat server on 127.0.0.1 only, for as long as the viewer is open.

:class:`LiveViewer` starts meshcat's ZMQ-to-websocket bridge
(``meshcat.servers.zmqserver.ZMQWebSocketBridge``) in a child process, with both its
sockets bound to 127.0.0.1 on ports the OS picks (meshcat's own launcher listens for HTTP
on every interface, from port 7000 up), and talks to it over ZMQ as meshcat's
``ViewerWindow`` does, with timeouts. The child is killed by :meth:`LiveViewer.close`, by
the context manager, at interpreter exit, and (on Linux) when its parent dies.

Run as ``python -m viz.live.server`` it is that child: it prints ``zmq_url=...`` and
``web_url=...`` and serves until killed. ``web_url`` is the page of :mod:`viz.live.page`
(meshcat's viewer, following the robot); meshcat's own page is at ``/static/``.
"""

from __future__ import annotations

import atexit
import contextlib
import logging
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any

from harpy_control.exceptions import ViewerError
from harpy_control.io.record import Record
from harpy_control.io.signals import sigterm_as_interrupt
from viz.replay.animation import DEFAULT_FPS, build_replay, pack_command
from viz.replay.scene import SceneStyle

__all__ = ["HOST", "LiveViewer", "serve_replay"]

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
_BATCH = b"harpy_batch"  # one request of (type, path, data) triples, one reply
_REPLY_TIMEOUT_MS = 20_000


def _die_with_parent() -> None:
    """Linux: get SIGTERM when the parent process dies (best effort elsewhere)."""
    parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL("libc.so.6", use_errno=True)
            libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:  # the parent died before the prctl took effect
        sys.exit(0)


def _pump(stream: IO[bytes], lines: queue.Queue[str]) -> None:
    for raw in iter(stream.readline, b""):
        lines.put(raw.decode("utf-8", "replace").strip())


class LiveViewer:
    """A meshcat server on 127.0.0.1 and a client for it.

    Args:
        start_timeout: Seconds to wait for the server to come up.

    Raises:
        ViewerError: The server did not start.
    """

    def __init__(self, start_timeout: float = 30.0) -> None:
        self.process: subprocess.Popen[bytes] | None = None
        self._socket: Any = None
        cmd = [sys.executable, "-u", "-m", "viz.live.server"]
        self.process = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # Ctrl-C in the terminal reaches us; we stop it
        )
        atexit.register(self.close)
        lines: queue.Queue[str] = queue.Queue()
        assert self.process.stdout is not None
        threading.Thread(target=_pump, args=(self.process.stdout, lines), daemon=True).start()
        found: dict[str, str] = {}
        deadline = time.monotonic() + start_timeout
        try:
            while len(found) < 2:
                if self.process.poll() is not None:
                    raise ViewerError(
                        f"the meshcat server exited with code {self.process.returncode} "
                        "before it served"
                    )
                if time.monotonic() > deadline:
                    raise ViewerError(f"the meshcat server did not start in {start_timeout:g} s")
                try:
                    line = lines.get(timeout=0.1)
                except queue.Empty:
                    continue
                for key in ("zmq_url", "web_url"):
                    if line.startswith(key + "="):
                        found[key] = line[len(key) + 1 :]
            import zmq

            self.zmq_url, self.url = found["zmq_url"], found["web_url"]
            self._socket = zmq.Context.instance().socket(zmq.REQ)
            self._socket.setsockopt(zmq.LINGER, 0)
            self._socket.setsockopt(zmq.RCVTIMEO, _REPLY_TIMEOUT_MS)
            self._socket.setsockopt(zmq.SNDTIMEO, _REPLY_TIMEOUT_MS)
            self._socket.connect(self.zmq_url)
        except BaseException:
            self.close()
            raise

    @property
    def pid(self) -> int | None:
        """Process id of the server, ``None`` once closed."""
        return None if self.process is None else self.process.pid

    def _request(self, frames: list[bytes]) -> bytes:
        import zmq

        if self._socket is None:
            raise ViewerError("the viewer is closed")
        try:
            self._socket.send_multipart(frames)
            return bytes(self._socket.recv())
        except zmq.ZMQError as exc:
            raise ViewerError(
                f"the meshcat server at {self.zmq_url} did not answer: {exc}"
            ) from exc

    def send(self, commands: Iterable[dict[str, Any]], precision: str = "single") -> None:
        """Send lowered meshcat commands (``SetObject(...).lower()``, ...), in order.

        Raises:
            ViewerError: The server refused a command or did not answer.
        """
        for cmd in commands:
            path = str(cmd.get("path", ""))
            reply = self._request(
                [cmd["type"].encode(), path.encode(), pack_command(cmd, precision)]
            )
            if reply != b"ok":
                raise ViewerError(f"the meshcat server refused {cmd['type']} {path}: {reply!r}")

    def send_batch(self, commands: Iterable[dict[str, Any]], precision: str = "single") -> None:
        """Send lowered meshcat commands in one request (the server of :func:`_serve`
        applies them in order, as :meth:`send` would one by one).

        Raises:
            ViewerError: The server refused a command or did not answer.
        """
        frames = [_BATCH]
        for cmd in commands:
            path = str(cmd.get("path", ""))
            frames += [cmd["type"].encode(), path.encode(), pack_command(cmd, precision)]
        if len(frames) == 1:
            return
        reply = self._request(frames)
        if reply != b"ok":
            raise ViewerError(f"the meshcat server refused a batch of commands: {reply!r}")

    def static_html(self) -> str:
        """The server's own static export of its scene (meshcat's ``get_scene``)."""
        return self._request([b"get_scene"]).decode("utf-8")

    def close(self) -> None:
        """Stop the server (idempotent)."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        proc, self.process = self.process, None
        if proc is not None:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        atexit.unregister(self.close)

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait(self, poll: float = 0.2) -> None:
        """Block until the server exits (or Ctrl-C: ``KeyboardInterrupt`` propagates)."""
        while self.process is not None and self.process.poll() is None:
            time.sleep(poll)


def serve_replay(
    record: Record,
    fps: float = DEFAULT_FPS,
    style: SceneStyle | None = None,
    block: bool = True,
    announce: Callable[[str], object] = print,
) -> LiveViewer | None:
    """Show a record's replay in a live meshcat viewer on 127.0.0.1.

    Args:
        record: The run.
        fps: Frames per second of the animation.
        style: How forces and trails are drawn.
        block: Serve until Ctrl-C (or SIGTERM), then stop the server and return ``None``.
            Otherwise return the open :class:`LiveViewer`; the caller closes it.
        announce: Called with the line that gives the URL.

    Raises:
        HarpyError: The record cannot be replayed (RecordError), or the server failed
            (ViewerError).
    """
    replay = build_replay(record, fps, style)
    viewer = LiveViewer()
    try:
        viewer.send(replay.commands(), replay.style.float_precision)
        announce(f"harpy: viewer at {viewer.url} (Ctrl-C to stop)")
        if not block:
            return viewer
        with sigterm_as_interrupt():
            try:
                viewer.wait()
            except KeyboardInterrupt:
                pass
        log.info("viewer stopped")
    except BaseException:
        viewer.close()
        raise
    viewer.close()
    return None


def _serve() -> None:
    """The child process: meshcat's bridge, every socket on 127.0.0.1."""
    _die_with_parent()
    import meshcat
    import tornado.httpserver
    import tornado.netutil
    import tornado.web
    import zmq
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    from viz.live.page import live_page_html

    bound: list[int] = []
    script = (Path(meshcat.viewer_assets_path()) / "dist" / "main.min.js").read_text("utf-8")
    page = live_page_html(script).encode("utf-8")

    class PageHandler(tornado.web.RequestHandler):  # type: ignore[misc]
        def get(self) -> None:
            self.set_header("Content-Type", "text/html; charset=utf-8")
            self.set_header("Cache-Control", "no-store")
            self.write(page)

    class LocalBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def make_app(self) -> Any:
            app = super().make_app()
            app.add_handlers(r".*", [(r"/harpy/", PageHandler)])

            def listen(port: int, **kwargs: Any) -> Any:  # meshcat asks for 7000, 7001, ...
                sockets = tornado.netutil.bind_sockets(0, address=HOST)
                server = tornado.httpserver.HTTPServer(app, **kwargs)
                server.add_sockets(sockets)
                bound.append(int(sockets[0].getsockname()[1]))
                return server

            app.listen = listen
            return app

        def handle_zmq(self, frames: list[bytes]) -> None:
            if frames[0] != _BATCH:
                super().handle_zmq(frames)
                return
            if (len(frames) - 1) % 3:
                self.zmq_socket.send(b"error: a batch is (type, path, data) triples")
                return
            socket, replies = self.zmq_socket, []

            class Collect:  # the replies of the batch's commands, sent as one
                def send(self, data: bytes) -> None:
                    replies.append(data)

            self.zmq_socket = Collect()
            try:
                for k in range(1, len(frames), 3):
                    super().handle_zmq(frames[k : k + 3])
            finally:
                self.zmq_socket = socket
            bad = [r for r in replies if r != b"ok"]
            socket.send(bad[0] if bad else b"ok")

    bridge = LocalBridge(zmq_url=f"tcp://{HOST}:*", host=HOST)
    bridge.zmq_url = bridge.zmq_socket.getsockopt(zmq.LAST_ENDPOINT).decode()
    bridge.fileserver_port = bound[-1]
    bridge.web_url = f"http://{HOST}:{bound[-1]}/harpy/"  # meshcat's own page: /static/
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()


if __name__ == "__main__":
    _serve()
