"""The editor as a local web app: ``shadeedit edit SCENE`` serves it on 127.0.0.1.

The page is the same front end as the Jupyter widget's (``static/editor.js``), here with
saving and loading edit files and a final render to a file with a progress bar. The page and
its WebSocket are served by one tornado server in this process, on its asyncio loop::

    app = App(Session("scenes/sphere.xml"))
    app.start()            # on a running asyncio loop
    print(app.url)         # open it in a browser

The page's URL carries a random token (like Jupyter's); the socket takes only pages of this
server's own origin that know it.
"""

from __future__ import annotations

import json
from html import escape
from pathlib import Path

import numpy as np

from ..errors import ShadeEditError
from ..fileio import check_output, check_resolution, write_image
from ..session import Session
from ..values import MAX_SPP, number
from .core import EditorCore, output_path
from .progressive import BACKGROUND
from .transport import Server, raw_frame

STATIC = Path(__file__).parent / "static"


class App(EditorCore):
    """The standalone editor of one :class:`Session`.

    Parameters
    ----------
    session
        What is edited.
    size, spp, drag_spp, drag_scale, kernel, radius, background
        As :class:`mi_shadeedit.widget.Editor`'s.
    edits_path, render_path
        What the page's "Save edits" / "Load edits" and "Render" offer first.
    port
        0: any free port.
    title
        The page's title (the scene's name).
    """

    def __init__(self, session: Session, size=(512, 512), spp: int = 16, drag_spp: int = 1,
                 drag_scale: float = 1.0, kernel=None, radius=None, background=BACKGROUND,
                 edits_path: str | Path = "edits.json", render_path: str | Path = "render.png",
                 port: int = 0, title: str = "editor"):
        self._setup(session, size, spp, drag_spp, drag_scale, kernel, radius, background)
        self.page_is_local = True
        self.edits_path, self.render_path = str(edits_path), str(render_path)
        self.title = title
        self.notice = ""  # what the last command did (not a problem)
        self._sent: np.ndarray | None = None  # the last frame sent, for its changed rectangle
        self._saved_edits = self._edit_key()
        page = _page_handler_class()
        self.server = Server(self.handle_message, self._connected, self._closed, port=port,
                             handlers=[(r"/", page, {"app": self}),
                                       (r"/static/(.*)", _static_handler_class(),
                                        {"path": str(STATIC)})])

    @property
    def url(self) -> str:
        """The page's address (with its token)."""
        return f"http://127.0.0.1:{self.server.port}/?token={self.server.token}"

    def start(self) -> None:
        """Serve the page (on the running asyncio loop, or the one this thread runs next)."""
        try:
            self.server.start()
        except OSError as e:  # the port is taken, or not ours to take
            raise ShadeEditError(f"cannot serve the editor on 127.0.0.1:{self.server._port}:"  # noqa: SLF001
                                 f" {e.strerror or e}") from None
        self.server.origins = set(self.server.page_origins)

    def stop(self) -> None:
        self._share_cores(False)
        self.server.stop()

    def end_gesture(self) -> None:
        """Keep a drag in progress as the page showed it, as if the button went up where the
        pointer was last applied (the editor stops mid-drag: the drag is saved, not lost)."""
        g = self.gestures
        if g.drag is not None:
            try:
                g.drag.commit()
            except ShadeEditError:  # one that cannot be made is taken back
                g.drag.cancel()
        g.gesture, g.drag, g.pending = None, None, None

    @property
    def unsaved(self) -> bool:
        """Edits were made since the last save or load."""
        return self._edit_key() != self._saved_edits

    def _edit_key(self):
        return tuple(self.session._history), tuple(  # noqa: SLF001
            len(s.edits.drags) for s in self.session.shapes.values())

    # ------------------------------------------------------------ transport
    def _connected(self) -> None:
        self._sent = None  # a new page: its first frame is whole

    def _closed(self) -> None:
        self.pacer.disconnect()
        self._share_cores(False)

    def _hello(self, content: dict) -> None:
        self._sent = None
        self.server.send_json({"type": "paths", "edits": self.edits_path,
                               "render": self.render_path})
        super()._hello(content)

    def _send_frame(self, rgba: np.ndarray, header: dict) -> bool:
        message = raw_frame(self._sent, rgba, header)
        self._sent = rgba
        return self.server.send(message)

    def _send_state(self, state: dict) -> None:
        self.server.send_json(state)

    def state(self) -> dict:
        return {**super().state(), "notice": self.notice}

    # ------------------------------------------------------------ the page's commands
    def handle_event(self, event: dict) -> None:
        if event.get("type") == "pointer_down":
            self.notice = ""  # what the last command did is old news once the user edits
        super().handle_event(event)

    def _command(self, name: str, content: dict) -> None:
        self.notice = ""
        self.gestures.message = ""
        super()._command(name, content)

    def _app_command(self, name: str, content: dict) -> None:
        if name == "save":
            path = output_path(content.get("path"), "saving edits")
            self.session.save_edits(path)
            self.edits_path, self._saved_edits = str(path), self._edit_key()
            n = len(self.session._history)  # noqa: SLF001
            self.notice = f"saved {n} edit{'s' * (n != 1)} to {path}"
        elif name == "load":
            path = output_path(content.get("path"), "loading edits")
            if not path.is_file():
                raise ShadeEditError(f"edit file not found: {path}")
            self.session.load_edits(path)
            self.edits_path, self._saved_edits = str(path), self._edit_key()
            self.notice = f"loaded {path}"
            self.gestures.changed()
        elif name == "render":
            self._render_to_file(content)
        else:
            raise ShadeEditError(f"unknown command {name!r}")

    def _render_to_file(self, content: dict) -> None:
        """The current view at the scene's resolution, ``spp`` samples, to an image file;
        the page's progress bar follows the passes."""
        from ..rendering import render_passes

        path = output_path(content.get("path"), "rendering")
        spp = number(content.get("spp"), "spp", lo=1, hi=MAX_SPP, integer=True)
        check_output(path)
        g, session = self.gestures, self.session
        resolution = check_resolution(*session.resolution)
        sensor = session.camera(resolution, g.azimuth, g.elevation, alpha=True,
                                center=g.orbit_center, base=g.base)
        session.settle()

        def progress(done: int, total: int) -> None:
            self.server.send_json({"type": "progress", "done": done, "total": total})

        progress(0, spp)
        try:
            image = render_passes(session.scene, sensor, spp, on_pass=progress,
                                  integrator=session.integrator)
        finally:
            progress(spp, spp)
        back = np.asarray(self.progressive.background_rgb(), np.float32)
        image = image[..., :3] + (1 - image[..., 3:4]) * back
        write_image(path, image)
        self.render_path = str(path)
        self.notice = f"wrote {path} ({resolution[0]}x{resolution[1]}, {spp} spp)"


def _page_handler_class():
    from tornado.web import RequestHandler

    class Page(RequestHandler):
        def initialize(self, app: App) -> None:
            self.app = app

        def get(self) -> None:
            import secrets

            token = self.get_query_argument("token", "")
            if not secrets.compare_digest(token, self.app.server.token):
                self.set_status(403)
                self.finish("shadeedit: open the address that `shadeedit edit` printed"
                            " (it carries the page's token)")
                return
            w, h = self.app.gestures.size
            config = json.dumps({"url": self.app.server.url, "width": w, "height": h})
            html = (STATIC / "index.html").read_text()
            html = html.replace("{{title}}", escape(self.app.title)).replace(
                "{{config}}", config)
            self.set_header("Cache-Control", "no-store")
            self.finish(html)

    return Page


def _static_handler_class():
    from tornado.web import StaticFileHandler

    class Static(StaticFileHandler):
        def set_extra_headers(self, path: str) -> None:
            self.set_header("Cache-Control", "no-cache")  # a new version is seen at once

    return Static


def serve(app: App, open_browser: bool = True, out=None) -> None:
    """Run ``app`` until Ctrl-C: print its address, open the user's browser on it, and on
    the way out save edits made since the last save (never lost)."""
    import asyncio
    import contextlib
    import signal
    import sys
    import webbrowser

    out = out or sys.stdout

    async def main() -> None:
        app.start()
        print(f"shadeedit: editing at {app.url}", file=out, flush=True)
        print("shadeedit: press Ctrl-C here to stop", file=out, flush=True)
        if open_browser:
            try:
                webbrowser.open(app.url)
            except Exception:  # no browser here: the address is printed
                pass
        # Ctrl-C and SIGTERM stop the loop between two callbacks (an exception raised by a
        # signal handler inside a callback would be logged by asyncio and lost).
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for signum in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(ValueError, RuntimeError, NotImplementedError):
                loop.add_signal_handler(signum, stop.set)
        await stop.wait()

    from ..fileio import Terminated

    try:
        asyncio.run(main())
        print("shadeedit: stopped", file=out, flush=True)
    except (KeyboardInterrupt, Terminated):  # before the loop's handlers were in place
        print("shadeedit: stopped", file=out, flush=True)
    finally:
        app.end_gesture()
        app.stop()
        if app.unsaved:
            path = app.edits_path
            app.session.save_edits(path)
            n = len(app.session._history)  # noqa: SLF001
            print(f"shadeedit: saved the {n} edit{'s' * (n != 1)} to {path} (there were"
                  " unsaved changes)", file=out, flush=True)
