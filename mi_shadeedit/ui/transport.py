"""How events and frames travel between the editor's page and Python.

The page (``static/editor.js``) sends events and commands as JSON text; Python sends frames
as binary messages (:func:`frame_message`: a JSON header, then the pixels of the rectangle of
the frame that changed) and its state as JSON text. Two channels carry the same messages:

- a WebSocket to a :class:`Server` in the Python process, on 127.0.0.1 (the standalone app,
  and the Jupyter widget where the browser runs on the kernel's machine): raw RGBA pixels,
  nothing to encode or decode;
- the Jupyter widget's comm (a remote kernel): frames as JPEG while refining, PNG once
  finished (:func:`encode`).

The server checks every socket's ``Origin`` header against the pages it serves (or the
Jupyter page that asked for the link over its comm) and a random token in the URL; it runs
on the process's asyncio loop, so its handlers run on the main thread (Mitsuba and the
Session are never touched from another thread).
"""

from __future__ import annotations

import functools
import io
import json
import secrets
import struct
from collections.abc import Callable

import numpy as np

#: Frame messages: a little-endian uint32 header length, the JSON header, then the pixels.
_LENGTH = struct.Struct("<I")
#: Largest message the page may send (events and commands are small).
MAX_MESSAGE_BYTES = 1 << 20
#: JPEG quality of frames still being refined, over the comm.
JPEG_QUALITY = 85


def frame_message(header: dict, pixels: bytes) -> bytes:
    """One binary frame message: ``header`` (JSON) then ``pixels``."""
    text = json.dumps(header, separators=(",", ":")).encode()
    return _LENGTH.pack(len(text)) + text + bytes(pixels)


def read_frame_message(message: bytes) -> tuple[dict, bytes]:
    """The header and pixels of a :func:`frame_message` (for tests and other clients)."""
    (n,) = _LENGTH.unpack_from(message)
    return json.loads(message[4:4 + n]), message[4 + n:]


def changed_rect(old: np.ndarray | None, new: np.ndarray) -> tuple[int, int, int, int]:
    """The smallest rectangle ``(x0, y0, x1, y1)`` of ``new`` (H, W, 4 bytes) outside which
    it equals ``old``: all of it if there is no ``old`` of its size, empty if they are equal."""
    h, w = new.shape[:2]
    if old is None or old.shape != new.shape:
        return 0, 0, w, h
    diff = old.view(np.uint32)[..., 0] != new.view(np.uint32)[..., 0]
    rows = np.flatnonzero(diff.any(axis=1))
    if rows.size == 0:
        return 0, 0, 0, 0
    cols = np.flatnonzero(diff[rows[0]:rows[-1] + 1].any(axis=0))
    return int(cols[0]), int(rows[0]), int(cols[-1]) + 1, int(rows[-1]) + 1


def raw_frame(last: np.ndarray | None, rgba: np.ndarray, header: dict) -> bytes:
    """The frame message of ``rgba`` (H, W, 4 bytes) for a page whose canvas shows ``last``:
    raw pixels of the rectangle that changed only (a drag changes the object's pixels alone:
    fewer bytes to copy, send and put on the canvas)."""
    h, w = rgba.shape[:2]
    x0, y0, x1, y1 = changed_rect(last, rgba)
    header = {**header, "format": "raw", "frame_width": w, "frame_height": h,
              "x": x0, "y": y0, "width": x1 - x0, "height": y1 - y0}
    return frame_message(header, np.ascontiguousarray(rgba[y0:y1, x0:x1]).tobytes())


def encode(rgba: np.ndarray, lossless: bool) -> tuple[str, bytes]:
    """``rgba`` (H, W, 4 bytes) as ("png", bytes) or ("jpeg", bytes), for the comm."""
    from PIL import Image

    out = io.BytesIO()
    image = Image.fromarray(np.ascontiguousarray(rgba[..., :3]))
    if lossless:
        image.save(out, format="PNG", compress_level=1)
        return "png", out.getvalue()
    image.save(out, format="JPEG", quality=JPEG_QUALITY)
    return "jpeg", out.getvalue()


class Server:
    """A WebSocket server (and, for the app, the page's files) on 127.0.0.1.

    Parameters
    ----------
    on_message
        Called with each JSON message (a dict) the connected page sends.
    on_connect, on_close
        Called when a page connects with the right token and an allowed ``Origin``, and when
        the connected page goes.
    handlers
        More tornado routes (the app's page and files).
    port
        0: any free port.

    Only the newest page to connect is kept (a notebook opened twice, a page reloaded): the
    older socket is closed.
    """

    def __init__(self, on_message: Callable[[dict], None],
                 on_connect: Callable[[], None] = lambda: None,
                 on_close: Callable[[], None] = lambda: None,
                 handlers: list | None = None, port: int = 0):
        self.on_message, self.on_connect, self.on_close = on_message, on_connect, on_close
        self.token = secrets.token_hex(16)
        #: Origins (scheme://host:port) whose pages may connect; others get 403.
        self.origins: set[str] = set()
        self.socket = None  # the connected page's handler
        self._handlers = list(handlers or [])
        self._server = None
        self._port = port
        self.port: int | None = None

    @property
    def url(self) -> str:
        """The WebSocket's URL, token included (a secret: never put it in saved state)."""
        return f"ws://127.0.0.1:{self.port}/shadeedit/socket/{self.token}"

    @property
    def page_origins(self) -> tuple[str, str]:
        """The origins of pages this server serves itself."""
        return f"http://127.0.0.1:{self.port}", f"http://localhost:{self.port}"

    @property
    def connected(self) -> bool:
        return self.socket is not None

    def start(self) -> None:
        """Listen (needs a running asyncio loop, or one started later on this thread)."""
        from tornado.httpserver import HTTPServer
        from tornado.netutil import bind_sockets
        from tornado.web import Application

        sockets = bind_sockets(self._port, "127.0.0.1")
        self.port = sockets[0].getsockname()[1]
        app = Application([(r"/shadeedit/socket/([0-9a-f]+)", _handler_class(),
                            {"server": self}), *self._handlers],
                          websocket_max_message_size=MAX_MESSAGE_BYTES,
                          log_function=_log_problems)
        self._server = HTTPServer(app)
        self._server.add_sockets(sockets)

    def send(self, message: bytes | str) -> bool:
        """Send a message (bytes: binary) to the connected page; False if there is none."""
        socket = self.socket
        if socket is None:
            return False
        try:
            sent = socket.write_message(message, binary=isinstance(message, bytes))
        except Exception:  # the page went between two messages
            self._detach(socket)
            return False
        if hasattr(sent, "add_done_callback"):
            # The page may go while the message is on its way: the write fails later, in
            # the future it returned (unread, asyncio prints its traceback).
            sent.add_done_callback(functools.partial(self._sent, socket))
        return True

    def _sent(self, socket, sent) -> None:
        if not sent.cancelled() and sent.exception() is not None:
            self._detach(socket)

    def send_json(self, content: dict) -> bool:
        return self.send(json.dumps(content, separators=(",", ":")))

    def stop(self) -> None:
        if self.socket is not None:
            self.socket.close()
        if self._server is not None:
            self._server.stop()
            self._server = None

    # ------------------------------------------------------------ handlers' side
    def _attach(self, socket) -> None:
        old, self.socket = self.socket, socket
        if old is not None:
            old.close(4000, "another page connected")
        self.on_connect()

    def _detach(self, socket) -> None:
        if self.socket is socket:
            self.socket = None
            self.on_close()


def _log_problems(handler) -> None:
    """tornado's request log, for failed requests only (not every page load)."""
    status, request = handler.get_status(), handler.request
    if status >= 400 and request.path != "/favicon.ico":
        import logging

        if status == 403 and not request.path.startswith("/shadeedit/"):
            # Someone opened the bare address (a bookmark, a typed URL): say what to do.
            message = (f"shadeedit: refused {request.method} {request.path} from"
                       f" {request.remote_ip}: it lacks the editor's token; open the address"
                       " printed above")
        else:
            message = f"{status} {handler._request_summary()}"  # noqa: SLF001
        logging.getLogger("tornado.access").warning("%s", message)


@functools.cache
def _handler_class():
    from tornado.websocket import WebSocketHandler

    class Handler(WebSocketHandler):
        def initialize(self, server: Server) -> None:
            self.server = server

        def check_origin(self, origin: str) -> bool:
            # A page of another site must not drive the editor, even knowing the token.
            return origin in self.server.origins

        def open(self, token: str) -> None:
            if not secrets.compare_digest(token, self.server.token):
                self.close(4003, "wrong token")
                return
            self.set_nodelay(True)  # small event messages leave at once
            self.server._attach(self)  # noqa: SLF001

        def on_message(self, message) -> None:
            if self.server.socket is not self or isinstance(message, bytes):
                return
            try:
                content = json.loads(message)
            except ValueError:
                return
            if isinstance(content, dict):
                self.server.on_message(content)

        def on_close(self) -> None:
            self.server._detach(self)  # noqa: SLF001

    return Handler
