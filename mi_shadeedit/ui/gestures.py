"""What the mouse and keys do: pointer and key events -> edits of the Session and the view.

A :class:`Gestures` holds the editor's view (its size, the orbit about an object) and the
gesture in progress (a drag of the shading, an operator, an orbit). It adds no edit maths: a
left-drag on an object is :meth:`Session.begin_drag` and its previews, a key is an undo or a
tool. Events are the dicts the editor's front end sends (``mi_shadeedit/ui/static/editor.js``;
logical pixels, y down, buttons 1 left, 2 right, 3 middle).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ..errors import ShadeEditError
from ..fileio import MAX_SIDE
from ..session import Session

#: Degrees of orbit per logical pixel of pointer motion.
ORBIT_DEGREES_PER_PIXEL = 0.5
#: The left button's tools, by key: the paper's drag and Anjyo's highlight operators.
TOOLS = {"d": "drag", "s": "scale", "t": "rotate", "p": "split", "q": "square"}
#: Operator gestures: pixels of pointer motion that double the scale factor, degrees of turn
#: per pixel, and pixels for a full squash.
SCALE_DOUBLING_PIXELS = 60.0
ROTATE_DEGREES_PER_PIXEL = 1.0
SQUARE_FULL_PIXELS = 60.0
#: An operator's radius without an explicit one: this fraction of the object's size.
OPERATOR_RADIUS = 0.5
#: The orbit stops short of the poles, where the camera's up vector degenerates.
MAX_ELEVATION = 85.0
#: Largest editor frame, in screen pixels (width x height): a frame is rendered on every
#: move, and 2048 x 2048 already takes seconds here. A bigger view is refused with a message.
MAX_FRAME_PIXELS = 2048 * 2048
#: Screen pixels per logical pixel the editor renders at, at most (a 4x phone screen
#: renders at 3x).
MAX_PIXEL_RATIO = 3.0


def check_frame_size(width: float, height: float, pixel_ratio: float = 1.0) -> tuple[int, int]:
    """The editor's frame size in screen pixels for a view of ``width`` x ``height`` logical
    pixels; a :class:`ShadeEditError` above :data:`MAX_FRAME_PIXELS`."""
    try:
        w, h, r = float(width), float(height), float(pixel_ratio)
    except (TypeError, ValueError):
        raise ShadeEditError(f"editor size must be numbers, got {width!r} x {height!r}"
                             f" (pixel ratio {pixel_ratio!r})") from None
    if not all(math.isfinite(v) for v in (w, h, r)) or min(w, h) < 8 or r <= 0:
        raise ShadeEditError(f"editor size must be at least 8 x 8 logical pixels with a"
                             f" positive pixel ratio, got {width!r} x {height!r} at"
                             f" {pixel_ratio!r}")
    r = min(max(r, 1.0), MAX_PIXEL_RATIO)
    fw, fh = round(w * r), round(h * r)
    if max(fw, fh) > MAX_SIDE or fw * fh > MAX_FRAME_PIXELS:
        raise ShadeEditError(
            f"editor frame {fw} x {fh} is too large: at most {MAX_FRAME_PIXELS:,} pixels"
            f" (2048 x 2048); make the editor smaller")
    return fw, fh


class Gestures:
    """The view and the gesture in progress, for one :class:`Session`.

    Parameters
    ----------
    session
        What is edited.
    size
        Logical (width, height) of the view.
    changed
        Called whenever what is shown changed (the frame starts again).
    kernel_args
        ``kernel`` and ``radius`` of every new drag (absent: the session's defaults).
    drag_scale
        Size of the frames while a button is down, as a fraction of the logical size.
    """

    def __init__(self, session: Session, size: tuple[float, float],
                 changed: Callable[[], None], kernel_args: dict | None = None,
                 drag_scale: float = 1.0):
        check_frame_size(*size)
        self.session = session
        self.changed = changed
        self.kernel_args = dict(kernel_args or {})
        self.drag_scale = drag_scale
        self.size = (float(size[0]), float(size[1]))
        self.pixel_ratio = 1.0
        self.azimuth = self.elevation = 0.0
        #: World point the camera orbits about: the last object picked (else the default's).
        self.orbit_center = session.center()
        self.base = None  # the camera an orbit about a newly picked object starts from
        self._cameras: dict = {}  # the sensors of the latest views (see camera)
        self.tool = "drag"
        #: Show the soundness report of the shape edited last (key F).
        self.soundness = False
        self.gesture: str | None = None  # "drag" or "orbit" while a button is down
        self.drag = None  # the session's edit in progress, while the left button edits
        self._start = (0.0, 0.0)  # where the button went down (logical px)
        self._last = (0.0, 0.0)
        self.pending: dict | None = None  # the newest pointer move, applied when drawn
        self.moved_at = -math.inf  # time.monotonic() of the newest pointer move
        self.event_time: float | None = None  # the page's timestamp of the newest event
        self.event_xy: tuple[float, float] | None = None  # and its position
        #: Called with True when a button goes down, False when it comes up.
        self.on_button: Callable[[bool], None] = lambda down: None
        self.message = ""  # the last problem a gesture ran into

    # ------------------------------------------------------------ the view
    @property
    def tool(self) -> str:
        """What the left button does on an object: "drag", "scale", "rotate", "split" or
        "square" (keys D, S, T, P, Q)."""
        return self._tool

    @tool.setter
    def tool(self, name: str) -> None:
        if name not in TOOLS.values():
            raise ShadeEditError(f"unknown tool {name!r}; use one of {', '.join(TOOLS.values())}")
        self._tool = name

    @property
    def interacting(self) -> bool:
        """A button is down."""
        return self.gesture is not None

    def resize(self, width: float, height: float, pixel_ratio: float = 1.0) -> None:
        """The page's view is ``width`` x ``height`` logical pixels at ``pixel_ratio``."""
        check_frame_size(width, height, pixel_ratio)
        self.size = (float(width), float(height))
        self.pixel_ratio = min(max(float(pixel_ratio), 1.0), MAX_PIXEL_RATIO)
        self.changed()

    def frame_resolution(self, interacting: bool | None = None) -> tuple[int, int]:
        """Render resolution of a frame: the view's size in screen pixels, or ``drag_scale``
        of its logical size while a button is down (if ``drag_scale < 1``)."""
        fast = self.interacting if interacting is None else interacting
        scale = self.drag_scale if fast and self.drag_scale < 1 else self.pixel_ratio
        return tuple(max(8, round(v * scale)) for v in self.size)

    def camera(self, interacting: bool | None = None, alpha: bool = True):
        """The sensor of the current view (orbit and resolution)."""
        res = self.frame_resolution(interacting)
        center, base = self.orbit_center, self.base
        # Asked for several times a move: the Session's checks of every argument (a 4x4
        # base among them) only when the view changed.
        key = (res, self.azimuth, self.elevation, alpha,
               None if center is None else np.asarray(center, np.float64).tobytes(),
               None if base is None else np.asarray(base, np.float64).tobytes())
        sensor = self._cameras.get(key)
        if sensor is None:
            sensor = self.session.camera(res, self.azimuth, self.elevation, alpha=alpha,
                                         center=center, base=base)
            if len(self._cameras) >= 4:
                self._cameras.clear()
            self._cameras[key] = sensor
        return sensor

    def pixel(self, x: float, y: float) -> tuple[float, float]:
        """Logical view coordinates -> pixel coordinates of the rest-size frame."""
        w, h = self.frame_resolution(False)
        return x / self.size[0] * w - 0.5, y / self.size[1] * h - 0.5

    # ------------------------------------------------------------ commands
    def undo(self) -> None:
        self.guarded(self.flush)
        self.session.undo()
        self.changed()

    def redo(self) -> None:
        self.guarded(self.flush)
        self.session.redo()
        self.changed()

    def reset_view(self) -> None:
        """Back to the scene's own camera."""
        self.guarded(self.flush)
        self.azimuth = self.elevation = 0.0
        self.base, self.orbit_center = None, self.session.center()
        self.changed()

    def toggle_soundness(self) -> None:
        self.soundness = not self.soundness
        self.changed()

    # ------------------------------------------------------------ events
    def handle_event(self, event: dict) -> None:
        """A pointer, key or resize event from the page.

        A pointer move is only recorded (the newest wins) and applied when the next frame is
        drawn (:meth:`flush`); every other event applies it first.
        """
        kind = event.get("event_type") or event.get("type")
        if kind == "pointer_move":
            if self.gesture:
                self.pending = event
                self.moved_at = time.monotonic()
                self.changed()
            return
        self.guarded(self._event, kind, event)

    def _event(self, kind: str, event: dict) -> None:
        if kind in ("pointer_down", "pointer_up", "key_down", "resize"):
            self.flush()
        stamp = event.get("timestamp", event.get("time_stamp"))
        if kind == "resize":
            self.resize(event.get("width"), event.get("height"),
                        event.get("pixel_ratio", event.get("ratio", 1.0)))
        elif kind == "pointer_down":
            self.event_time, self.event_xy = stamp, (event.get("x"), event.get("y"))
            self._pointer_down(event)
        elif kind == "pointer_up" and self.gesture:
            self.event_time, self.event_xy = stamp, (event.get("x"), event.get("y"))
            self._pointer_move(event)
            exact = False
            if self.drag is not None:
                # The scene stays as shown, unless the drag's exact lookup differs from the
                # one shown while it moved (its lattices): then the frame starts again.
                self.drag.commit()
                exact = self.session.last_changed
            self.gesture, self.drag = None, None
            self.on_button(False)
            self.moved_at = -math.inf  # the pointer rests: refinement needs no wait
            if self.drag_scale < 1 or exact:
                self.changed()  # the frame at rest has another resolution or lookup
            else:
                self.changed(restart=False)
        elif kind == "key_down":
            self.event_time = stamp
            self._key(event)

    def guarded(self, fn, *args):
        """Run a gesture step (returns its result); a ShadeEditError takes the gesture back
        and is kept in :attr:`message` (returns None)."""
        try:
            return fn(*args)
        except ShadeEditError as e:
            self.pending = None
            if self.drag is not None:  # a drag that fails is taken back whole
                self.drag.cancel()
            was = self.gesture
            self.gesture, self.drag = None, None
            if was:
                self.on_button(False)
            self.session.apply()
            self.changed()
            self.message = str(e)
            return None

    def flush(self) -> None:
        """Apply the newest pointer move, if one is waiting."""
        event, self.pending = self.pending, None
        if event is not None and self.gesture:
            self.event_time = event.get("timestamp", event.get("time_stamp"))
            self.event_xy = (event.get("x"), event.get("y"))
            self._pointer_move(event)

    def _pointer_down(self, event: dict) -> None:
        x, y = float(event["x"]), float(event["y"])
        self._last = (x, y)
        self.drag = None
        self.message = ""
        pick = self.session.pick(*self.pixel(x, y), sensor=self.camera(False))
        if pick is not None and not np.array_equal(self.session.center(pick.shape),
                                                   self.orbit_center):
            # Orbit about the object under the pointer from the view shown now.
            sensor = self.camera(False)
            self.base = np.array(sensor.world_transform().matrix, np.float64).reshape(4, 4)
            self.azimuth = self.elevation = 0.0
            self.orbit_center = self.session.center(pick.shape)
        if pick is not None and event.get("button", 1) == 1:
            self._start = (x, y)
            args = dict(self.kernel_args)
            if self.tool != "drag":
                args.setdefault("kernel", "wendland")  # the operators' own default
            self.drag = self.session.begin_drag(pick.point, shape=pick.shape, **args)
        self.gesture = "drag" if self.drag is not None else "orbit"
        # The pointer is about to move: a refinement pass of the frame at rest waits, so the
        # gesture's first frame does not queue behind one (~30 ms).
        self.moved_at = time.monotonic()
        self.on_button(True)
        self.changed(restart=self.drag_scale < 1)  # another resolution while the button is down

    def _pointer_move(self, event: dict) -> None:
        x, y = float(event["x"]), float(event["y"])
        if (x, y) == self._last:
            return
        if self.gesture == "orbit":
            dx, dy = x - self._last[0], y - self._last[1]
            self.azimuth = (self.azimuth - dx * ORBIT_DEGREES_PER_PIXEL) % 360.0
            self.elevation = float(np.clip(self.elevation + dy * ORBIT_DEGREES_PER_PIXEL,
                                           -MAX_ELEVATION, MAX_ELEVATION))
        else:
            target = self.session.pick(*self.pixel(x, y), nearest=True,
                                       sensor=self.camera(False), shape=self.drag.shape)
            if self.tool == "drag":
                self.drag.preview(target.point)
            else:
                self.drag.show(self._operator(target.point, x - self._start[0],
                                              y - self._start[1]))
        self._last = (x, y)
        self.changed()

    def _operator(self, point, dx: float, dy: float):
        """The operator the pointer describes: centre where the button went down, its
        parameter from the pointer's motion (logical px) or the surface point under it."""
        from ..edits import Rotate, Scale, Split, Square

        c = np.asarray(self.drag.source)
        along = np.asarray(point) - c
        surface = self.session.shapes[self.drag.shape].surface
        args = {"radius": OPERATOR_RADIUS * surface.size, **self.drag.kernel_args}
        if self.tool == "scale" and dy:
            factor = float(np.clip(2.0 ** (-dy / SCALE_DOUBLING_PIXELS), 1e-3, 1e3))
            return Scale(tuple(c), factor=factor, **args)
        if self.tool == "rotate" and dx:
            return Rotate(tuple(c), angle=dx * ROTATE_DEGREES_PER_PIXEL, **args)
        if np.linalg.norm(along) == 0:
            return None
        if self.tool == "split":
            return Split(tuple(c), direction=tuple(along),
                         separation=2 * float(np.linalg.norm(along)), **args)
        if self.tool == "square":
            strength = min(1.0, math.hypot(dx, dy) / SQUARE_FULL_PIXELS)
            return Square(tuple(c), direction=tuple(along), strength=strength, **args)
        return None

    def _key(self, event: dict) -> None:
        key = str(event.get("key", "")).lower()
        mods = set(event.get("modifiers", ()))
        command = bool(mods & {"Control", "Meta"})
        if command and key == "z" and "Shift" not in mods:
            self.undo()
        elif command and (key == "y" or (key == "z" and "Shift" in mods)):
            self.redo()
        elif key == "r" and not command:
            self.reset_view()
        elif key in TOOLS and not command:
            self.tool = TOOLS[key]
            self.changed(restart=False)  # nothing to render again: the page's toolbar
        elif key == "f" and not command:
            self.toggle_soundness()
