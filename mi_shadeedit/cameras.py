"""Cameras for a Session: the scene's sensor at another resolution, orbited about a point."""

from __future__ import annotations

import math

import mitsuba as mi
import numpy as np

from .errors import ShadeEditError
from .loading import load_dict
from .values import show

#: An orbiting editor makes a new sensor per frame: keep only the most recent ones.
MAX_CACHED = 16


def checked_resolution(value, what: str = "resolution") -> tuple[int, int]:
    """An image size ``(width, height)``: two integers within the size limits.

    Parameters
    ----------
    value
        A pair of integers (a tuple, list, array or a film's ``crop_size()``).
    what
        Its name in messages (``"resolution"``, ``"sensor's film size"``).

    Raises
    ------
    ShadeEditError
        Naming ``what``, if ``value`` is not two integers, or a side is outside 1 to
        :data:`~mi_shadeedit.fileio.MAX_SIDE`, or there are more than ``MAX_PIXELS`` pixels.
    """
    from .fileio import check_resolution

    try:
        items = None if isinstance(value, str | bytes | dict) else list(value)
    except TypeError:
        items = None
    if items is None or len(items) != 2:
        raise ShadeEditError(f"{what} must be (width, height): two integers, got {show(value)}")
    items = [v.item() if isinstance(v, np.generic) else v for v in items]
    try:
        return check_resolution(*items)
    except ShadeEditError as e:
        raise ShadeEditError(f"{what} {show(tuple(items))}: {e}") from None


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation matrix about the unit ``axis``."""
    x, y, z = axis / np.linalg.norm(axis)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def orbit(to_world: np.ndarray, center, azimuth: float, elevation: float) -> np.ndarray:
    """The camera matrix ``to_world`` (4x4) turned about ``center`` (radians).

    By ``azimuth`` about the camera's up axis, then by ``elevation`` about its right axis:
    the whole frame turns, so what was framed stays framed.
    """
    m = np.asarray(to_world, np.float64)
    center = np.asarray(center, np.float64)
    origin, up = m[:3, 3], m[:3, 1]
    rot = _rotation(up, azimuth)
    v = rot @ (origin - center)
    right = np.cross(v, up)
    if np.linalg.norm(right) > 1e-9 and elevation:
        rot = _rotation(right, elevation) @ rot
    out = np.eye(4)
    out[:3, :3] = rot @ m[:3, :3]
    out[:3, 3] = center + rot @ (origin - center)
    return out


class Cameras:
    """Perspective sensors like the scene's first one, cached by their settings."""

    def __init__(self, sensor: mi.Sensor):
        self.sensor = sensor
        self._cache: dict = {}

    @property
    def resolution(self) -> tuple[int, int]:
        return tuple(int(x) for x in self.sensor.film().crop_size())

    def camera(self, resolution=None, azimuth: float = 0.0, elevation: float = 0.0,
               alpha: bool = False, center=None, base=None) -> mi.Sensor:
        """A sensor at ``resolution``, orbited about ``center`` (world) by the given degrees.

        ``azimuth`` turns about the camera's up axis, ``elevation`` raises it; ``base`` (a
        4x4 camera-to-world matrix) replaces the scene camera's placement before the orbit.
        With ``alpha``, its film also records coverage (RGBA).
        """
        res = (checked_resolution(self.resolution, "the scene's film size") if resolution is None
               else checked_resolution(resolution))
        if (res == self.resolution and not azimuth and not elevation and not alpha
                and base is None):
            return self.sensor
        m = np.array(self.sensor.world_transform().matrix, dtype=np.float64).reshape(4, 4)
        if base is not None:
            m = np.asarray(base, np.float64).reshape(4, 4)
        if center is None:  # no object to orbit about: a point in front of the camera
            center = m[:3, 3] + m[:3, 2]
        center = tuple(float(v) for v in np.asarray(center, np.float64).ravel())
        key = (res, float(azimuth), float(elevation), bool(alpha), center,
               None if base is None else tuple(m.ravel()))
        if key not in self._cache:
            if len(self._cache) >= MAX_CACHED:
                self._cache.pop(next(iter(self._cache)))
            to_world = orbit(m, center, math.radians(azimuth), math.radians(elevation))
            self._cache[key] = self._make(res, to_world, alpha)
        return self._cache[key]

    def _make(self, res, to_world: np.ndarray, alpha: bool) -> mi.Sensor:
        sp = mi.traverse(self.sensor)
        return load_dict({
            "type": "perspective",
            "fov_axis": "x",
            "fov": float(sp["x_fov"][0]),
            "near_clip": float(sp["near_clip"]),
            "far_clip": float(sp["far_clip"]),
            "to_world": mi.ScalarTransform4f(to_world.astype(np.float32)),
            "film": {
                "type": "hdrfilm",
                "width": res[0],
                "height": res[1],
                "pixel_format": "rgba" if alpha else "rgb",
                "rfilter": {"type": "box"},
            },
            "sampler": {"type": "independent"},
        })
