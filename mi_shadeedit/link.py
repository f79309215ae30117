"""A direct WebSocket between the editor's page and its kernel, beside the Jupyter comm.

A widget's messages normally travel page -> Jupyter server -> ZeroMQ -> kernel and back, through
JupyterLab's message handling: on this project's 2-core machine about 20 ms each way, and a
frame then waits for the page to decode its JPEG. Where the browser runs on the kernel's
machine (a local JupyterLab), the editor's page instead opens a WebSocket straight to a small
server in the kernel process (on 127.0.0.1, behind a random token): pointer events come in as
JSON text, frames go out as raw RGBA pixels the page puts on a canvas, and each frame is
acknowledged over the same socket. Where the page cannot reach it (a remote server, a browser
elsewhere) nothing changes: the comm carries everything, as in jupyter_rfb.

The server runs on the kernel's own asyncio loop, so its handlers run on the kernel's main
thread, like comm messages (Mitsuba and the Session are never touched from another thread).
"""

from __future__ import annotations

import functools
import json
import secrets
import struct
from collections.abc import Callable

#: Frame messages: a little-endian uint32 header length, the JSON header, then the pixels.
_LENGTH = struct.Struct("<I")


def frame_message(header: dict, pixels: bytes) -> bytes:
    """One binary frame message: ``header`` (JSON) then ``pixels``."""
    text = json.dumps(header, separators=(",", ":")).encode()
    return _LENGTH.pack(len(text)) + text + pixels


def read_frame_message(message: bytes) -> tuple[dict, bytes]:
    """The header and pixels of a :func:`frame_message` (for tests and other clients)."""
    (n,) = _LENGTH.unpack_from(message)
    return json.loads(message[4:4 + n]), message[4 + n:]


class Link:
    """A WebSocket server for one widget, on 127.0.0.1 and an ephemeral port.

    Parameters
    ----------
    on_message
        Called with each JSON message (a dict) the page sends.
    on_connect, on_close
        Called when a page connects with the right token, and when the connected page goes.

    Only the newest page to connect is kept (a notebook opened twice): the older socket is
    closed, and that page falls back to the comm.
    """

    def __init__(self, on_message: Callable[[dict], None],
                 on_connect: Callable[[], None] = lambda: None,
                 on_close: Callable[[], None] = lambda: None):
        self.on_message, self.on_connect, self.on_close = on_message, on_connect, on_close
        self.token = secrets.token_hex(16)
        self.socket = None  # the connected page's handler
        self._server = None
        self.port: int | None = None

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}/shadeedit/{self.token}"

    @property
    def connected(self) -> bool:
        return self.socket is not None

    def start(self) -> None:
        """Listen (needs a running asyncio loop: the kernel's)."""
        from tornado.httpserver import HTTPServer
        from tornado.netutil import bind_sockets
        from tornado.web import Application

        sockets = bind_sockets(0, "127.0.0.1")
        self.port = sockets[0].getsockname()[1]
        app = Application([(r"/shadeedit/([0-9a-f]+)", _handler_class(), {"link": self})])
        self._server = HTTPServer(app)
        self._server.add_sockets(sockets)

    def send(self, message: bytes) -> bool:
        """Send a binary message to the connected page; False if there is none (or it went)."""
        socket = self.socket
        if socket is None:
            return False
        try:
            socket.write_message(message, binary=True)
        except Exception:  # the page went between two messages: the comm takes over
            self._detach(socket)
            return False
        return True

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
            old.close()
        self.on_connect()

    def _detach(self, socket) -> None:
        if self.socket is socket:
            self.socket = None
            self.on_close()


@functools.cache
def _handler_class():
    from tornado.websocket import WebSocketHandler

    class Handler(WebSocketHandler):
        def initialize(self, link: Link) -> None:
            self.link = link

        def check_origin(self, origin: str) -> bool:
            return True  # the page is Jupyter's, on any host name: the token is the check

        def open(self, token: str) -> None:
            if not secrets.compare_digest(token, self.link.token):
                self.close(4003, "wrong token")
                return
            self.set_nodelay(True)  # small event messages leave at once
            self.link._attach(self)  # noqa: SLF001

        def on_message(self, message) -> None:
            if self.link.socket is not self or isinstance(message, bytes):
                return
            try:
                content = json.loads(message)
            except ValueError:
                return
            if isinstance(content, dict):
                self.link.on_message(content)

        def on_close(self) -> None:
            self.link._detach(self)  # noqa: SLF001

    return Handler

