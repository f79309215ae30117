"""Inputs shared by the benchmarks: points on the unit sphere and random drags on it."""

from __future__ import annotations

import math

import numpy as np

from mi_shadeedit import Drag

#: Length of a benchmark drag |A - B| and its kernel radius (the default 3 |A - B|).
DRAG_LENGTH = 0.15
DRAG_RADIUS = 3 * DRAG_LENGTH


def sphere_points(count: int) -> np.ndarray:
    """``count`` points on the unit sphere in mesh order, as a ``(3, count)`` float32 array.

    The points follow a latitude-longitude grid row by row, like the vertices of a UV-sphere
    mesh: neighbours in memory are neighbours on the surface, as in any real mesh (vectorised
    code that skips work per packet of points depends on that).
    """
    cols = math.ceil(math.sqrt(2 * count))
    rows = math.ceil(count / cols)
    i = np.arange(count)
    theta = np.pi * (i // cols + 0.5) / rows
    phi = 2 * np.pi * (i % cols + 0.5) / cols
    xyz = [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)]
    return np.stack(xyz).astype(np.float32)


def random_drags(count: int, seed: int, length: float = DRAG_LENGTH) -> list[Drag]:
    """``count`` wendland drags with sources uniform on the unit sphere.

    Each target lies ``length`` away along a random tangent direction (then back on the
    sphere); the radius is :data:`DRAG_RADIUS`. Different seeds give the same structure with
    different values: what a moving drag looks like to the code.
    """
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        t = rng.normal(size=3)
        t -= np.dot(t, a) * a
        b = a + length * t / np.linalg.norm(t)
        b /= np.linalg.norm(b)
        out.append(Drag(tuple(a), tuple(b), "wendland", DRAG_RADIUS))
    return out
