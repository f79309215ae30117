"""Rendering in passes of bounded work, so Ctrl-C and the progress bar respond within a second.

A render of many samples per pixel is split into passes, each a separate ``mi.render`` call.
Python handles Ctrl-C (SIGINT -> ``KeyboardInterrupt``) only between calls, so each pass does
at most :data:`PASS_SAMPLES` samples (pixels x spp): about half a second of path tracing on
this project's 2-core machine (2.3 million samples per second, ``sphere_area`` at 768^2), a
tenth of that for ``direct``. The first pass has 1 sample per pixel, so the bar can show an
estimate at once; the others have the largest power of two of samples per pixel that fits.

The split depends only on (spp, pixels) — never on timing — and the seeds only on the user's
seed and each pass's *sample offset* (the samples per pixel rendered before it): pass k at
offset o uses ``(seed + o * 0x9E3779B9) mod 2**32``. So the same (scene, seed, spp, size)
gives the same image bit for bit, every pass has its own random numbers, and a 1-sample
render equals ``mi.render(..., seed=seed)``. Images of more than :data:`PASS_SAMPLES` pixels
still need one sample per pixel per pass: Ctrl-C waits for that pass.
"""

from __future__ import annotations

import sys
import threading
import time

import mitsuba as mi
import numpy as np

from .errors import check_interrupted
from .values import MAX_SPP, number

#: Most samples (pixels x spp) of one pass after the first: about 0.5 s of path tracing here.
PASS_SAMPLES = 2**20
#: The progress bar appears once the render has run, or is estimated to run, this long.
BAR_SECONDS = 1.0
#: Odd multiplier (2**32 / golden ratio): distinct offsets give distinct seeds mod 2**32.
_SEED_STEP = 0x9E3779B9


def pass_seed(seed: int, offset: int) -> int:
    """The seed of the pass that starts after ``offset`` samples per pixel (within uint32)."""
    return (seed + offset * _SEED_STEP) % 2**32


def _pixels(sensor) -> int:
    w, h = (int(v) for v in sensor.film().crop_size())
    return w * h


def pass_sizes(spp: int, pixels: int) -> list[int]:
    """Samples per pixel of each pass: 1, then the largest power of two P with
    ``P * pixels <= PASS_SAMPLES`` (at least 1), then what is left as falling powers of two.

    Every pass is a power of two: Mitsuba's film adds a pixel's samples with atomics, and
    where a pass's samples of one pixel are not a power of two (15, 17) they straddle the
    threads' blocks of lanes, so the last bit of a few pixels changed from run to run."""
    if spp <= 1:
        return [spp]
    per_pass = max(1, PASS_SAMPLES // max(pixels, 1))
    per_pass = 1 << (per_pass.bit_length() - 1)
    rest = spp - 1
    left = rest % per_pass
    tail = [1 << b for b in range(left.bit_length() - 1, -1, -1) if left >> b & 1]
    return [1] + [per_pass] * (rest // per_pass) + tail


class _Progress:
    """A tqdm bar shown once a render has run, or will run, over :data:`BAR_SECONDS`."""

    def __init__(self, spp: int, enabled: bool):
        self.spp, self.enabled = spp, enabled
        self.done, self.bar = 0, None
        self.start = time.perf_counter()
        self._lock = threading.Lock()
        # The first pass may itself be long (a huge image, kernels to compile): a timer opens
        # the bar meanwhile.
        self._timer = threading.Timer(BAR_SECONDS, self._open) if enabled else None
        if self._timer is not None:
            self._timer.daemon = True
            self._timer.start()

    def _open(self) -> None:
        with self._lock:
            if self.bar is None and self.enabled:
                from tqdm import tqdm

                self.bar = tqdm(total=self.spp, initial=self.done, unit="spp", desc="render",
                                file=sys.stderr, dynamic_ncols=True)

    def advance(self, n: int, per_spp: float) -> None:
        self.done += n
        if not self.enabled:
            return
        elapsed = time.perf_counter() - self.start
        if self.bar is None and elapsed + per_spp * (self.spp - self.done) > BAR_SECONDS:
            self._open()
        elif self.bar is not None:
            with self._lock:
                self.bar.update(n)

    def close(self, ok: bool) -> None:
        if self._timer is not None:
            self._timer.cancel()
        with self._lock:
            self.enabled = False
            if self.bar is not None:
                self.bar.leave = ok  # an interrupted render erases its bar
                self.bar.close()


def render_passes(scene, sensor, spp: int, seed: int = 0, progress: bool = False,
                  integrator=None, on_pass=None) -> np.ndarray:
    """Render ``scene`` from ``sensor`` with ``spp`` samples per pixel, in passes.

    Parameters
    ----------
    scene, sensor
        A loaded Mitsuba scene and the sensor to render.
    spp
        Samples per pixel, 1 to :data:`MAX_SPP`.
    seed
        Base seed, 0 to 2**32 - 1 (see the module notes for the seeds of the passes).
    progress
        Show a tqdm bar on stderr once the render has taken, or is estimated to take, over a
        second.
    on_pass
        Called after each pass with the samples per pixel done so far and ``spp`` (the
        editor's progress bar).

    Returns
    -------
    numpy.ndarray
        The film's ``(H, W, C)`` float32 image: the passes averaged, weighted by their spp.

    Raises
    ------
    ShadeEditError
        If ``spp`` or ``seed`` is out of range.
    KeyboardInterrupt
        Ctrl-C takes effect at the end of the pass in flight (see :data:`PASS_SAMPLES`).
    """
    spp = number(spp, "spp", lo=1, hi=MAX_SPP, integer=True)
    seed = number(seed, "seed", lo=0, hi=2**32 - 1, integer=True)
    bar = _Progress(spp, progress and spp > 1)
    total, done, ok = None, 0, False
    try:
        for n in pass_sizes(spp, _pixels(sensor)):
            check_interrupted()  # a Ctrl-C that native code swallowed
            t0 = time.perf_counter()
            image = np.array(mi.render(scene, sensor=sensor, spp=n, seed=pass_seed(seed, done),
                                       integrator=integrator))
            seconds = time.perf_counter() - t0
            if spp == 1:
                total = image
            else:
                total = image.astype(np.float64) * n if total is None else total + image * n
            done += n
            bar.advance(n, seconds / n)
            if on_pass is not None:
                on_pass(done, spp)
        ok = True
    finally:
        bar.close(ok)
    return total if spp == 1 else (total / spp).astype(np.float32)
