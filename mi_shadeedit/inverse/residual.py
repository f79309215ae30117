"""Where the render differs from what the targets want: the maps new edits start from.

:class:`Residual` holds, per view, the current render and the wanted look, both blurred and
averaged over the object near each pixel, and their difference ``delta`` (positive where the
object should be brighter). The solvable edit kinds (:mod:`.unknowns`) read it to propose
where a new edit begins: peaks of ``delta``, the current highlight, object points under
pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .images import blur
from .targets import View


@dataclass
class ViewResidual:
    """One view's residual maps, ``(H, W)`` luminances."""

    view: View
    local: np.ndarray  # the current render near each pixel, on the object
    want: np.ndarray  # what the view wants there
    delta: np.ndarray  # want - local where it counts (0 elsewhere)
    inside: np.ndarray  # pixels fully on the object

    def peaks(self, values: np.ndarray, count: int, spacing: float) -> list[tuple[int, int]]:
        """Up to ``count`` (x, y) pixels of the largest ``values`` inside the object, at
        least ``spacing`` pixels apart (greedy non-maximum suppression)."""
        v = np.where(self.inside, values, -np.inf)
        h, w = v.shape
        yy, xx = np.mgrid[0:h, 0:w]
        out = []
        for _ in range(count):
            k = int(np.argmax(v))
            y, x = divmod(k, w)
            if not np.isfinite(v[y, x]) or (out and v[y, x] <= 0):
                break
            out.append((x, y))
            v = np.where(np.hypot(yy - y, xx - x) < spacing, -np.inf, v)
        return out

    def matching(self, value: float, near: tuple[int, int]) -> tuple[int, int]:
        """The pixel whose current look is closest to ``value`` (ties: nearest ``near``)."""
        h, w = self.local.shape
        yy, xx = np.mgrid[0:h, 0:w]
        dist = np.hypot(yy - near[1], xx - near[0]) / math.hypot(h, w)
        cost = np.where(self.inside, np.abs(self.local - value) + 0.05 * dist, np.inf)
        y, x = divmod(int(np.argmin(cost)), w)
        return x, y

    @property
    def highlight(self) -> tuple[int, int]:
        """The brightest pixel of the current render on the object."""
        return self.peaks(self.local, 1, 1)[0]

    @property
    def size(self) -> int:
        return max(self.local.shape)


class Residual:
    """The residual of the current renders against every view, and a way to reach the
    surface from its pixels (``pick(view_index, x, y)`` -> object-space point or None)."""

    def __init__(self, views: list[View], images: list[np.ndarray], sigma: float, pick,
                 surface_size: float, fine: float = 1.0):
        self.views = [_view_residual(v, img, sigma) for v, img in zip(views, images,
                                                                        strict=True)]
        #: The same at a fine blur (``fine`` pixels): where a small highlight is.
        self.fine = [_view_residual(v, img, fine) for v, img in zip(views, images,
                                                                     strict=True)]
        self._pick = pick
        self.surface_size = surface_size

    def pick(self, index: int, pixel: tuple[int, int]):
        return self._pick(index, pixel)

    def ranked(self) -> list[int]:
        """View indices, the one with the most to gain first (brighter counts double)."""
        def score(r: ViewResidual) -> float:
            d = r.delta * r.view.weight
            return max(float(d.max()), -0.5 * float(d.min()))

        return sorted(range(len(self.views)), key=lambda i: -score(self.views[i]))


def _view_residual(view: View, img: np.ndarray, sigma: float) -> ViewResidual:
    cover = view.coverage
    norm = np.maximum(blur(cover, sigma), 1e-6)
    local = (blur(cover[..., None] * img, sigma) / norm[..., None]).mean(axis=2)
    if view.kind == "image":
        c = view.weights
        want = (blur(c[..., None] * view.want, sigma).mean(axis=2)
                / np.maximum(blur(c, sigma), 1e-6))
        delta = np.where(c >= 0.999 * c.max(), want - local, 0)
    else:
        want = np.broadcast_to(view.value, img.shape).mean(axis=2)
        delta = view.weights * (want - local)
        sign = np.broadcast_to(view.sign, delta.shape)
        delta = np.where(sign > 0, np.maximum(delta, 0),
                         np.where(sign < 0, np.minimum(delta, 0), delta))
    return ViewResidual(view, local, want, delta, cover >= 1)
