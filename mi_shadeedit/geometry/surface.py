"""Surfaces: a (u, v) parameterisation, point <-> (u, v), and projection to the surface.

Everything here is in *object space* (the coordinates of the shape's own file) and works on
Dr.Jit arrays, so that the edit and plugin layers can call it inside their kernels. New surface
kinds (meshes) subclass :class:`Surface`; the edit and plugin code only uses this interface.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import drjit as dr
import mitsuba as mi
import numpy as np

from ..errors import ShadeEditError
from ..variant import ensure_variant


class Surface(ABC):
    """A surface in object space with a (u, v) parameterisation over [0, 1]^2."""

    #: Name used in edit files and plugin parameters.
    kind: str = "surface"

    @abstractmethod
    def to_uv(self, p: mi.Point3f) -> mi.Point2f:
        """(u, v) of the surface point nearest to ``p``."""

    @abstractmethod
    def from_uv(self, uv: mi.Point2f) -> mi.Point3f:
        """Surface point at ``uv``."""

    @abstractmethod
    def normal_from_uv(self, uv: mi.Point2f) -> mi.Vector3f:
        """Unit outward normal at ``uv``."""

    @abstractmethod
    def project(self, y: mi.Point3f, fallback: mi.Point3f) -> mi.Point3f:
        """proj(y): the nearest surface point to ``y``; ``fallback`` where it is undefined."""

    @property
    @abstractmethod
    def size(self) -> float:
        """A characteristic length (for default radii and tolerances)."""

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Unsigned distance of (N, 3) numpy points to the surface."""
        ensure_variant()
        p = mi.Point3f(*np.asarray(points, dtype=np.float32).T)
        q = np.array(self.project(p, mi.Point3f(dr.nan)), dtype=np.float64).T
        d = np.linalg.norm(q - np.asarray(points), axis=1)
        return np.where(np.isnan(d), np.inf, d)  # no nearest point (a sphere's centre)

    def project_np(self, points: np.ndarray) -> np.ndarray:
        """:meth:`project` on (N, 3) numpy points (points where it is undefined are kept)."""
        ensure_variant()
        p = mi.Point3f(*np.asarray(points, dtype=np.float32).T)
        return np.array(self.project(p, p), dtype=np.float64).T


class Sphere(Surface):
    r"""Sphere of centre ``c`` and radius ``r``, parameterised by spherical angles.

    .. math:: u = \phi / 2\pi, \quad v = \theta / \pi, \quad
              p(u, v) = c + r (\sin\theta \cos\phi, \sin\theta \sin\phi, \cos\theta)

    with :math:`\phi \in [0, 2\pi)` measured from +x towards +y and :math:`\theta` from +z.
    """

    kind = "sphere"

    def __init__(self, center=(0.0, 0.0, 0.0), radius: float = 1.0):
        center = tuple(float(x) for x in center)
        if len(center) != 3 or not all(math.isfinite(x) for x in center):
            raise ShadeEditError(f"sphere centre must be 3 finite numbers, got {center}")
        if not (math.isfinite(radius) and radius > 0):
            raise ShadeEditError(f"sphere radius must be a positive number, got {radius}")
        self.center = center
        self.radius = float(radius)

    def __repr__(self) -> str:
        return f"Sphere(center={self.center}, radius={self.radius})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Sphere) and (self.center, self.radius) == (
            other.center,
            other.radius,
        )

    @property
    def size(self) -> float:
        return self.radius

    def _c(self) -> mi.Point3f:
        return mi.Point3f(*self.center)

    def to_uv(self, p: mi.Point3f) -> mi.Point2f:
        d = dr.normalize(mi.Vector3f(p - self._c()))
        phi = dr.atan2(d.y, d.x)
        phi = dr.select(phi < 0, phi + dr.two_pi, phi)
        theta = dr.safe_acos(d.z)
        return mi.Point2f(phi * dr.inv_two_pi, theta * dr.inv_pi)

    def normal_from_uv(self, uv: mi.Point2f) -> mi.Vector3f:
        sin_phi, cos_phi = dr.sincos(uv.x * dr.two_pi)
        sin_theta, cos_theta = dr.sincos(uv.y * dr.pi)
        return mi.Vector3f(sin_theta * cos_phi, sin_theta * sin_phi, cos_theta)

    def from_uv(self, uv: mi.Point2f) -> mi.Point3f:
        return self._c() + self.radius * self.normal_from_uv(uv)

    def project(self, y: mi.Point3f, fallback: mi.Point3f) -> mi.Point3f:
        """proj(Y) = c + r (Y - c) / |Y - c|; Y = c has no nearest point: keep ``fallback``."""
        d = mi.Vector3f(y - self._c())
        n = dr.norm(d)
        return dr.select(n > 0, self._c() + d * (self.radius / n), fallback)
