"""The editor without its page: a Session, the gestures on it, its frames, and its commands.

:class:`EditorCore` is what the Jupyter widget (:class:`mi_shadeedit.widget.Editor`) and the
standalone app (:mod:`mi_shadeedit.ui.app`) share: it takes the page's messages
(:meth:`handle_message`: events, acknowledgements, commands), and sends frames and its state
through two methods its front ends implement (``_send_frame``, ``_send_state``).
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import drjit as dr
import numpy as np

from ..edits import KERNELS
from ..errors import ShadeEditError
from ..session import Session, check_background
from ..values import MAX_SPP, number
from .gestures import TOOLS, Gestures, check_frame_size
from .progressive import BACKGROUND, REST_SECONDS, Pacer, ProgressiveFrame, resting_in

#: Keys and what they do, for the page's help overlay.
HELP = [
    ("left-drag on an object", "drag the shading (or the tool's operator)"),
    ("left-drag off objects, right-drag", "orbit the camera"),
    ("D S T P Q", "tools: drag, scale, turn, split, square"),
    ("Ctrl+Z / Ctrl+Y", "undo / redo"),
    ("R", "back to the scene's camera"),
    ("F", "soundness overlay (folds red, stretch blue)"),
    ("?", "this help (Esc or a click closes it)"),
]


def check_settings(size, spp, drag_spp, drag_scale, background, kernel, radius) -> None:
    """The editor's settings, checked before anything is made."""
    try:
        w, h = (float(v) for v in size)
    except (TypeError, ValueError):
        raise ShadeEditError(f"editor size must be (width, height), got {size!r}") from None
    check_frame_size(w, h)
    number(spp, "spp", lo=1, hi=MAX_SPP, integer=True)
    number(drag_spp, "drag_spp", lo=1, hi=MAX_SPP, integer=True)
    number(drag_scale, "drag_scale", lo=0, hi=1, lo_open=True)
    if background is not None:
        check_background(background)
    if kernel is not None and kernel not in KERNELS:
        raise ShadeEditError(f"unknown kernel {kernel!r}; use one of {', '.join(KERNELS)}")
    if radius is not None and not (isinstance(radius, (int, float))
                                   and not isinstance(radius, bool) and 0 < radius < math.inf):
        raise ShadeEditError(f"drag radius must be positive and finite, got {radius!r}")


class EditorCore:
    """Edits and shows one :class:`Session` for a page.

    Parameters are those of :class:`mi_shadeedit.widget.Editor`.
    """

    def _setup(self, session: Session, size=(384, 384), spp: int = 16, drag_spp: int = 1,
               drag_scale: float = 1.0, kernel: str | None = None,
               radius: float | None = None, background=BACKGROUND) -> None:
        check_settings(size, spp, drag_spp, drag_scale, background, kernel, radius)
        self.session: Session = session
        args = {k: v for k, v in (("kernel", kernel), ("radius", radius)) if v is not None}
        self._drawing = False  # inside a draw: a change is drawn by this very frame
        self.gestures = Gestures(session, (float(size[0]), float(size[1])), self._changed,
                                 args, float(drag_scale))
        self.gestures.on_button = self._button
        self.progressive = ProgressiveFrame(self.gestures, 1, 1, background)
        self.spp, self.drag_spp = spp, drag_spp
        self.pacer = Pacer(self._draw)
        #: Refinement starts once no pointer move has come for this long (s).
        self.rest_seconds = REST_SECONDS
        #: While a button is down and the page is on this machine, Dr.Jit renders with one
        #: thread fewer, leaving a core to the browser (:meth:`_share_cores`).
        self.leave_core = True
        self._saved_threads: int | None = None
        self._state_sent: dict | None = None
        self._warmed = False  # the kernels of a drag were compiled (warm_up)
        self.page_is_local = False  # the page runs on this machine (the app, the link)
        if not session.shapes:  # said at once, not after a drag that silently does nothing
            self.gestures.message = ("this scene has no shape with the shadeedit material:"
                                     " nothing to edit (you can orbit)")

    # ------------------------------------------------------------ settings
    @property
    def spp(self) -> int:
        """Samples per pixel a frame is refined to while nothing changes."""
        return self.progressive.spp

    @spp.setter
    def spp(self, value: int) -> None:
        self.progressive.spp = number(value, "spp", lo=1, hi=MAX_SPP, integer=True)

    @property
    def drag_spp(self) -> int:
        """Samples per pixel of the first frame after a change."""
        return self.progressive.drag_spp

    @drag_spp.setter
    def drag_spp(self, value: int) -> None:
        self.progressive.drag_spp = number(value, "drag_spp", lo=1, hi=MAX_SPP, integer=True)

    @property
    def drag_scale(self) -> float:
        """Size of the frames while a button is down, as a fraction of the logical size."""
        return self.gestures.drag_scale

    @drag_scale.setter
    def drag_scale(self, value: float) -> None:
        self.gestures.drag_scale = number(value, "drag_scale", lo=0, hi=1, lo_open=True)

    @property
    def reshade(self) -> bool | str:
        """Drag frames re-shade the view's primary hits and light samples, kept from the
        first frame of the drag, instead of rendering (:mod:`~mi_shadeedit.reshade`):
        "auto" where that estimates what the scene's integrator renders (``direct``), True
        (any integrator: direct light alone while dragging), False (always render)."""
        return self.progressive.reshade

    @reshade.setter
    def reshade(self, value: bool | str) -> None:
        if value not in ("auto", True, False) or isinstance(value, (int, float)) and \
                not isinstance(value, bool):
            raise ShadeEditError(f"reshade must be 'auto', True or False, got {value!r}")
        self.progressive.reshade = value

    @property
    def background(self):
        """Linear colour where no ray hits (None: the scene's, black)."""
        return self.progressive.background

    @background.setter
    def background(self, value) -> None:
        if value is not None:
            check_background(value)
        self.progressive.background = value
        self._changed()

    @property
    def tool(self) -> str:
        """What the left button does on an object: "drag", "scale", "rotate", "split" or
        "square" (keys D, S, T, P, Q)."""
        return self.gestures.tool

    @tool.setter
    def tool(self, name: str) -> None:
        self.gestures.tool = name
        self._send_state_if_changed()

    @property
    def soundness(self) -> bool:
        """Show the soundness report (folds red, stretch blue) over the frames (key F)."""
        return self.gestures.soundness

    @soundness.setter
    def soundness(self, value: bool) -> None:
        self.gestures.soundness = bool(value)
        self._changed()

    @property
    def frame_spp(self) -> int | None:
        """Samples per pixel of the newest frame drawn (None before the first)."""
        return self.progressive.frame_spp

    @property
    def message(self) -> str:
        """The last problem a gesture or command ran into ("" if none)."""
        return self.gestures.message

    @property
    def interacting(self) -> bool:
        """A button is down."""
        return self.gestures.interacting

    @property
    def azimuth(self) -> float:
        """Degrees the view has orbited about :attr:`orbit_center`, around the up axis."""
        return self.gestures.azimuth

    @azimuth.setter
    def azimuth(self, degrees: float) -> None:
        self.gestures.azimuth = number(degrees, "azimuth") % 360.0
        self._changed()

    @property
    def elevation(self) -> float:
        """Degrees the view has orbited up (negative: down)."""
        return self.gestures.elevation

    @elevation.setter
    def elevation(self, degrees: float) -> None:
        from .gestures import MAX_ELEVATION

        self.gestures.elevation = number(degrees, "elevation", lo=-MAX_ELEVATION,
                                         hi=MAX_ELEVATION)
        self._changed()

    @property
    def orbit_center(self) -> np.ndarray:
        """The world point the view orbits about: the object picked last."""
        return self.gestures.orbit_center

    def frame_resolution(self, interacting: bool | None = None) -> tuple[int, int]:
        return self.gestures.frame_resolution(interacting)

    def camera(self, interacting: bool | None = None):
        """The sensor of the current view (orbit and resolution), with an RGBA film."""
        return self.gestures.camera(interacting)

    # ------------------------------------------------------------ what the mouse does
    def handle_event(self, event: dict) -> None:
        """A pointer, key or resize event (as the page sends them)."""
        self.gestures.handle_event(event)
        self._send_state_if_changed()

    def drag_pixels(self, start, end) -> None:
        """A whole drag gesture from view position ``start`` to ``end`` (logical px)."""
        for kind, (x, y) in (("pointer_down", start), ("pointer_move", end),
                             ("pointer_up", end)):
            self.handle_event({"type": kind, "x": x, "y": y, "button": 1, "modifiers": ()})

    def undo(self) -> None:
        """Undo the newest edit and redraw."""
        self.gestures.undo()
        self._send_state_if_changed()

    def redo(self) -> None:
        """Redo the last undone edit and redraw."""
        self.gestures.redo()
        self._send_state_if_changed()

    def reset_view(self) -> None:
        """Back to the scene's own camera."""
        self.gestures.reset_view()

    # ------------------------------------------------------------ frames
    def render(self, interacting: bool | None = None, spp: int | None = None,
               seed: int = 0) -> np.ndarray:
        """The current view as a linear ``(H, W, 3)`` float32 image, in one pass of ``spp``
        samples per pixel (default: ``drag_spp`` while interacting, else ``spp``)."""
        if interacting is not None and not isinstance(interacting, bool):
            raise ShadeEditError(f"interacting must be True, False or None, got {interacting!r}"
                                 " (to write a file: shadeedit render, or"
                                 " mi_shadeedit.fileio.write_image(path, editor.render()))")
        self.gestures.guarded(self.gestures.flush)
        fast = self.interacting if interacting is None else interacting
        if spp is None:
            spp = self.drag_spp if fast else self.spp
        return self.session.render(spp=spp, sensor=self.camera(fast), seed=seed,
                                   background=self.background)

    def get_frame(self) -> np.ndarray | None:
        """The next frame as sRGB ``uint8`` ``(H, W, 3)``, or None (nothing to draw now).

        The newest pointer move is applied first. The first frame after a change has
        ``drag_spp`` samples per pixel; each later call adds a pass with a new seed (the
        average so far is shown) until ``spp`` is reached, and asks for the next draw itself.
        While the pointer moves (a move came less than ``rest_seconds`` ago) a refinement
        pass waits: the call returns None and the pass comes once it rests.
        """
        frame = self._next_frame()
        return None if frame is None else frame[..., :3]

    def request_draw(self) -> None:
        """Draw a frame for the page as soon as it has shown the last."""
        self.pacer.request()

    def _next_frame(self) -> np.ndarray | None:
        """The next frame, sRGB RGBA bytes ``(H, W, 4)``, or None."""
        g, frame = self.gestures, None
        self._drawing = True
        try:
            g.guarded(g.flush)
            pf = self.progressive
            if 0 < pf.sum_spp < pf.spp and self._resting_in() > 0:
                self._schedule_refinement()  # the pointer moves: keep the kernel free for it
                return None
            frame = g.guarded(pf.refine)  # None if the render failed (kept in message)
        finally:
            self._drawing = False
        if frame is None:
            self._send_state_if_changed()
            return None
        if self.frame_spp < self.spp:
            self._schedule_refinement()
        if g.soundness:
            frame = g.guarded(self.progressive.with_soundness, frame)
        return frame

    def _draw(self) -> int | None:
        """The pacer's draw: the next frame, sent; returns its index (None: nothing sent)."""
        t0 = time.perf_counter()
        frame = self._next_frame()
        self._send_state_if_changed()
        if frame is None:
            return None
        if self.progressive.finished and not self.interacting:
            self.pacer.when_idle(self._idle)
        index = self.pacer.sent + 1
        # What the frame shows (the page's time and position of the newest event in it) and
        # how long it took: the browser benchmark's figures.
        header = {"type": "frame", "index": index, "spp": self.frame_spp,
                  "finished": self.frame_spp >= self.spp, "t": self.gestures.event_time,
                  "xy": self.gestures.event_xy,
                  "draw_ms": round((time.perf_counter() - t0) * 1e3, 2)}
        return index if self._send_frame(frame, header) else None

    def _idle(self) -> None:
        """Nothing to draw and no button down: prepare the next drag's first frame (its
        re-shading view, and once a session the kernels of a drag, compiled)."""
        if self.interacting or self.pacer.requested:
            return
        try:
            if not self._warmed:
                self._warmed = True
                warm_up(self)
            self.progressive.prepare()
        except ShadeEditError:
            pass  # a scene the drag cannot start on: the first drag will say why

    def _resting_in(self) -> float:
        return resting_in(self.gestures.moved_at, self.rest_seconds)

    def _schedule_refinement(self) -> None:
        self.pacer.request_later(self._resting_in())

    def _changed(self, restart: bool = True) -> None:
        """What is shown changed: the progressive frame starts again (and is drawn)."""
        if restart:
            self.progressive.restart()
        elif self.progressive.finished:
            return
        if not self._drawing:
            self.request_draw()

    def _button(self, down: bool) -> None:
        self._share_cores(down)

    def _share_cores(self, held: bool) -> None:
        """While a button is down and the page is on this machine, Dr.Jit leaves one core to
        the browser (:attr:`leave_core`); all again when it comes up.

        The browser and the kernel then share the machine: with every core rendering, the
        page's input and painting wait for the kernel's threads, and one thread that lost
        its core holds up each kernel (in the browser on 2 cores: 41-45 ms a move with both
        threads, 34-36 ms with one). Switching costs a few ms, so it happens per gesture.
        """
        if held and self._saved_threads is None and self.leave_core and self.page_is_local:
            n = dr.thread_count()
            if n > 1:
                self._saved_threads = n
                dr.set_thread_count(n - 1)
        elif not held and self._saved_threads is not None:
            dr.set_thread_count(self._saved_threads)
            self._saved_threads = None

    # ------------------------------------------------------------ the page's messages
    def handle_message(self, content: dict) -> None:
        """A message from the page: an event, an acknowledgement or a command."""
        kind = content.get("type")
        if kind == "ack":
            self.pacer.ack(content.get("index"))
        elif kind == "hello":
            self._hello(content)
        elif kind == "command":
            self._command(str(content.get("name", "")), content)
        elif kind in ("pointer_down", "pointer_move", "pointer_up", "key_down", "resize"):
            self.handle_event(content)

    def _hello(self, content: dict) -> None:
        """A page (new, or reloaded) is ready: it gets the state and a whole frame."""
        self._state_sent = None
        self._send_state_if_changed()
        self.pacer.connect()

    def _command(self, name: str, content: dict) -> None:
        commands = {"undo": self.undo, "redo": self.redo, "reset_view": self.reset_view,
                    "soundness": self.gestures.toggle_soundness}
        try:
            if name in commands:
                commands[name]()
            elif name == "tool":
                self.tool = content.get("tool")
            else:
                self._app_command(name, content)
        except ShadeEditError as e:
            self.gestures.message = str(e)
        self._send_state_if_changed()

    def _app_command(self, name: str, content: dict) -> None:
        raise ShadeEditError(f"unknown command {name!r}")

    def state(self) -> dict:
        """What the page shows besides the frame: the tool, undo/redo, the last message."""
        session = self.session
        return {"type": "state", "tool": self.tool, "tools": TOOLS, "soundness": self.soundness,
                "edits": len(session._history),  # noqa: SLF001
                "can_undo": bool(session._history),  # noqa: SLF001
                "can_redo": bool(session._redo_history),  # noqa: SLF001
                "message": self.message, "help": HELP}

    def _send_state_if_changed(self) -> None:
        state = self.state()
        if state != self._state_sent:
            self._state_sent = state
            self._send_state(state)

    # ------------------------------------------------------------ what front ends provide
    def _send_frame(self, rgba: np.ndarray, header: dict) -> bool:
        """Send frame ``rgba`` (H, W, 4 bytes) with ``header``; False if no page took it."""
        raise NotImplementedError

    def _send_state(self, state: dict) -> None:
        raise NotImplementedError


def warm_up(editor: EditorCore) -> None:
    """Compile what a drag runs before the user's first one, off the record: a drag of a
    few pixels on the object under the middle of the view, previewed, re-shaded and taken
    back. The scene, its edits and undo history are as they were (tests/test_widget.py)."""
    g, session = editor.gestures, editor.session
    w, h = g.frame_resolution(False)
    sensor = g.camera(False)
    for fx, fy in ((0.5, 0.5), (0.4, 0.4), (0.6, 0.6), (0.4, 0.6), (0.6, 0.4)):
        pick = session.pick(fx * w - 0.5, fy * h - 0.5, sensor=sensor)
        if pick is not None:
            break
    else:
        return
    drag = session.begin_drag(pick.point, shape=pick.shape, **g.kernel_args)
    try:
        target = session.pick(fx * w + 2.5, fy * h + 1.5, nearest=True, sensor=sensor,
                              shape=pick.shape)
        drag.preview(target.point)
        # The view (traced if it is not yet) and its frame with the drag shown: the kernels
        # of a drag's frames. An edit changes values, not kernels.
        editor.progressive.prepare(force_frame=True)
    finally:
        drag.cancel()


def output_path(text, what: str) -> Path:
    """A path the page typed, checked (expanded ``~``, never empty)."""
    if not isinstance(text, str) or not text.strip():
        raise ShadeEditError(f"{what} needs a file name")
    return Path(os.path.expanduser(text.strip()))
