"""The Jupyter editor: drag the shading of an object with the mouse, live (an anywidget).

A user interface over :class:`~mi_shadeedit.session.Session`; it adds no edit maths. Usage::

    from mi_shadeedit.widget import Editor
    editor = Editor("scenes/sphere.xml")
    editor                              # last expression of a cell: shows the widget

Mouse and keys (the page's "?" shows them too):

- left-drag on an object: a drag edit of that object, from where the button went down to
  where it is now, re-rendered on every move;
- left-drag off every object, or right-drag anywhere: orbit the camera about the object
  last picked (the edit stays on the object);
- Ctrl+Z / Ctrl+Y (or Ctrl+Shift+Z): undo / redo; R: back to the scene's camera;
- tools for the left button (:attr:`Editor.tool`): D drag (the default), S scale (drag up to
  grow the shading about where the button went down, down to shrink), T turn (rotate: drag
  right to turn counter-clockwise), P split (into two, along the drag), Q square (towards a
  square, axes along the drag). Each is an ordinary edit in the stack (undo, files);
- F: show the soundness report of the shape edited last over the frames (where the lookup
  folds over, red; where it stretches, blue), F again to hide it.

The page is the editor's own front end (``mi_shadeedit/ui/static/editor.js``, the same module
``shadeedit edit`` serves as a standalone app). Frames are progressive
(:mod:`~mi_shadeedit.ui.progressive`); while a drag moves, its frames are re-shaded from the
hits traced at its first frame (:mod:`~mi_shadeedit.reshade`, :attr:`Editor.reshade`).
Where the browser runs on the kernel's machine, the page opens a WebSocket straight to the
kernel (:mod:`~mi_shadeedit.ui.transport`; raw pixels, no JupyterLab in between); elsewhere
the widget's comm carries everything (frames as JPEG, PNG once finished). The socket's
address and token reach the page in a message, never in the widget's state, so a saved
notebook holds no secret. ``benchmarks/bench_browser.py`` measures the loop in a browser.

Everything the mouse does is also a method (:meth:`Editor.drag_pixels`, :meth:`undo`, ...), and
``editor.session`` is the Session underneath, for saving edits or rendering offline.
"""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import numpy as np

from .errors import MissingExtra
from .session import Session
from .ui.core import EditorCore, check_settings
from .ui.gestures import (  # noqa: F401  (the editor's constants, where they were)
    MAX_ELEVATION,
    MAX_FRAME_PIXELS,
    OPERATOR_RADIUS,
    ORBIT_DEGREES_PER_PIXEL,
    ROTATE_DEGREES_PER_PIXEL,
    SCALE_DOUBLING_PIXELS,
    SQUARE_FULL_PIXELS,
    TOOLS,
)
from .ui.progressive import BACKGROUND, REFINE_SAMPLES, REST_SECONDS  # noqa: F401
from .ui.transport import Server, changed_rect, encode, frame_message, raw_frame  # noqa: F401

try:
    import anywidget
    from traitlets import List
except ImportError:  # pragma: no cover - exercised only without the extra
    raise MissingExtra(
        "the Jupyter editor needs anywidget and JupyterLab: pip install '.[editor]'"
        " in the project's clone"
    ) from None

STATIC = Path(__file__).parent / "ui" / "static"


class Editor(anywidget.AnyWidget, EditorCore):
    """A notebook widget that edits and shows one :class:`Session`.

    Parameters
    ----------
    scene
        A :class:`Session`, or the path of a scene to open one on (``scene_params`` are its
        ``-D`` values).
    size
        Logical (width, height) of the view in CSS pixels; frames are rendered at its size in
        screen pixels (as the browser reports it), at most
        :data:`~mi_shadeedit.ui.gestures.MAX_FRAME_PIXELS`.
    spp
        Samples per pixel a frame is refined to while nothing changes.
    drag_spp
        Samples per pixel of the first frame after a change (a pointer move).
    drag_scale
        Size of the frames while a button is down, as a fraction of the logical size
        (1: the widget's own resolution; smaller is faster and blurrier).
    kernel, radius
        Of every new drag (defaults: the edit mode's kernel, ``3 |A - B|``).
    background
        Linear colour where no ray hits (None: the scene's, black).
    """

    _esm = STATIC / "editor.js"
    _css = STATIC / "editor.css"
    #: Logical size of the view (synced: the page lays itself out before the first frame).
    _size = List([384, 384]).tag(sync=True)

    def __new__(cls, scene, size=(384, 384), spp=16, drag_spp=1, drag_scale=1.0, kernel=None,
                radius=None, background=BACKGROUND, **scene_params):
        # Check everything before the widget exists: a half-made ipywidget fails when collected.
        check_settings(size, spp, drag_spp, drag_scale, background, kernel, radius)
        session = scene if isinstance(scene, Session) else Session(scene, **scene_params)
        self = super().__new__(cls)
        self._checked_session = session
        return self

    def __init__(
        self,
        scene: Session | str | os.PathLike,
        size: tuple[int, int] = (384, 384),
        spp: int = 16,
        drag_spp: int = 1,
        drag_scale: float = 1.0,
        kernel: str | None = None,
        radius: float | None = None,
        background=BACKGROUND,
        **scene_params,
    ):
        w, h = (int(round(float(v))) for v in size)
        anywidget.AnyWidget.__init__(self, _size=[w, h])
        session = self._checked_session
        del self._checked_session
        self._setup(session, (w, h), spp, drag_spp, drag_scale, kernel, radius, background)
        self._link: Server | None = None
        self._link_sent: np.ndarray | None = None  # the last frame sent over it (RGBA)
        self.on_msg(self._comm_message)

    # ------------------------------------------------------------ channels
    def _comm_message(self, _widget, content, _buffers) -> None:
        if isinstance(content, dict):
            if content.get("type") == "hello":
                self._offer_link(content)
            self.handle_message(content)

    def _offer_link(self, hello: dict) -> None:
        """Serve the page that said hello over the comm a direct WebSocket, where this runs
        in a kernel (an asyncio loop) and ``MI_SHADEEDIT_LINK`` is not 0. Only that page's
        origin may connect; the address goes in a message, not in the widget's state."""
        if not hello.get("want_link") or os.environ.get("MI_SHADEEDIT_LINK", "1") == "0":
            return
        origin = hello.get("origin")
        if not isinstance(origin, str) or not origin.startswith(("http://", "https://")):
            return
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # a script: no page to serve
            return
        if self._link is None:
            link = Server(self.handle_message, self._link_connected, self._link_closed)
            try:
                link.start()
            except Exception as e:  # no socket here: the comm does it all
                self.gestures.message = f"the editor's direct link is off ({e})"
                return
            self._link = link
        self._link.origins.add(origin)
        self.send({"type": "link", "url": self._link.url})

    @property
    def linked(self) -> bool:
        """The page is connected over the direct WebSocket (it runs on this machine)."""
        return self._link is not None and self._link.connected

    def _link_connected(self) -> None:
        self._link_sent = None  # a new page: its first frame is whole
        self.page_is_local = True

    def _link_closed(self) -> None:
        self.page_is_local = False
        self._share_cores(False)
        self.pacer.connect()  # the comm carries the frames again, from a whole one

    def _send_state(self, state: dict) -> None:
        if self.linked:
            self._link.send_json(state)
        else:
            self.send(state)

    def _send_frame(self, rgba: np.ndarray, header: dict) -> bool:
        """Raw RGBA pixels of the rectangle that changed over the link; over the comm the
        whole frame as JPEG, PNG once finished."""
        if self.linked:
            message = raw_frame(self._link_sent, rgba, header)
            self._link_sent = rgba
            if self._link.send(message):
                return True
        self._link_sent = None
        h, w = rgba.shape[:2]
        fmt, data = encode(rgba, lossless=bool(header.get("finished")))
        header = {**header, "format": fmt, "frame_width": w, "frame_height": h, "x": 0,
                  "y": 0, "width": w, "height": h}
        self.send(header, [data])
        return True

    def close(self, *args, **kwargs):
        if getattr(self, "_link", None) is not None:  # not if __init__ failed before it
            self._share_cores(False)
            self._link.stop()
            self._link = None
        super().close(*args, **kwargs)
