"""The Jupyter editor: drag the shading of an object with the mouse, live (jupyter_rfb).

A user interface over :class:`~mi_shadeedit.session.Session`; it adds no edit maths. Usage::

    from mi_shadeedit.widget import Editor
    editor = Editor("scenes/sphere.xml")
    editor                              # last expression of a cell: shows the widget

Mouse and keys:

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

Frames are progressive: every change (a pointer move, an undo) is shown at once at the widget's
own resolution with ``drag_spp`` samples per pixel, and while nothing changes the editor keeps
adding samples (new seeds, averaged) up to ``spp``, so a crisp image follows as soon as the
pointer rests, button down or not; the finished frame is sent lossless. While a drag moves,
its frames are re-shaded from the hits and light samples traced at its first frame
(:mod:`~mi_shadeedit.reshade`, :attr:`Editor.reshade`). Pointer moves are coalesced: the kernel
applies only the newest one it has read when it draws, and one frame at a time is on its way
to the page. The page side is jupyter_rfb's own front end with a few additions (see
:data:`FRONT_END_ADDITIONS`): it sends pointer moves as they happen (not 20 ms later), shows
the newest frame as soon as it is decoded, no longer fails on printable keys such as R, and,
where it can reach the kernel's direct WebSocket (:mod:`~mi_shadeedit.link`: the browser on
the kernel's machine), sends events and receives raw frames over it instead of the comm.
``benchmarks/bench_browser.py`` measures the whole loop in a real browser.

Everything the mouse does is also a method (:meth:`Editor.drag_pixels`, :meth:`undo`, ...), and
``editor.session`` is the Session underneath, for saving edits or rendering offline.
"""

from __future__ import annotations

import asyncio
import math
import os
import time

import drjit as dr
import numpy as np

from .edits import KERNELS
from .errors import ShadeEditError
from .frames import opaque, srgb_frame
from .link import Link, frame_message
from .reshade import Reshade
from .reshade import supports as reshade_supports
from .session import Session, check_background
from .values import MAX_SPP, number

try:
    from jupyter_rfb import RemoteFrameBuffer
    from jupyter_rfb.widget import JS as _RFB_JS
    from traitlets import Unicode
except ImportError:  # pragma: no cover - exercised only without the extra
    raise ShadeEditError(
        "the Jupyter editor needs jupyter_rfb and JupyterLab: pip install '.[editor]'"
        " in the project's clone"
    ) from None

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
#: Linear grey where no ray hits (as in the demo), so the unlit side shows.
BACKGROUND = 0.03
#: Refinement waits until the pointer has rested this long (s): a pointer that moves gets
#: every frame, and a refinement pass never delays the next move.
REST_SECONDS = 0.05
#: Most samples (pixels x spp) in one refinement pass: 4 spp at 384x384, about 30 ms here;
#: a move that comes while a pass renders waits for it.
REFINE_SAMPLES = 4 * 384 * 384
#: Frames over the direct link: raw 8-bit RGBA, row by row from the top.
RAW_MIMETYPE = "image/x-shadeedit-rgba"
#: JPEG quality of frames still being refined (the finished frame is sent lossless, PNG).
JPEG_QUALITY = 85

#: JavaScript appended to jupyter_rfb 1.0.2's front end (the same ES module, so it sees its
#: classes). Each addition replaces one method; nothing of jupyter_rfb's code is edited.
FRONT_END_ADDITIONS = r"""
// ---- mi_shadeedit's additions to jupyter_rfb's front end ----------------------------------
// 1. jupyter_rfb's 'input' handler of its hidden text field clears `this.focus_el`, which
//    does not exist (the field is `this._focusElement`): every printable key, R included,
//    raised "Cannot set properties of undefined (setting 'value')".
if (!Object.getOwnPropertyDescriptor(BaseRenderView.prototype, 'focus_el')) {
  Object.defineProperty(BaseRenderView.prototype, 'focus_el', {
    get () { return this._focusElement },
    configurable: true
  })
}

// 2. Pointer moves leave at once. jupyter_rfb holds each first move for 20 ms (a trailing
//    throttle), so every move waited. Here a move is sent when it happens; moves that come
//    faster than SHADEEDIT_MOVE_MS apart are merged into the next (the newest position
//    wins), and the kernel applies only the newest move it has read when it draws.
//    While a button is down, moves come from 'pointerrawupdate' where the browser has it
//    (Chromium, on secure pages such as localhost): it fires as the input arrives, where
//    'pointermove' waits for the next animation frame (up to 16 ms).
const SHADEEDIT_MOVE_MS = 8
const SHADEEDIT_RAW = 'onpointerrawupdate' in window
AnywidgetRenderView.prototype.setThrottle = function (throttle) {
  this._wheelThrottle = throttle
  this._moveThrottle = 0 // moves: see onEvent below
}
const _shadeeditRegisterEvents = BaseRenderView.prototype._registerEvents
BaseRenderView.prototype._registerEvents = function () {
  _shadeeditRegisterEvents.call(this)
  if (!SHADEEDIT_RAW) { return }
  this.viewElement.addEventListener('pointerrawupdate', (ev) => {
    if (this._seDown === undefined) { return }
    this.onEvent({
      type: 'pointer_move',
      x: ev.offsetX,
      y: ev.offsetY,
      button: this._seDown,
      buttons: getButtons(ev)[1],
      modifiers: getModifiers(ev),
      ntouches: 0,
      touches: {},
      timestamp: getTimestamp(),
      seRaw: true
    })
  }, { signal: this._abortController.signal })
}
const _shadeeditViewOnEvent = AnywidgetRenderView.prototype.onEvent
AnywidgetRenderView.prototype.onEvent = function (event) {
  const flush = () => {
    if (this._seTimer) { clearTimeout(this._seTimer); this._seTimer = null }
    const move = this._seMove
    this._seMove = null
    if (move) {
      this._seLast = performance.now()
      _shadeeditViewOnEvent.call(this, move)
    }
  }
  if (event.type === 'pointer_move') {
    if (this._seDown === undefined) {
      return // no button down: the editor has no use for it, and the kernel is spared it
    } else if (event.seRaw) {
      delete event.seRaw
    } else if (SHADEEDIT_RAW) {
      return // the same move, already sent from 'pointerrawupdate'
    }
    this._seMove = event
    if (!this._seTimer) {
      const wait = (this._seLast || -1e9) + SHADEEDIT_MOVE_MS - performance.now()
      if (wait <= 0) { flush() } else { this._seTimer = setTimeout(flush, wait) }
    }
    return
  }
  if (event.type === 'pointer_down') { this._seDown = event.button }
  if (event.type === 'pointer_up') { this._seDown = undefined }
  flush() // a held move goes before what follows it (pointer_up, keys)
  _shadeeditViewOnEvent.call(this, event)
}

// 3. Frames: jupyter_rfb waits for an animation frame, then shows the *oldest* frame it has
//    (one per image load) and acknowledges it before it is decoded. Here the newest frame
//    is decoded off-screen at once, older ones are dropped, the view swaps to it when it is
//    ready to paint, and only then is it acknowledged: with one frame in flight
//    (max_buffered_frames = 1) the kernel draws its next frame when the page shows the last.
//    The image element records which frame it shows (data-shadeedit-frame, -spp, and
//    -move-time: the page's time of the newest pointer event in it, in seconds).
RendercanvasAnywidgetModel.prototype._request_animation_frame = function () {
  const newest = this._frames && this._frames[this._frames.length - 1]
  if (newest && newest.seArrived === undefined) { newest.seArrived = performance.now() }
  if (this._seDecoding || !newest) { return }
  const frame = newest
  this._frames = []
  const src = frame.buffers.length > 0
    ? URL.createObjectURL(new Blob([frame.buffers[0].buffer], { type: frame.mimetype }))
    : frame.data_b64
  const show = () => {
    this._seDecoding = false
    if (this._lastSrc === null) { URL.revokeObjectURL(src); return } // closed meanwhile
    URL.revokeObjectURL(this._lastSrc)
    this._lastSrc = src
    const info = frame.shadeedit || {}
    for (const view of this.views) {
      const el = view.viewElement
      if (view._seCanvasEl) { view._seCanvasEl.style.display = 'none' } // the comm's frame
      el.onload = null
      el.dataset.shadeeditFrame = frame.index
      el.dataset.shadeeditArrived = frame.seArrived
      el.dataset.shadeeditSwapped = performance.now()
      if (info.t !== undefined && info.t !== null) { el.dataset.shadeeditMoveTime = info.t }
      if (info.spp !== undefined && info.spp !== null) { el.dataset.shadeeditSpp = info.spp }
      el.src = src
    }
    this._lastFrame = frame
    this._send_response()
    this._request_animation_frame() // a newer frame may have come while this one decoded
  }
  this._seDecoding = true
  const image = new Image()
  image.src = src
  image.decode().then(show, show)
}

// 4. The direct link (mi_shadeedit/link.py): where the kernel serves one and the page can
//    reach it, events go out over it and frames come back over it as raw RGBA pixels, put
//    on a canvas laid over the view's image (events still go to the image beneath). When
//    the link closes, the canvases go and the comm carries everything again.
RendercanvasAnywidgetModel.prototype._seOpenLink = function () {
  if (this._seLinkTried) { return }
  this._seLinkTried = true
  const url = this.anymodel.get('_shadeedit_link')
  if (!url || typeof WebSocket === 'undefined') { return }
  let ws
  try { ws = new WebSocket(url) } catch (e) { return }
  ws.binaryType = 'arraybuffer'
  ws.onopen = () => { this._seLink = ws }
  ws.onmessage = (m) => { if (m.data instanceof ArrayBuffer) { this._seLinkFrame(m.data) } }
  ws.onclose = () => {
    if (this._seLink === ws) { this._seLink = null }
    for (const view of this.views) {
      if (view._seCanvasEl) { view._seCanvasEl.style.display = 'none' }
    }
  }
}
RendercanvasAnywidgetModel.prototype._seLinkFrame = function (data) {
  // A frame is the rectangle (x, y, width, height) of the frame that changed since the last
  // one; the model keeps the whole frame, and each view's canvas takes the rectangle.
  const n = new DataView(data).getUint32(0, true)
  const header = JSON.parse(new TextDecoder().decode(new Uint8Array(data, 4, n)))
  const arrived = performance.now()
  const W = header.frame_width
  const H = header.frame_height
  const { x, y, width: w, height: h } = header
  let image = this._seImage
  if (!image || image.width !== W || image.height !== H) { image = new ImageData(W, H) }
  this._seImage = image
  const rect = new Uint8ClampedArray(data, 4 + n, w * h * 4)
  for (let row = 0; row < h; row++) {
    image.data.set(rect.subarray(row * w * 4, (row + 1) * w * 4), ((y + row) * W + x) * 4)
  }
  const info = header.shadeedit || {}
  for (const view of this.views) {
    view._sePaint(image, x, y, w, h)
    const d = view.viewElement.dataset
    d.shadeeditFrame = header.index
    d.shadeeditArrived = arrived
    d.shadeeditSwapped = performance.now()
    if (info.t !== undefined && info.t !== null) { d.shadeeditMoveTime = info.t }
    if (info.spp !== undefined && info.spp !== null) { d.shadeeditSpp = info.spp }
    view.viewElement.dispatchEvent(new Event('shadeedit-frame', { bubbles: true }))
  }
  this._lastFrame = { index: header.index, timestamp: header.timestamp }
  const ack = JSON.stringify({ type: 'shadeedit_ack', index: header.index })
  if (this._seLink) { this._seLink.send(ack) }
}
BaseRenderView.prototype._sePaint = function (image, x = 0, y = 0, w = image.width,
  h = image.height) {
  const img = this.viewElement
  if (!img || !this.wrapperElement) { return }
  let canvas = this._seCanvasEl
  if (!canvas) {
    canvas = this._seCanvasEl = document.createElement('canvas')
    canvas.className = 'shadeedit-frame'
    Object.assign(canvas.style,
      { position: 'absolute', pointerEvents: 'none', borderRadius: '5px' })
    this.wrapperElement.appendChild(canvas)
  }
  if (canvas.width !== image.width || canvas.height !== image.height ||
      canvas.style.display === 'none') {
    canvas.width = image.width // a new canvas, or one hidden by a comm frame: all of it
    canvas.height = image.height
    x = 0
    y = 0
    w = image.width
    h = image.height
  }
  // Over the image's content box (inside its border), wherever the page laid it out.
  Object.assign(canvas.style, {
    display: 'block',
    left: `${img.offsetLeft + img.clientLeft}px`,
    top: `${img.offsetTop + img.clientTop}px`,
    width: `${img.clientWidth}px`,
    height: `${img.clientHeight}px`
  })
  if (w > 0 && h > 0) { canvas.getContext('2d').putImageData(image, 0, 0, x, y, w, h) }
}
const _shadeeditAddView = RendercanvasAnywidgetModel.prototype.addView
RendercanvasAnywidgetModel.prototype.addView = function (view) {
  _shadeeditAddView.call(this, view)
  this._seOpenLink()
  if (this._seLink && this._seImage) { view._sePaint(this._seImage) }
}
const _shadeeditModelOnEvent = RendercanvasAnywidgetModel.prototype.onEvent
RendercanvasAnywidgetModel.prototype.onEvent = function (event) {
  const ws = this._seLink
  if (ws && ws.readyState === 1 && event.type !== 'close') {
    try { ws.send(JSON.stringify(event)); return } catch (e) { }
  }
  _shadeeditModelOnEvent.call(this, event)
}
"""

#: Names in jupyter_rfb's front end that :data:`FRONT_END_ADDITIONS` relies on.
_FRONT_END_NAMES = ("class BaseRenderView", "class AnywidgetRenderView",
                    "class RendercanvasAnywidgetModel", "_request_animation_frame ()",
                    "_registerEvents ()", "setThrottle (throttle)", "onEvent (event)",
                    "_send_response ()", "function getButtons", "function getModifiers",
                    "function getTimestamp", "addView (view)", "onEvent (event)")


def front_end(base: str = _RFB_JS) -> str:
    """jupyter_rfb's front end with :data:`FRONT_END_ADDITIONS` (unchanged if it lacks what
    they need, e.g. another jupyter_rfb: the editor then works as jupyter_rfb alone does)."""
    if all(name in base for name in _FRONT_END_NAMES):
        return base + "\n" + FRONT_END_ADDITIONS
    return base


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


def _check_settings(size, spp, drag_spp, drag_scale, background, kernel, radius) -> None:
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise ShadeEditError(f"editor size must be (width, height), got {size!r}") from None
    if w < 8 or h < 8:
        raise ShadeEditError(f"editor size must be at least 8x8, got {w}x{h}")
    if int(spp) < 1 or int(drag_spp) < 1:
        raise ShadeEditError(f"spp and drag_spp must be >= 1, got {spp}, {drag_spp}")
    if not 0 < float(drag_scale) <= 1:
        raise ShadeEditError(f"drag_scale must be in (0, 1], got {drag_scale}")
    if background is not None:
        check_background(background)
    if kernel is not None and kernel not in KERNELS:
        raise ShadeEditError(f"unknown kernel {kernel!r}; use one of {', '.join(KERNELS)}")
    if radius is not None and not (isinstance(radius, (int, float)) and 0 < radius < math.inf):
        raise ShadeEditError(f"drag radius must be positive and finite, got {radius!r}")


class Editor(RemoteFrameBuffer):
    """A notebook widget that edits and shows one :class:`Session`.

    Parameters
    ----------
    scene
        A :class:`Session`, or the path of a scene to open one on (``scene_params`` are its
        ``-D`` values).
    size
        Logical (width, height) of the widget in CSS pixels; frames are rendered at the size
        of its image in screen pixels (as the browser reports it).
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

    _esm = front_end()
    #: URL of the kernel's direct link for the page (:mod:`~mi_shadeedit.link`), "" if none.
    _shadeedit_link = Unicode("").tag(sync=True)

    def __new__(cls, scene, size=(384, 384), spp=16, drag_spp=1, drag_scale=1.0, kernel=None,
                radius=None, background=BACKGROUND, **scene_params):
        # Check everything before the widget exists: a half-made ipywidget fails when collected.
        _check_settings(size, spp, drag_spp, drag_scale, background, kernel, radius)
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
        w, h = (int(v) for v in size)
        super().__init__(css_width=f"{w}px", css_height=f"{h}px", resizable=False,
                         quality=JPEG_QUALITY)
        # One frame on its way at a time: the kernel draws the next frame when the page shows
        # the last one. By then it has read every move sent before that (they come ahead of the
        # acknowledgement), so the frame shows the newest; with two in flight it drew the
        # oldest move still queued, a whole frame behind.
        self.max_buffered_frames = 1
        self.session: Session = self._checked_session
        del self._checked_session
        self.spp, self.drag_spp, self.drag_scale = int(spp), int(drag_spp), float(drag_scale)
        self.kernel_args = {k: v for k, v in (("kernel", kernel), ("radius", radius))
                            if v is not None}
        self.background = background
        self.azimuth = self.elevation = 0.0
        #: Logical size of the widget's image and the screen's pixels per logical pixel
        #: (updated by the browser's resize events).
        self.size = (float(w), float(h))
        self.pixel_ratio = 1.0
        self._gesture: str | None = None  # "drag" or "orbit" while a button is down
        self._drag = None  # the session's edit in progress, while the left button edits
        self.tool = "drag"
        #: Show the soundness report (folds red, stretch blue) over the frames (key F).
        self.soundness = False
        self._start = (0.0, 0.0)  # where the button went down (logical px)
        #: World point the camera orbits about: the last object picked (else the default's).
        self.orbit_center = self.session.center()
        self._base = None  # the view an orbit about a newly picked object starts from
        self._last = (0.0, 0.0)
        self._pending: dict | None = None  # the newest pointer move, applied when drawn
        self._moved_at = -math.inf  # time.monotonic() of the newest pointer move
        self._event_time: float | None = None  # the page's timestamp of the newest event
        self._refine_handle = None
        # The progressive frame: the sum of its passes (flat RGBA film values, Dr.Jit), their
        # samples per pixel, its resolution and its sRGB bytes.
        self._sum = None
        self._sum_spp = 0
        self._sum_res: tuple[int, int] | None = None
        self._frame: np.ndarray | None = None
        self._drawing = False  # inside get_frame: a change is drawn by this very frame
        #: Refinement starts once no pointer move has come for this long (s).
        self.rest_seconds = REST_SECONDS
        #: Samples per pixel of the newest frame drawn (None before the first).
        self.frame_spp: int | None = None
        self.message = ""  # the last problem a gesture ran into (shown with self.print)
        self.reshade = "auto"
        self._reshade: Reshade | None = None  # the view of the drag in progress
        self._link_acked = 0  # the newest frame the page acknowledged over the link
        self._link_sent: np.ndarray | None = None  # the last frame sent over it (RGBA)
        #: While a button is down and the browser is on this machine, Dr.Jit renders with
        #: one thread fewer, leaving a core to the browser (:meth:`_share_cores`).
        self.leave_core = True
        self._saved_threads: int | None = None
        self._start_link()

    # ------------------------------------------------------------ settings
    @property
    def spp(self) -> int:
        """Samples per pixel a frame is refined to while nothing changes."""
        return self._spp

    @spp.setter
    def spp(self, value: int) -> None:
        self._spp = number(value, "spp", lo=1, hi=MAX_SPP, integer=True)

    @property
    def drag_spp(self) -> int:
        """Samples per pixel of the first frame after a change."""
        return self._drag_spp

    @drag_spp.setter
    def drag_spp(self, value: int) -> None:
        self._drag_spp = number(value, "drag_spp", lo=1, hi=MAX_SPP, integer=True)

    @property
    def drag_scale(self) -> float:
        """Size of the frames while a button is down, as a fraction of the logical size."""
        return self._drag_scale

    @drag_scale.setter
    def drag_scale(self, value: float) -> None:
        self._drag_scale = number(value, "drag_scale", lo=0, hi=1, lo_open=True)

    @property
    def reshade(self) -> bool | str:
        """Drag frames re-shade the view's primary hits and light samples, kept from the
        first frame of the drag, instead of rendering (:mod:`~mi_shadeedit.reshade`):
        "auto" where that estimates what the scene's integrator renders (``direct``), True
        (any integrator: direct light alone while dragging), False (always render)."""
        return self._reshade_mode

    @reshade.setter
    def reshade(self, value: bool | str) -> None:
        if value not in ("auto", True, False) or isinstance(value, (int, float)) and \
                not isinstance(value, bool):
            raise ShadeEditError(f"reshade must be 'auto', True or False, got {value!r}")
        self._reshade_mode = value

    # ------------------------------------------------------------ frames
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
        return self._gesture is not None

    def frame_resolution(self, interacting: bool | None = None) -> tuple[int, int]:
        """Render resolution of a frame: the widget's size in screen pixels, or
        ``drag_scale`` of its logical size while a button is down (if ``drag_scale < 1``)."""
        fast = self.interacting if interacting is None else interacting
        scale = self.drag_scale if fast and self.drag_scale < 1 else self.pixel_ratio
        return tuple(max(8, round(v * scale)) for v in self.size)

    def camera(self, interacting: bool | None = None):
        """The sensor of the current view (orbit and resolution), with an RGBA film."""
        return self.session.camera(self.frame_resolution(interacting), self.azimuth,
                                   self.elevation, alpha=True, center=self.orbit_center,
                                   base=self._base)

    def render(self, interacting: bool | None = None, spp: int | None = None,
               seed: int = 0) -> np.ndarray:
        """The current view as a linear ``(H, W, 3)`` float32 image, in one pass of ``spp``
        samples per pixel (default: ``drag_spp`` while interacting, else ``spp``)."""
        self._guarded(self._flush)
        fast = self.interacting if interacting is None else interacting
        if spp is None:
            spp = self.drag_spp if fast else self.spp
        return self.session.render(spp=spp, sensor=self.camera(fast), seed=seed,
                                   background=self.background)

    def get_frame(self) -> np.ndarray | None:
        """jupyter_rfb hook: the next frame as sRGB ``uint8`` ``(H, W, 3)``.

        The newest pointer move is applied first. The first frame after a change has
        ``drag_spp`` samples per pixel; each later call adds a pass with a new seed (the
        average so far is shown) until ``spp`` is reached, and asks for the next draw itself.
        While the pointer moves (a move came less than ``rest_seconds`` ago) a refinement
        pass waits: the call returns None (no frame) and the pass comes once it rests. A
        finished frame is sent lossless (PNG), the others as JPEG.
        """
        self._drawing = True
        try:
            self._guarded(self._flush)
            if 0 < self._sum_spp < self.spp and self._resting_in() > 0:
                self._schedule_refinement()  # the pointer moves: keep the kernel free for it
                return None
            frame = self._guarded(self._refine)  # None if the render failed (and was shown)
        finally:
            self._drawing = False
        if frame is None:
            return None
        self.quality = 100 if self.frame_spp >= self.spp else JPEG_QUALITY
        if self.frame_spp < self.spp:
            self._schedule_refinement()
        frame = frame[..., :3]  # a view: the direct link sends the RGBA bytes beneath it
        if self.soundness:
            frame = self._guarded(self._with_soundness, frame)
        return frame

    def _with_soundness(self, frame: np.ndarray) -> np.ndarray:
        """``frame`` half covered by the soundness report of the shape edited last: folded
        triangles red, stretch blue (:mod:`~mi_shadeedit.soundness`)."""
        import mitsuba as mi

        from .soundness import report

        history = self.session._history  # noqa: SLF001 (the session's own edit order)
        shape = history[-1] if history else self.session.default_shape
        h, w = frame.shape[:2]
        sensor = self.session.camera((w, h), self.azimuth, self.elevation,
                                     center=self.orbit_center, base=self._base)
        picture = report(self.session, shape).image(self.session, sensor=sensor,
                                                    background=BACKGROUND, supersample=1)
        overlay = np.asarray(mi.util.convert_to_bitmap(picture), np.uint16)
        return ((frame.astype(np.uint16) + overlay) // 2).astype(np.uint8)

    def _resting_in(self) -> float:
        """Seconds until the pointer counts as resting (<= 0: it rests)."""
        return self._moved_at + self.rest_seconds - time.monotonic()

    def _changed(self) -> None:
        """What is shown changed: the progressive frame starts again (and is drawn)."""
        self._sum, self._sum_spp, self._frame = None, 0, None
        if not self._drawing:
            self.request_draw()

    def _refine(self) -> np.ndarray:
        """One more pass of the progressive frame; returns the average so far: sRGB bytes
        ``(H, W, 4)`` (alpha 255)."""
        res = self.frame_resolution()
        if self._sum_res != res or self._sum_spp == 0:
            self._sum, self._sum_spp, self._sum_res, self._frame = None, 0, res, None
        done = self._sum_spp
        if done and self.session.unsettled and self.session.settle():
            # The pointer rests: the exact lookup replaces the one shown while it moved.
            self._sum, self._sum_spp, self._frame = None, 0, None
            done = 0
        if done >= self.spp and self._frame is not None:
            self.frame_spp = done
            return self._frame
        if done == 0:
            n = min(self.drag_spp, self.spp)
            view = self._reshade_view() if n == 1 < self.spp else None
            if view is not None:
                # A drag's frame: its first pass re-shaded, straight to bytes in one kernel.
                # Its film values are made only if it is refined (by then the scene may
                # have changed, and the pass started over).
                self._sum, self._sum_spp = None, 1
                self.frame_spp = 1
                self._frame = view.frame(self._background_rgb())
                return self._frame
        else:  # double the samples, within what a pass may take
            n = min(self.spp - done, done, max(1, REFINE_SAMPLES // (res[0] * res[1])))
            if self._sum is None:  # the first pass was re-shaded: its film values now
                self._sum = self._reshade.shade()
        # Seeds: one per pass, distinct (the pass's sample offset), so passes average out.
        rgba = self._render_pass(n, seed=done)
        weight = opaque(n)
        self._sum = rgba * weight if self._sum is None else self._sum + rgba * weight
        self._sum_spp = done + n
        self.frame_spp = self._sum_spp
        if self._sum_spp >= self.spp:  # the finished frame (checked once: a reduction each)
            self._check_finite(self._sum)
        self._frame = srgb_frame(self._sum, self._sum_spp, res, self._background_rgb())
        return self._frame

    def _render_pass(self, spp: int, seed: int):
        """One pass of the current view: the film's flat RGBA values (a Dr.Jit Float).

        What :meth:`Session.render` renders (same scene, sensor, spp and seed), kept in
        Dr.Jit: the frame's sum, average, background and sRGB bytes are one small kernel
        instead of four numpy passes over the image.
        """
        import mitsuba as mi

        image = mi.render(self.session.scene, sensor=self.camera(), spp=spp, seed=seed)
        return image.array

    def _reshade_view(self) -> Reshade | None:
        """The re-shading view of the drag in progress (traced at its first frame), or None
        if frames are rendered (not dragging, or :attr:`reshade` says so)."""
        if self._gesture != "drag" or not self._reshading():
            return None
        sensor = self.camera()
        if self._reshade is None or self._reshade.sensor is not sensor:
            self._reshade = Reshade(self.session.scene, sensor,
                                    [s.shape for s in self.session.shapes.values()])
        return self._reshade

    def _reshading(self) -> bool:
        """Whether drag frames are re-shaded (see :attr:`reshade`)."""
        if self.reshade == "auto":
            return reshade_supports(self.session.scene)
        return bool(self.reshade)

    @staticmethod
    def _check_finite(values) -> None:
        import drjit as dr

        if not dr.all(dr.isfinite(values)):
            raise ShadeEditError("the render produced NaN or Inf values")

    def _background_rgb(self) -> tuple[float, float, float]:
        """The linear background colour of the frames (black: the scene's own, None)."""
        back = (0.0, 0.0, 0.0) if self.background is None else check_background(self.background)
        back = np.broadcast_to(np.asarray(back, np.float32).ravel(), (3,))
        return tuple(float(v) for v in back)

    def _schedule_refinement(self) -> None:
        """Ask for the next pass: now, or once the pointer has rested ``rest_seconds``."""
        if self._refine_handle is not None:
            self._refine_handle.cancel()
            self._refine_handle = None
        wait = self._resting_in()
        if wait <= 0:
            self.request_draw()
            return
        try:
            loop = asyncio.get_running_loop()
        except RuntimeError:  # no event loop (driven from a script): the caller draws
            return
        self._refine_handle = loop.call_later(wait, self._refine_later)

    def _refine_later(self) -> None:
        self._refine_handle = None
        if self._sum_spp < self.spp:
            self.request_draw()

    def send(self, content, buffers=None):
        """ipywidgets' send; a frame also carries the page's timestamp of the newest event it
        shows (``t``, seconds on the page's clock) and its samples per pixel (``spp``). Raw
        frames go over the direct link (:meth:`_rfb_send_frame`)."""
        if isinstance(content, dict) and content.get("type") == "framebufferdata":
            content = {**content, "shadeedit": {"t": self._event_time, "spp": self.frame_spp}}
            if content.get("mimetype") == RAW_MIMETYPE:
                # A page gone meanwhile is detached by the link (_link_closed redraws).
                self._link.send(frame_message(content, buffers[0]))
                return
        super().send(content, buffers)

    # ------------------------------------------------------------ the direct link
    def _start_link(self) -> None:
        """Serve the page a direct WebSocket (:mod:`~mi_shadeedit.link`), where this runs in
        a kernel (an asyncio loop) and ``MI_SHADEEDIT_LINK`` is not 0."""
        self._link = Link(self._link_message, self._link_connected, self._link_closed)
        if os.environ.get("MI_SHADEEDIT_LINK", "1") == "0":
            return
        try:
            asyncio.get_running_loop()
        except RuntimeError:  # a script: no page to serve
            return
        try:
            self._link.start()
        except Exception as e:  # no socket here: the comm does it all, as in jupyter_rfb
            self.print(f"shadeedit: the editor's direct link is off ({e}); using the comm")
            return
        self._shadeedit_link = self._link.url

    def _link_message(self, content: dict) -> None:
        if content.get("type") == "shadeedit_ack":
            self._link_acked = max(self._link_acked, int(content.get("index", 0)))
            self._rfb_schedule_maybe_draw()
        elif "type" in content:
            self._rfb_handle_msg(self, content, [])

    def _link_connected(self) -> None:
        self._link_acked = self._rfb_frame_index  # nothing in flight on the link yet
        self._link_sent = None  # a new page: its first frame is whole
        self.request_draw()  # the page's canvas gets a frame at once

    def _link_closed(self) -> None:
        self._share_cores(False)
        self._link_acked = self._rfb_frame_index
        self.request_draw()  # the comm's next frame replaces the canvas

    def _rfb_maybe_draw(self):
        """jupyter_rfb's draw scheduling; over the link, frames in flight are counted from
        the link's own acknowledgements."""
        if not self._link.connected:
            return super()._rfb_maybe_draw()
        in_flight = self._rfb_frame_index - self._link_acked
        if (self._rfb_draw_requested and in_flight < self.max_buffered_frames
                and self._has_visible_views):
            self._rfb_draw_requested = False
            with self._output_context:
                array = self.get_frame()
                if array is not None:
                    self._rfb_send_frame(array)

    def _rfb_send_frame(self, array, is_lossless_redraw=False):
        """Send a frame: raw RGBA pixels over the link where the page is connected (nothing
        to encode or decode, and lossless), else jupyter_rfb's JPEG/PNG over the comm."""
        if not self._link.connected:
            return super()._rfb_send_frame(array, is_lossless_redraw)
        if array.size == 0:
            return
        self._rfb_cancel_lossless_draw()
        self._rfb_frame_index += 1
        self._rfb_last_frame = array
        h, w = array.shape[:2]
        rgba = self._frame
        if rgba is None or rgba.shape != (h, w, 4) or not np.shares_memory(array, rgba):
            rgba = np.empty((h, w, 4), np.uint8)  # not the progressive frame (an overlay)
            rgba[..., :3], rgba[..., 3] = array[..., :3], 255
        # Only the rectangle that changed since the last frame sent (a drag changes the
        # object's pixels alone): fewer bytes to copy, send and put on the canvas.
        x0, y0, x1, y1 = changed_rect(self._link_sent, rgba)
        self._link_sent = rgba
        self.send({"type": "framebufferdata", "mimetype": RAW_MIMETYPE, "frame_width": w,
                   "frame_height": h, "x": x0, "y": y0, "width": x1 - x0, "height": y1 - y0,
                   "index": self._rfb_frame_index, "timestamp": time.time()},
                  [np.ascontiguousarray(rgba[y0:y1, x0:x1]).data])

    def _share_cores(self, held: bool) -> None:
        """While a button is down and the page is on this machine (the link is up), Dr.Jit
        leaves one core to the browser (:attr:`leave_core`); all again when it comes up.

        The browser and the kernel then share the machine: with every core rendering, the
        page's input and painting wait for the kernel's threads, and one thread that lost
        its core holds up each kernel (in the browser on 2 cores: 41-45 ms a move with both
        threads, 34-36 ms with one). Switching costs a few ms, so it happens per gesture.
        """
        if held and self._saved_threads is None and self.leave_core and self._link.connected:
            n = dr.thread_count()
            if n > 1:
                self._saved_threads = n
                dr.set_thread_count(n - 1)
        elif not held and self._saved_threads is not None:
            dr.set_thread_count(self._saved_threads)
            self._saved_threads = None

    def close(self, *args, **kwargs):
        if hasattr(self, "_link"):  # not if __init__ failed before it
            self._share_cores(False)
            self._link.stop()
        super().close(*args, **kwargs)

    # ------------------------------------------------------------ editing
    def _pixel(self, x: float, y: float) -> tuple[float, float]:
        """Logical widget coordinates -> pixel coordinates of the rest-size frame."""
        w, h = self.frame_resolution(False)
        return x / self.size[0] * w - 0.5, y / self.size[1] * h - 0.5

    def drag_pixels(self, start, end) -> None:
        """A whole drag gesture from widget position ``start`` to ``end`` (logical px)."""
        self.handle_event({"event_type": "pointer_down", "x": start[0], "y": start[1],
                           "button": 1, "modifiers": ()})
        self.handle_event({"event_type": "pointer_move", "x": end[0], "y": end[1],
                           "button": 1, "modifiers": ()})
        self.handle_event({"event_type": "pointer_up", "x": end[0], "y": end[1],
                           "button": 1, "modifiers": ()})

    def undo(self) -> None:
        """Undo the newest drag and redraw."""
        self._guarded(self._flush)
        self.session.undo()
        self._changed()

    def redo(self) -> None:
        """Redo the last undone drag and redraw."""
        self._guarded(self._flush)
        self.session.redo()
        self._changed()

    def reset_view(self) -> None:
        """Back to the scene's own camera."""
        self._guarded(self._flush)
        self.azimuth = self.elevation = 0.0
        self._base, self.orbit_center = None, self.session.center()
        self._changed()

    # ------------------------------------------------------------ events
    def handle_event(self, event: dict) -> None:
        """jupyter_rfb hook: pointer, key and resize events from the browser.

        A pointer move is only recorded (the newest wins) and applied when the next frame
        is drawn; every other event applies it first.
        """
        kind = event.get("event_type") or event.get("type")
        if kind == "pointer_move":
            if self._gesture:
                self._pending = event
                self._moved_at = time.monotonic()
                self.request_draw()
            return
        self._guarded(self._event, kind, event)

    def _event(self, kind: str, event: dict) -> None:
        if kind in ("pointer_down", "pointer_up", "key_down", "resize"):
            self._flush()
        stamp = event.get("timestamp", event.get("time_stamp"))
        if kind == "resize":
            size = (max(float(event["width"]), 8.0), max(float(event["height"]), 8.0))
            ratio = float(event.get("pixel_ratio", event.get("ratio", 1.0)))
            self.size, self.pixel_ratio = size, min(max(ratio, 1.0), 4.0)
            self._changed()
        elif kind == "pointer_down":
            self._event_time = stamp
            self._pointer_down(event)
        elif kind == "pointer_up" and self._gesture:
            self._event_time = stamp
            self._pointer_move(event)
            exact = False
            if self._drag is not None:
                # The scene stays as shown, unless the drag's exact lookup differs from the
                # one shown while it moved (its lattices): then the frame starts again.
                self._drag.commit()
                exact = self.session.last_changed
            self._gesture, self._drag = None, None
            self._share_cores(False)
            self._moved_at = -math.inf  # the pointer rests: refinement needs no wait
            if self.drag_scale < 1 or exact:
                self._changed()  # the frame at rest has another resolution or lookup
            elif self._sum_spp < self.spp:
                self.request_draw()
        elif kind == "key_down":
            self._event_time = stamp
            self._key(event)

    def _guarded(self, fn, *args):
        """Run a gesture step (returns its result); a ShadeEditError takes the gesture back
        and is shown (returns None)."""
        try:
            return fn(*args)
        except ShadeEditError as e:
            self._pending = None
            if self._drag is not None:  # a drag that fails is taken back whole
                self._drag.cancel()
            self._gesture, self._drag = None, None
            self._share_cores(False)
            self.session.apply()
            self._changed()
            self.message = str(e)
            self.print(f"shadeedit: {e}")

    def _flush(self) -> None:
        """Apply the newest pointer move, if one is waiting."""
        event, self._pending = self._pending, None
        if event is not None and self._gesture:
            self._event_time = event.get("timestamp", event.get("time_stamp"))
            self._pointer_move(event)

    def _pointer_down(self, event: dict) -> None:
        x, y = float(event["x"]), float(event["y"])
        self._last = (x, y)
        self._drag = None
        self._reshade = None  # traced again at the drag's first frame: the scene may differ
        pick = self.session.pick(*self._pixel(x, y), sensor=self.camera(False))
        if pick is not None and not np.array_equal(self.session.center(pick.shape),
                                                   self.orbit_center):
            # Orbit about the object under the pointer from the view shown now.
            sensor = self.camera(False)
            self._base = np.array(sensor.world_transform().matrix, np.float64).reshape(4, 4)
            self.azimuth = self.elevation = 0.0
            self.orbit_center = self.session.center(pick.shape)
        if pick is not None and event.get("button", 1) == 1:
            self._start = (x, y)
            args = dict(self.kernel_args)
            if self.tool != "drag":
                args.setdefault("kernel", "wendland")  # the operators' own default
            self._drag = self.session.begin_drag(pick.point, shape=pick.shape, **args)
        self._gesture = "drag" if self._drag is not None else "orbit"
        self._share_cores(True)
        if self.drag_scale < 1:
            self._changed()  # frames while the button is down have another resolution

    def _pointer_move(self, event: dict) -> None:
        x, y = float(event["x"]), float(event["y"])
        if (x, y) == self._last:
            return
        if self._gesture == "orbit":
            dx, dy = x - self._last[0], y - self._last[1]
            self.azimuth = (self.azimuth - dx * ORBIT_DEGREES_PER_PIXEL) % 360.0
            self.elevation = float(np.clip(self.elevation + dy * ORBIT_DEGREES_PER_PIXEL,
                                           -MAX_ELEVATION, MAX_ELEVATION))
        else:
            target = self.session.pick(*self._pixel(x, y), nearest=True,
                                       sensor=self.camera(False), shape=self._drag.shape)
            if self.tool == "drag":
                self._drag.preview(target.point)
            else:
                self._drag.show(self._operator(target.point, x - self._start[0],
                                               y - self._start[1]))
        self._last = (x, y)
        self._changed()

    def _operator(self, point, dx: float, dy: float):
        """The operator the pointer describes: centre where the button went down, its
        parameter from the pointer's motion (logical px) or the surface point under it."""
        from .edits import Rotate, Scale, Split, Square

        c = np.asarray(self._drag.source)
        along = np.asarray(point) - c
        surface = self.session.shapes[self._drag.shape].surface
        args = {"radius": OPERATOR_RADIUS * surface.size, **self._drag.kernel_args}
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
        elif key == "f" and not command:
            self.soundness = not self.soundness
            self._changed()
