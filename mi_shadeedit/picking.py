"""Picking: which shape, and which point of it, lies under a pixel."""

from __future__ import annotations

import math
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from .errors import ShadeEditError


@dataclass(frozen=True)
class Hit:
    """What a pixel's ray met: the shape (None: nothing) and the world-space point."""

    shape: mi.Shape | None
    point: np.ndarray | None
    ray_origin: np.ndarray
    ray_direction: np.ndarray


def pixel_ray(sensor: mi.Sensor, x: float, y: float):
    """The ray through the centre of pixel (x, y) (x right, y down) of ``sensor``."""
    try:
        x, y = float(x), float(y)
    except (TypeError, ValueError):
        raise ShadeEditError(f"pixel coordinates (x, y) must be numbers, got ({x!r}, {y!r})") \
            from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ShadeEditError(f"pixel coordinates (x, y) must be finite, got ({x}, {y})")
    w, h = (int(v) for v in sensor.film().crop_size())
    # Opaque: a literal pixel position would compile new kernels for every pick.
    position = dr.opaque(mi.Point2f, ((x + 0.5) / w, (y + 0.5) / h))
    ray, _ = sensor.sample_ray(0.0, 0.5, position, mi.Point2f(0.5))
    return ray


def cast(scene: mi.Scene, sensor: mi.Sensor, x: float, y: float, shapes) -> Hit:
    """Intersect pixel (x, y)'s ray with the scene; report which of ``shapes`` it hit."""
    ray = pixel_ray(sensor, x, y)
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    which = [si.shape == mi.ShapePtr(shape) for shape in shapes]
    dr.eval(ray.o, ray.d, si.p, valid, which)  # one kernel, not one per value read
    o, d = np.array(ray.o, np.float64).ravel(), np.array(ray.d, np.float64).ravel()
    if not valid[0]:
        return Hit(None, None, o, d)
    for shape, on in zip(shapes, which, strict=True):
        if on[0]:
            return Hit(shape, np.array(si.p, np.float64).ravel(), o, d)
    return Hit(None, np.array(si.p, np.float64).ravel(), o, d)


def _first_hits(scene: mi.Scene, sensor: mi.Sensor, px: np.ndarray, py: np.ndarray, shapes):
    """For film points (pixel units, x right, y down), which of ``shapes`` (a shape or a
    list) each ray hits first (-1: none of them), and the world hit points."""
    shapes = list(shapes) if isinstance(shapes, (list, tuple)) else [shapes]
    w, h = (int(v) for v in sensor.film().crop_size())
    position = mi.Point2f(((np.asarray(px, np.float64) + 0.5) / w).astype(np.float32),
                          ((np.asarray(py, np.float64) + 0.5) / h).astype(np.float32))
    n = len(px)
    ray, _ = sensor.sample_ray(dr.zeros(mi.Float, n), dr.full(mi.Float, 0.5, n), position,
                               dr.full(mi.Point2f, 0.5, n))
    si = scene.ray_intersect(ray)
    valid = si.is_valid()
    which = np.full(n, -1, np.int64)
    for k, shape in enumerate(shapes):
        which[np.array(valid & (si.shape == mi.ShapePtr(shape)), bool)] = k
    return which, np.array(si.p, np.float64).T.reshape(n, 3)


def nearest_on_screen(scene: mi.Scene, sensor: mi.Sensor, x: float, y: float, shapes
                      ) -> tuple[np.ndarray, mi.Shape] | None:
    """The visible point nearest the pixel (x, y) on screen of ``shapes`` (one shape or a
    list): the world point and the shape it is on.

    A drag that ends off its object goes there: for a pointer just past the silhouette, the
    silhouette, never a point across the object. Pixel centres in growing windows around the
    pointer find the nearest pixel that shows one of the shapes; the silhouette between it
    and the pointer is then found along that segment to 1/4096 of its length. None: no shape
    shows in the image.
    """
    shapes = list(shapes) if isinstance(shapes, (list, tuple)) else [shapes]
    w, h = (int(v) for v in sensor.film().crop_size())
    cx, cy = int(np.floor(x)), int(np.floor(y))
    radius = 8
    while True:
        xs = np.arange(max(cx - radius, 0), min(cx + radius, w - 1) + 1)
        ys = np.arange(max(cy - radius, 0), min(cy + radius, h - 1) + 1)
        gx, gy = (g.ravel() for g in np.meshgrid(xs, ys))
        if len(gx):
            which, _ = _first_hits(scene, sensor, gx, gy, shapes)
            on = which >= 0
            if on.any():
                d2 = (gx - x) ** 2 + (gy - y) ** 2
                best = np.flatnonzero(on)[np.argmin(d2[on])]
                break
        if cx - radius <= 0 and cy - radius <= 0 and cx + radius >= w - 1 \
                and cy + radius >= h - 1:  # the window held the whole image
            return None
        radius *= 4
    shape = shapes[which[best]]  # then the silhouette of that one
    tx, ty = float(gx[best]), float(gy[best])
    lo, hi = 0.0, 1.0  # the segment from the pointer (t = 0) to the pixel that hits (t = 1)
    for _ in range(2):
        t = np.linspace(lo, hi, 65)
        which, points = _first_hits(scene, sensor, x + t * (tx - x), y + t * (ty - y), shape)
        on = which >= 0
        first = int(np.argmax(on)) if on.any() else len(t) - 1
        lo, hi, point = t[max(first - 1, 0)], t[first], points[first]
        if first == 0:
            break
    return point, shape
