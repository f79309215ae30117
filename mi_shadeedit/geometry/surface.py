r"""Surfaces: projection of any point to the nearest surface point, and the normal there.

Everything here is in *object space* (the coordinates of the shape's own file). The edit layer
uses only this interface, in numpy (float64):

- :meth:`Surface.project`: proj(Y), the nearest surface point of each Y, as
  :class:`SurfacePoints` (a mesh also says which triangle and where in it);
- :meth:`Surface.normal`: the unit normal at such points (a mesh blends its vertex normals);
- :meth:`Surface.geodesic`: distances along the surface from one surface point (an optional
  distance for drags, so that one part does not leak into a nearby one);
- :meth:`Surface.chart`: a chart around a surface point, in which edits move points (along
  the surface on a mesh, :class:`~mi_shadeedit.geometry.chart.MeshChart`; in the tangent
  frame in space and back by the radial projection on the sphere, :class:`SphereChart`).

:class:`Sphere` is analytic and also works on Dr.Jit arrays (``*_dr`` methods), so that the
plugin can evaluate lookups exactly per shading point on Mitsuba's analytic ``sphere`` shape.
Meshes are :class:`~mi_shadeedit.geometry.mesh.MeshSurface`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..errors import ShadeEditError


@dataclass
class SurfacePoints:
    """Points on a surface: positions, and for a mesh the triangle and barycentrics of each.

    Attributes
    ----------
    p
        ``(N, 3)`` float64 positions.
    face
        ``(N,)`` int64 triangle index per point (meshes), or None.
    bary
        ``(N, 3)`` float64 barycentric coordinates in that triangle (meshes), or None.
    """

    p: np.ndarray
    face: np.ndarray | None = None
    bary: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.p)

    def take(self, index) -> SurfacePoints:
        """The points selected by ``index`` (a mask or an index array)."""
        index = np.asarray(index)
        if index.dtype == bool:
            index = np.flatnonzero(index)
        # np.take: several times faster than fancy indexing of rows in numpy 2.4.
        return SurfacePoints(
            np.take(self.p, index, axis=0),
            None if self.face is None else np.take(self.face, index),
            None if self.bary is None else np.take(self.bary, index, axis=0),
        )

    def put(self, index, other: SurfacePoints) -> None:
        """Overwrite the points at ``index`` with ``other`` (in place)."""
        self.p[index] = other.p
        if self.face is not None:
            self.face[index] = other.face
            self.bary[index] = other.bary

    def copy(self) -> SurfacePoints:
        return SurfacePoints(
            self.p.copy(),
            None if self.face is None else self.face.copy(),
            None if self.bary is None else self.bary.copy(),
        )


class Surface(ABC):
    """A surface in object space: nearest points, normals, charts and (optionally) geodesics.
    """

    #: Name used in messages.
    kind: str = "surface"
    #: The kernel distance of edits that name none (``surface``: along it, in the chart).
    default_distance: str = "surface"
    #: Whether charts are the ambient space, so that moves add up in space (the sphere).
    charts_in_space: bool = False
    #: Whether per-vertex lookups can be interpolated at surface points (:meth:`fold`).
    can_fold: bool = False

    @abstractmethod
    def chart(self, origin, axis, reach: float):
        """A chart around the surface point ``origin`` (``axis``: its first axis, or None),
        complete at least to ``reach`` from it where the surface allows."""

    def make_room_for_chart(self, origin, axis=None, reach: float = np.inf) -> None:
        """Before :meth:`chart` is asked for a chart it may have to build: let go of kept
        charts to make room for it (surfaces that keep none: nothing to do)."""
        return None

    def keeps_chart(self, chart) -> bool:
        """Whether the surface still keeps ``chart`` (one it made); True where it keeps none
        (its charts cost nothing to hold)."""
        return True

    def drag_length(self, a, b) -> float:
        """The length of a drag from ``a`` to ``b`` that its default radius scales with."""
        return float(np.linalg.norm(np.subtract(a, b)))

    def fold(self, points: SurfacePoints, p_field: np.ndarray, n_field: np.ndarray):
        """Per-vertex positions and normals interpolated at surface points (see
        :attr:`can_fold`)."""
        raise ShadeEditError(f"{self.kind} surfaces cannot interpolate vertex values")

    @property
    @abstractmethod
    def size(self) -> float:
        """A characteristic length (for default radii and tolerances)."""

    @abstractmethod
    def project(self, y: np.ndarray) -> SurfacePoints:
        """proj(Y): the nearest surface point to each row of the ``(N, 3)`` array ``y``.

        Points with no unique nearest point (a sphere's centre) come back as NaN.
        """

    @abstractmethod
    def normal(self, points: SurfacePoints) -> np.ndarray:
        """Unit normals ``(N, 3)`` at surface points."""

    def geodesic(self, source: np.ndarray, points: SurfacePoints) -> np.ndarray:
        """Distance along the surface from the surface point ``source`` to each of ``points``.

        ``inf`` where no path exists (another part of the mesh).
        """
        raise ShadeEditError(f"{self.kind} surfaces have no geodesic distance")

    def distance(self, points) -> np.ndarray:
        """Unsigned distance of ``(N, 3)`` points to the surface (inf: no nearest point)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        q = self.project(pts).p
        d = np.linalg.norm(q - pts, axis=1)
        return np.where(np.isnan(d), np.inf, d)

    def project_np(self, points) -> np.ndarray:
        """proj of ``(N, 3)`` points as positions; points with no nearest point are kept."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        q = self.project(pts).p
        return np.where(np.isnan(q), pts, q)


class Sphere(Surface):
    r"""Sphere of centre ``c`` and radius ``r``, parameterised by spherical angles.

    .. math:: u = \phi / 2\pi, \quad v = \theta / \pi, \quad
              p(u, v) = c + r (\sin\theta \cos\phi, \sin\theta \sin\phi, \cos\theta)

    with :math:`\phi \in [0, 2\pi)` measured from +x towards +y and :math:`\theta` from +z.
    Projection is along the ray from the centre: proj(Y) = c + r (Y - c) / |Y - c|.
    """

    kind = "sphere"

    def __init__(self, center=(0.0, 0.0, 0.0), radius: float = 1.0):
        try:
            center = tuple(float(x) for x in center)
            radius = float(radius)
        except (TypeError, ValueError):
            raise ShadeEditError("sphere centre must be 3 numbers and radius a number") from None
        if len(center) != 3 or not all(math.isfinite(x) for x in center):
            raise ShadeEditError(f"sphere centre must be 3 finite numbers, got {center}")
        if not (math.isfinite(radius) and radius > 0):
            raise ShadeEditError(f"sphere radius must be a positive number, got {radius}")
        self.center = center
        self.radius = radius

    def __repr__(self) -> str:
        return f"Sphere(center={self.center}, radius={self.radius})"

    def __eq__(self, other) -> bool:
        return isinstance(other, Sphere) and (self.center, self.radius) == (
            other.center,
            other.radius,
        )

    __hash__ = object.__hash__

    @property
    def size(self) -> float:
        return self.radius

    # ------------------------------------------------------------- numpy
    def project(self, y: np.ndarray) -> SurfacePoints:
        c = np.asarray(self.center)
        d = np.asarray(y, dtype=np.float64) - c
        # Scaled first, so that points as far as 1e300 do not overflow |Y - c|.
        scale = np.abs(d).max(axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            unit = d / scale
            unit /= np.linalg.norm(unit, axis=-1, keepdims=True)
            p = np.where(scale > 0, c + self.radius * unit, np.nan)
        return SurfacePoints(p)

    def normal(self, points: SurfacePoints) -> np.ndarray:
        d = points.p - np.asarray(self.center)
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def geodesic(self, source: np.ndarray, points: SurfacePoints) -> np.ndarray:
        """Great-circle distance r * angle between the directions from the centre."""
        c = np.asarray(self.center)
        a = np.asarray(source, np.float64) - c
        a = a / np.linalg.norm(a)
        b = self.normal(points)
        return self.radius * np.arccos(np.clip(b @ a, -1.0, 1.0))

    # ------------------------------------------------------------- charts
    default_distance = "euclidean"
    charts_in_space = True

    def chart(self, origin, axis=None, reach: float = np.inf) -> SphereChart:
        """The tangent frame at ``origin`` (e1 along ``axis`` projected into the tangent
        plane, else any): coordinates ``(a, b, h)`` of X - O, back by the projection."""
        o = np.asarray(origin, np.float64)
        n = self.normal(SurfacePoints(o[None]))[0]
        t = np.asarray(axis, np.float64) if axis is not None else None
        if t is None or not np.linalg.norm(t - (t @ n) * n) > 0:
            t = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t = t - (t @ n) * n
        e1 = t / np.linalg.norm(t)
        return SphereChart(self, o, np.stack([e1, np.cross(n, e1), n]))

    # ------------------------------------------------------------ Dr.Jit
    # The plugin evaluates lookups per shading point on Mitsuba's analytic sphere, and the
    # vertex map samples the (u, v) parameterisation: both run inside Dr.Jit kernels.
    def _c(self):
        import mitsuba as mi

        return mi.Point3f(*self.center)

    def to_uv(self, p):
        """(u, v) of the surface point nearest to the Dr.Jit point ``p``."""
        import drjit as dr
        import mitsuba as mi

        d = dr.normalize(mi.Vector3f(p - self._c()))
        phi = dr.atan2(d.y, d.x)
        phi = dr.select(phi < 0, phi + dr.two_pi, phi)
        theta = dr.safe_acos(d.z)
        return mi.Point2f(phi * dr.inv_two_pi, theta * dr.inv_pi)

    def normal_from_uv(self, uv):
        """Unit outward normal at ``uv`` (Dr.Jit)."""
        import drjit as dr
        import mitsuba as mi

        sin_phi, cos_phi = dr.sincos(uv.x * dr.two_pi)
        sin_theta, cos_theta = dr.sincos(uv.y * dr.pi)
        return mi.Vector3f(sin_theta * cos_phi, sin_theta * sin_phi, cos_theta)

    def from_uv(self, uv):
        """Surface point at ``uv`` (Dr.Jit)."""
        return self._c() + self.radius * self.normal_from_uv(uv)

    def project_dr(self, y, fallback):
        """proj(Y) on Dr.Jit points; Y = c has no nearest point: keep ``fallback``."""
        import drjit as dr
        import mitsuba as mi

        d = mi.Vector3f(y - self._c())
        n = dr.norm(d)
        return dr.select(n > 0, self._c() + d * (self.radius / n), fallback)

    def normal_dr(self, p):
        """Unit normal at the Dr.Jit surface point ``p``."""
        import drjit as dr
        import mitsuba as mi

        return dr.normalize(mi.Vector3f(p - self._c()))

    def geodesic_dr(self, source, p):
        """Great-circle distance from the Dr.Jit point ``source`` to the surface points ``p``."""
        import drjit as dr

        a = self.normal_dr(source)
        b = self.normal_dr(p)
        return self.radius * dr.safe_acos(dr.clip(dr.dot(a, b), -1, 1))


class SphereChart:
    """The tangent frame at a point O of a sphere, in space: X has coordinates
    ``(a, b, h) = axes (X - O)`` and a chart point q is carried back to the surface by the
    sphere's projection of ``O + axesᵀ q``. A drag's move in it is A - B in space, so an edit
    on the sphere is the paper's ``proj(X + w (A - B))``."""

    dim = 3
    radius = np.inf

    def __init__(self, sphere: Sphere, origin: np.ndarray, axes: np.ndarray):
        self.sphere = sphere
        self.origin = origin
        self.axes = axes

    def covers(self, points: SurfacePoints) -> np.ndarray:
        return np.ones(len(points), bool)

    def coords(self, points: SurfacePoints) -> np.ndarray:
        return (np.asarray(points.p, np.float64) - self.origin) @ self.axes.T

    def to_space(self, moves: np.ndarray) -> np.ndarray:
        """Chart vectors ``(N, 3)`` as vectors in space."""
        return moves @ self.axes

    def carry(self, points: SurfacePoints, coords: np.ndarray, move: np.ndarray
              ) -> SurfacePoints:
        """proj(X + axesᵀ move): the move made in space; X itself where that has no nearest
        point."""
        q = self.sphere.project(np.asarray(points.p, np.float64) + move @ self.axes)
        ok = np.isfinite(q.p).all(axis=1)
        q.p[~ok] = points.p[~ok]
        return q

    def surface_distance(self, coords: np.ndarray, center: np.ndarray) -> np.ndarray:
        """Great-circle distance between chart points (on the sphere)."""
        c = np.asarray(self.sphere.center)
        a = self.origin + coords @ self.axes - c
        b = self.origin + np.asarray(center) @ self.axes - c
        cos = (a @ b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b))
        return self.sphere.radius * np.arccos(np.clip(cos, -1.0, 1.0))

    def border_points(self) -> SurfacePoints:
        return SurfacePoints(np.zeros((0, 3)))

    def vertex_points(self) -> SurfacePoints:
        return SurfacePoints(np.zeros((0, 3)))
