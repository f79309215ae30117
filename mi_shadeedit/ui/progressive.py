"""The editor's frames: progressive refinement, re-shading while a drag moves, and pacing.

:class:`ProgressiveFrame` makes the frame to show: every change (a pointer move, an undo) is
shown at once with ``drag_spp`` samples per pixel, and while nothing changes it keeps adding
passes (new seeds, averaged) up to ``spp``. While a drag moves, its frames are re-shaded from
the hits and light samples traced at its first frame (:mod:`~mi_shadeedit.reshade`).

:class:`Pacer` decides when a frame is drawn: when one was asked for and the page has shown
the last one (one frame in flight, so that each frame shows the newest pointer move), and a
refinement pass only once the pointer has rested.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable

import drjit as dr
import numpy as np

from ..errors import ShadeEditError
from ..frames import opaque, srgb_frame
from ..reshade import Reshade
from ..reshade import supports as reshade_supports
from ..session import check_background
from .gestures import Gestures

#: Linear grey where no ray hits (as in the demo), so the unlit side shows.
BACKGROUND = 0.03
#: Refinement waits until the pointer has rested this long (s): a pointer that moves gets
#: every frame, and a refinement pass never delays the next move.
REST_SECONDS = 0.05
#: Most samples (pixels x spp) in one refinement pass: 4 spp at 384x384, about 30 ms here;
#: a move that comes while a pass renders waits for it.
REFINE_SAMPLES = 4 * 384 * 384


class ProgressiveFrame:
    """The frame of a :class:`Gestures`' view, refined while nothing changes.

    Parameters
    ----------
    gestures
        The view and the gesture in progress.
    spp, drag_spp
        Samples per pixel the frame is refined to, and of its first pass after a change.
    background
        Linear colour where no ray hits (None: the scene's, black).
    """

    def __init__(self, gestures: Gestures, spp: int, drag_spp: int, background=BACKGROUND):
        self.gestures = gestures
        self.session = gestures.session
        self.spp, self.drag_spp, self.background = spp, drag_spp, background
        #: "auto", True or False: see :attr:`mi_shadeedit.widget.Editor.reshade`.
        self.reshade = "auto"
        self._reshade: Reshade | None = None  # the re-shading view of the camera
        # The sum of the passes (flat RGBA film values, Dr.Jit), their samples per pixel, its
        # resolution and its sRGB bytes.
        self._sum = None
        self.sum_spp = 0
        self._sum_res: tuple[int, int] | None = None
        self.frame: np.ndarray | None = None
        #: Samples per pixel of the newest frame made (None before the first).
        self.frame_spp: int | None = None

    @property
    def finished(self) -> bool:
        return self.sum_spp >= self.spp and self.frame is not None

    def restart(self) -> None:
        """What is shown changed: the next frame starts again from one pass."""
        self._sum, self.sum_spp, self.frame = None, 0, None

    def prepare(self, force_frame: bool = False) -> bool:
        """Trace the re-shading view of the next drag now (the pointer rests), so that the
        drag's first frame only shades: True if there was work to do.

        A view's hits and light samples depend on the camera and the geometry alone, which
        edits leave as they are (an edit changes what the BSDF reads at a hit); it is kept
        until the camera changes. ``force_frame`` makes its frame even if it was traced.
        """
        if not self._reshading() or self.drag_spp != 1 or self.spp == 1:
            return False
        sensor = self.gestures.camera(True)
        fresh = self._reshade is None or self._reshade.sensor is not sensor
        if fresh:
            self._reshade = Reshade(self.session.scene, sensor,
                                    [s.shape for s in self.session.shapes.values()])
        if fresh or force_frame:
            self._reshade.frame(self.background_rgb())  # its unedited pixels' bytes, kept
        return fresh

    def refine(self) -> np.ndarray:
        """One more pass; returns the average so far as sRGB bytes ``(H, W, 4)``."""
        res = self.gestures.frame_resolution()
        if self._sum_res != res or self.sum_spp == 0:
            self._sum, self.sum_spp, self._sum_res, self.frame = None, 0, res, None
        done = self.sum_spp
        if done and self.session.unsettled and self.session.settle():
            # The pointer rests: the exact lookup replaces the one shown while it moved.
            self.restart()
            done = 0
        if done >= self.spp and self.frame is not None:
            self.frame_spp = done
            return self.frame
        if done == 0:
            n = min(self.drag_spp, self.spp)
            view = self._reshade_view() if n == 1 < self.spp else None
            if view is not None:
                # A drag's frame: its first pass re-shaded, straight to bytes in one kernel.
                # Its film values are made only if it is refined (by then the scene may
                # have changed, and the pass started over).
                self._sum, self.sum_spp = None, 1
                self.frame_spp = 1
                self.frame = view.frame(self.background_rgb())
                return self.frame
        else:  # double the samples, within what a pass may take
            n = min(self.spp - done, done, max(1, REFINE_SAMPLES // (res[0] * res[1])))
            if self._sum is None:  # the first pass was re-shaded: its film values now
                self._sum = self._reshade.shade()
        # Seeds: one per pass, distinct (the pass's sample offset), so passes average out.
        rgba = self.render_pass(n, seed=done)
        weight = opaque(n)
        self._sum = rgba * weight if self._sum is None else self._sum + rgba * weight
        self.sum_spp = done + n
        self.frame_spp = self.sum_spp
        if self.sum_spp >= self.spp and not dr.all(dr.isfinite(self._sum)):
            raise ShadeEditError("the render produced NaN or Inf values")
        self.frame = srgb_frame(self._sum, self.sum_spp, res, self.background_rgb())
        return self.frame

    def render_pass(self, spp: int, seed: int):
        """One pass of the current view: the film's flat RGBA values (a Dr.Jit Float).

        What :meth:`Session.render` renders (same scene, sensor, spp and seed), kept in
        Dr.Jit: the frame's sum, average, background and sRGB bytes are one small kernel
        instead of four numpy passes over the image.
        """
        import mitsuba as mi

        image = mi.render(self.session.scene, sensor=self.gestures.camera(), spp=spp,
                          seed=seed, integrator=self.session.integrator)
        return image.array

    def _reshade_view(self) -> Reshade | None:
        """The re-shading view of the drag in progress (traced at its first frame), or None
        if frames are rendered (:attr:`reshade` says so). Not dragging, the view traced for
        this camera if there is one: the first pass after a drag, an undo or a redo is the
        same image as rendered, shaded in a fraction of the time (tracing a view for one
        frame would cost what rendering it does)."""
        if not self._reshading():
            return None
        sensor = self.gestures.camera()
        if self.gestures.gesture != "drag":
            view = self._reshade
            return view if view is not None and view.sensor is sensor else None
        if self._reshade is None or self._reshade.sensor is not sensor:
            self._reshade = Reshade(self.session.scene, sensor,
                                    [s.shape for s in self.session.shapes.values()])
        return self._reshade

    def _reshading(self) -> bool:
        if self.reshade == "auto":
            return reshade_supports(self.session.scene)
        return bool(self.reshade)

    def background_rgb(self) -> tuple[float, float, float]:
        """The linear background colour of the frames (black: the scene's own, None)."""
        back = (0.0, 0.0, 0.0) if self.background is None else check_background(self.background)
        back = np.broadcast_to(np.asarray(back, np.float32).ravel(), (3,))
        return tuple(float(v) for v in back)

    def with_soundness(self, frame: np.ndarray) -> np.ndarray:
        """``frame`` (H, W, 4) half covered by the soundness report of the shape edited last:
        folded triangles red, stretch blue (:mod:`~mi_shadeedit.soundness`)."""
        import mitsuba as mi

        from ..soundness import report

        g, session = self.gestures, self.session
        history = session._history  # noqa: SLF001 (the session's own edit order)
        shape = history[-1] if history else session.default_shape
        h, w = frame.shape[:2]
        sensor = session.camera((w, h), g.azimuth, g.elevation, center=g.orbit_center,
                                base=g.base)
        picture = report(session, shape).image(session, sensor=sensor,
                                               background=BACKGROUND, supersample=1)
        overlay = np.asarray(mi.util.convert_to_bitmap(picture), np.uint16)
        out = np.empty_like(frame)
        out[..., :3] = (frame[..., :3].astype(np.uint16) + overlay) // 2
        out[..., 3] = 255
        return out


class Pacer:
    """When to draw: a frame is drawn when one is asked for and the page has shown the last
    (at most ``in_flight`` frames on their way).

    Parameters
    ----------
    draw
        Makes and sends the next frame; returns its index, or None if it drew nothing.
    in_flight
        Frames on their way at most. With one, the next frame is drawn when the page shows
        the last: by then the kernel has read every move sent before the acknowledgement,
        so the frame shows the newest; with two it draws the oldest move still queued.
    """

    def __init__(self, draw: Callable[[], int | None], in_flight: int = 1):
        self.draw, self.in_flight = draw, in_flight
        self.requested = False
        self.sent = 0  # index of the newest frame sent
        self.acked = 0  # the newest frame the page showed
        self.connected = False  # a page is there to show frames
        self._scheduled = False
        self._later = None

    def request(self) -> None:
        """Ask for a frame; it is drawn on the event loop's next turn if the page is ready."""
        self.requested = True
        self._soon()

    def request_later(self, seconds: float) -> None:
        """Ask for a frame in ``seconds`` (a refinement pass once the pointer rests)."""
        if self._later is not None:
            self._later.cancel()
            self._later = None
        if seconds <= 0:
            self.request()
            return
        loop = _loop()
        if loop is not None:
            self._later = loop.call_later(seconds, self._fire_later)

    def _fire_later(self) -> None:
        self._later = None
        self.request()

    def ack(self, index) -> None:
        """The page showed frame ``index``."""
        try:
            index = int(index)
        except (TypeError, ValueError):
            return
        if index > self.acked and index <= self.sent:
            self.acked = index
            self._soon()

    def when_idle(self, fn: Callable[[], None]) -> None:
        """Run ``fn`` on a later turn of the event loop (after what is queued: the frame
        just sent goes out first, events that came meanwhile are handled first)."""
        loop = _loop()
        if loop is not None:
            loop.call_later(0.02, fn)

    def connect(self) -> None:
        """A page connected (or reloaded): nothing is in flight to it, it needs a frame."""
        self.connected = True
        self.acked = self.sent
        self.request()

    def disconnect(self) -> None:
        self.connected = False

    def _soon(self) -> None:
        if self._scheduled:
            return
        loop = _loop()
        if loop is None:  # driven from a script: the caller draws
            return
        self._scheduled = True
        loop.call_soon(self._maybe_draw)

    def _maybe_draw(self) -> None:
        self._scheduled = False
        if self.requested and self.connected and self.sent - self.acked < self.in_flight:
            self.requested = False
            index = self.draw()
            if index is not None:
                self.sent = index


def _loop():
    try:
        return asyncio.get_running_loop()
    except RuntimeError:
        return None


def resting_in(moved_at: float, rest_seconds: float) -> float:
    """Seconds until a pointer that moved at ``moved_at`` (monotonic) counts as resting."""
    if moved_at == -math.inf:
        return -math.inf
    return moved_at + rest_seconds - time.monotonic()
