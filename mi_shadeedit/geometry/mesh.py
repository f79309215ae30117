r"""Triangle meshes as :class:`~mi_shadeedit.geometry.surface.Surface`: closest points, normals,
interpolation and geodesic distances, in numpy float64.

proj(Y) is the closest point of the mesh (a triangle and barycentrics in it), the normal there
the renormalised barycentric blend of the triangle's vertex normals, and geodesics come from the
heat method on the mesh with its UV-seam duplicates welded.

Closest points. A BVH picks the triangle; numpy then recomputes the point and its
barycentrics on that triangle in float64 (Ericson's closest point on a triangle,
:func:`closest_points_on_triangles`), so only the triangle's index is read back from the BVH
(reading fcpw's point objects from Python is slow). Measured for this module
(``MeshSurface.project``, the whole call; 2 shared CPU cores, medians of 7 / 41 runs):

==========================================================  ==========  =================
                                                            fcpw 1.2.0  libigl 2.6.3 AABB
==========================================================  ==========  =================
build, Stanford bunny (35,947 vertices, 69,451 triangles)   33 ms       54 ms
1e5 points near the bunny (Gaussian, sigma 2% of diagonal)  357 ms      585 ms
build, lumpy icosphere (163,842 vertices)                   192 ms      392 ms
4,000 points within a drag's reach (r = 0.3) on it          5.5 ms      9.4 ms
==========================================================  ==========  =================

(The tree queries alone for the 1e5 bunny points, earlier on a quieter machine: 168 ms /
270 ms.) fcpw is 1.6-1.7x faster and is the default when it is installed. It works in
float32, though: in about 0.3% of these queries it picks a near-tied neighbour of the nearest
triangle, whose closest point is farther by at most ~5e-8 of the mesh size (measured; points on
the surface still project to themselves to 1e-16). Trying the edge neighbours in float64 fixed
most of these but cost as much as libigl's exact float64 search. ``backend="libigl"`` gives the
exact float64 answer.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ..errors import ShadeEditError
from .chart import MeshChart, build_chart
from .surface import Surface, SurfacePoints
from .topology import BLOCK, MeshTopology, angle_weighted_normals

__all__ = [
    "MeshSurface",
    "closest_points_on_triangles",
    "area_weighted_normals",
    "connected_components",
]

#: Points farther than this many sizes from a mesh have no nearest point here (their
#: products overflow float64): they come back as NaN, which callers report.
MAX_RANGE = 1e12
#: A triangle whose doubled area |ab x ac| is at most this times its longest edge squared
#: (a height under 1e-12 of its length) is degenerate: left out of closest-point queries.
DEGENERATE_RELATIVE_AREA = 1e-12


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def closest_points_on_triangles(
    q: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    r"""Closest point of triangle ``(a[i], b[i], c[i])`` to ``q[i]``, for every row ``i``.

    Ericson, *Real-Time Collision Detection*, 5.1.5: the Voronoi regions of the three
    vertices, then of the three edges, else the interior, from the dot products

    .. math:: d_1 = ab \cdot aq,\ d_2 = ac \cdot aq,\ d_3 = ab \cdot bq,\ d_4 = ac \cdot bq,\
              d_5 = ab \cdot cq,\ d_6 = ac \cdot cq

    and the signed areas :math:`v_a = d_3 d_6 - d_5 d_4`, :math:`v_b = d_5 d_2 - d_1 d_6`,
    :math:`v_c = d_1 d_4 - d_3 d_2` (the interior barycentrics are :math:`v_{a,b,c}` over their
    sum). Triangles must not be degenerate.

    Parameters
    ----------
    q, a, b, c
        ``(N, 3)`` float64 query points and triangle corners.

    Returns
    -------
    p
        ``(N, 3)`` closest points, ``p = bary[:, 0] a + bary[:, 1] b + bary[:, 2] c``.
    bary
        ``(N, 3)`` barycentrics, ``>= 0``, summing to 1.
    """
    ab = b - a
    ac = c - a
    aq = q - a
    bq = q - b
    cq = q - c
    d1, d2 = _dot(ab, aq), _dot(ac, aq)
    d3, d4 = _dot(ab, bq), _dot(ac, bq)
    d5, d6 = _dot(ab, cq), _dot(ac, cq)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    bary = np.empty((len(q), 3))
    with np.errstate(divide="ignore", invalid="ignore"):
        # Interior first; each region below overrides it, the vertex regions last (they win).
        bary[:, 0], bary[:, 1], bary[:, 2] = va, vb, vc
        region = (va <= 0) & (d4 >= d3) & (d5 >= d6)  # edge bc
        if region.any():
            t = (d4 - d3)[region] / ((d4 - d3)[region] + (d5 - d6)[region])
            bary[region] = np.stack([np.zeros_like(t), 1 - t, t], 1)
        region = (vb <= 0) & (d2 >= 0) & (d6 <= 0)  # edge ac
        if region.any():
            t = d2[region] / (d2[region] - d6[region])
            bary[region] = np.stack([1 - t, np.zeros_like(t), t], 1)
        region = (vc <= 0) & (d1 >= 0) & (d3 <= 0)  # edge ab
        if region.any():
            t = d1[region] / (d1[region] - d3[region])
            bary[region] = np.stack([1 - t, t, np.zeros_like(t)], 1)
        bary[(d6 >= 0) & (d5 <= d6)] = (0.0, 0.0, 1.0)  # vertex c
        bary[(d3 >= 0) & (d4 <= d3)] = (0.0, 1.0, 0.0)  # vertex b
        bary[(d1 <= 0) & (d2 <= 0)] = (1.0, 0.0, 0.0)  # vertex a
    np.maximum(bary, 0.0, out=bary)
    bary /= bary.sum(axis=1, keepdims=True)
    p = bary[:, 0:1] * a + bary[:, 1:2] * b + bary[:, 2:3] * c
    return p, bary


def triangle_distance(corners: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance from the point ``q`` ``(3,)`` to each triangle ``(K, 3, 3)``."""
    if not len(corners):
        return np.zeros(0)
    qq = np.broadcast_to(np.asarray(q, np.float64), (len(corners), 3))
    p, _ = closest_points_on_triangles(qq, corners[:, 0], corners[:, 1], corners[:, 2])
    return np.linalg.norm(p - qq, axis=1)


def _normals_from_cross(cross: np.ndarray, faces: np.ndarray, n_vertices: int, fallback):
    corner = faces.ravel()
    total = np.stack(
        [np.bincount(corner, np.repeat(cross[:, k], 3), minlength=n_vertices) for k in range(3)],
        axis=1,
    )
    length = np.linalg.norm(total, axis=1)
    ok = length > 0
    out = np.empty_like(total)
    out[ok] = total[ok] / length[ok, None]
    out[~ok] = np.asarray(fallback, np.float64) / np.linalg.norm(fallback)
    return out


def area_weighted_normals(
    positions: np.ndarray, faces: np.ndarray, fallback=(0.0, 0.0, 1.0)
) -> np.ndarray:
    """Unit vertex normals: the area-weighted mean of the incident triangles' normals.

    The sum over triangles of ab x ac (the unit normal times twice the area), normalised. A
    vertex whose sum vanishes (unreferenced, or only in degenerate triangles) gets ``fallback``.
    """
    positions = np.asarray(positions, np.float64)
    faces = np.asarray(faces, np.int64)
    a, b, c = (positions[faces[:, k]] for k in range(3))
    return _normals_from_cross(np.cross(b - a, c - a), faces, len(positions), fallback)


def connected_components(n_vertices: int, faces: np.ndarray) -> np.ndarray:
    """Component label ``0..K-1`` of each of ``n_vertices`` vertices, linked by ``faces``.

    Hook and compress (Shiloach-Vishkin style): each round links every edge's two roots,
    the larger under the smaller, then halves the pointer paths until every vertex points at
    its root; a few rounds for a mesh. Unreferenced vertices are components of their own.
    """
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    u = faces.ravel()
    v = faces[:, [1, 2, 0]].ravel()
    parent = np.arange(n_vertices)
    while True:
        pu, pv = parent[u], parent[v]
        cross = pu != pv
        if not cross.any():
            break
        lo = np.minimum(pu[cross], pv[cross])
        hi = np.maximum(pu[cross], pv[cross])
        np.minimum.at(parent, hi, lo)
        while True:
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    return np.unique(parent, return_inverse=True)[1].reshape(-1)


class _FcpwTree:
    """fcpw's BVH over the live triangles; only ``primitive_index`` is read back."""

    name = "fcpw"

    def __init__(self, positions: np.ndarray, triangles: np.ndarray):
        import fcpw

        self._fcpw = fcpw
        # float32, with fixed tolerances inside: centre the mesh and scale it to about 1, so
        # that rounding is relative to its size at any size (1e-12 and 1e15 alike).
        self.centre = 0.5 * (positions.min(axis=0) + positions.max(axis=0))
        extent = float(np.abs(positions - self.centre).max())
        self.scale = 1.0 / extent if extent > 0 else 1.0
        scene = fcpw.scene_3D()
        scene.set_object_count(1)
        scene.set_object_vertices(
            np.asfortranarray(((positions - self.centre) * self.scale).astype(np.float32)), 0
        )
        scene.set_object_triangles(np.asfortranarray(triangles.astype(np.int32)), 0)
        scene.build(fcpw.aggregate_type.bvh_surface_area, True)
        self.scene = scene

    def nearest(self, q: np.ndarray) -> np.ndarray:
        interactions = self._fcpw.interaction_3D_list()
        self.scene.find_closest_points(
            np.asfortranarray(((q - self.centre) * self.scale).astype(np.float32)),
            np.full(len(q), np.inf, np.float32),
            interactions,
        )
        return np.fromiter((i.primitive_index for i in interactions), np.int64, len(q))


class _IglTree:
    """libigl's AABB tree over the live triangles (float64)."""

    name = "libigl"

    def __init__(self, positions: np.ndarray, triangles: np.ndarray):
        import igl

        self.positions = np.ascontiguousarray(positions)
        self.triangles = np.ascontiguousarray(triangles, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.positions, self.triangles)

    def nearest(self, q: np.ndarray) -> np.ndarray:
        _, index, _ = self.tree.squared_distance(
            self.positions, self.triangles, np.ascontiguousarray(q)
        )
        return np.asarray(index, np.int64)


_TREES = {"fcpw": _FcpwTree, "libigl": _IglTree}


class MeshSurface(Surface):
    """A triangle mesh in object space.

    Parameters
    ----------
    positions
        ``(V, 3)`` vertex positions (finite).
    faces
        ``(F, 3)`` vertex indices per triangle. Degenerate (zero-area) triangles, non-manifold
        edges and unreferenced vertices are allowed; at least one triangle must have an area.
    normals
        ``(V, 3)`` vertex normals, or None. Missing rows (None, NaN, zero) are computed from the
        geometry (angle-weighted, as Mitsuba computes them); all are stored normalised.
    name
        The mesh's name in messages.
    backend
        Closest points with ``"fcpw"`` (faster; it picks the triangle in float32, so the
        distance can be off by ~5e-8 of the size in a few points in a thousand) or
        ``"libigl"`` (exact in float64). None: fcpw if it is installed, else libigl.

    Attributes
    ----------
    positions, faces, normals
        ``(V, 3)`` float64, ``(F, 3)`` int64, ``(V, 3)`` float64 unit.

    Notes
    -----
    ``face`` in the :class:`SurfacePoints` this class returns always indexes ``faces`` as
    given. The one exception is :meth:`vertex_points` for a vertex no triangle uses: there
    ``face = -1 - vertex`` stands for the bare vertex, which :meth:`normal`,
    :meth:`interpolate` and :meth:`geodesic` understand.
    """

    kind = "mesh"
    default_distance = "surface"
    can_fold = True
    #: Memory the kept charts (one per edit origin, most recently used first) may hold:
    #: several charts of broad edits on a mesh of 1e5 vertices (~10 MB each), one at 1e6
    #: (~80 MB: room is made before the next is built). One is always kept. (256 MB held
    #: three charts at 1e6, 200 MB of the peak of 16 broad drags there.)
    CHART_BUDGET = 96 * 2**20

    def __init__(
        self,
        positions,
        faces,
        normals=None,
        name: str = "mesh",
        backend: str | None = None,
    ):
        self.name = str(name)
        self.positions = self._check_positions(positions)
        self.faces = self._check_faces(faces, len(self.positions))
        #: Twice each triangle's area.
        self.double_areas = np.empty(len(self.faces))
        live = np.empty(len(self.faces), bool)
        for at in range(0, len(self.faces), BLOCK):  # bounded temporaries at any size
            a, b, c = (self.positions[self.faces[at:at + BLOCK, k]] for k in range(3))
            ab, ac, bc = b - a, c - a, c - b
            cross = np.cross(ab, ac)
            double = self.double_areas[at:at + BLOCK] = np.sqrt(_dot(cross, cross))
            edges2 = np.maximum(np.maximum(_dot(ab, ab), _dot(ac, ac)), _dot(bc, bc))
            live[at:at + BLOCK] = double > DEGENERATE_RELATIVE_AREA * edges2
        #: Indices of the non-degenerate triangles: those closest points are searched among.
        self.live_faces = np.flatnonzero(live).astype(np.int64)
        if len(self.live_faces) == 0:
            raise ShadeEditError(
                f"mesh {self.name!r}: all {len(self.faces)} triangles are degenerate (zero "
                "area); it has no surface"
            )
        self.normals = self._make_normals(normals)
        used = np.zeros(len(self.positions), dtype=bool)
        used[self.faces.ravel()] = True
        lo, hi = self.positions[used].min(axis=0), self.positions[used].max(axis=0)
        self._size = 0.5 * float(np.linalg.norm(hi - lo))
        self._centre = 0.5 * (lo + hi)
        if backend is not None and backend not in _TREES:
            raise ShadeEditError(
                f"mesh {self.name!r}: unknown closest-point backend {backend!r} "
                f"(use one of {', '.join(_TREES)})"
            )
        self._backend = backend
        self._tree = None
        self._topology = None
        self._welded: MeshTopology | None = None
        self._charts: OrderedDict[tuple, MeshChart] = OrderedDict()
        #: The newest chart's :attr:`~.chart.MeshChart.nbytes`: room for another as large
        #: is made before a chart is built.
        self._last_chart_bytes = 0
        self._heat = None
        self._distance_fields: OrderedDict[tuple, tuple] = OrderedDict()
        #: How many per-vertex distance fields :meth:`geodesic` keeps (one per source).
        self.distance_cache_size = 8

    # ------------------------------------------------------------ validation
    def _error(self, what: str) -> ShadeEditError:
        return ShadeEditError(f"mesh {self.name!r}: {what}")

    def _check_positions(self, positions) -> np.ndarray:
        try:
            p = np.array(positions, dtype=np.float64)
        except (TypeError, ValueError):
            raise self._error("positions must be a (V, 3) array of numbers") from None
        if p.size == 0:
            raise self._error("has no vertices")
        if p.ndim != 2 or p.shape[1] != 3:
            raise self._error(f"positions must have shape (V, 3), got {p.shape}")
        bad = ~np.isfinite(p).all(axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise self._error(
                f"{int(bad.sum())} vertex positions are NaN or infinite "
                f"(the first: vertex {i} = {p[i].tolist()})"
            )
        return np.ascontiguousarray(p)

    def _check_faces(self, faces, n_vertices: int) -> np.ndarray:
        try:
            f = np.asarray(faces)
        except (TypeError, ValueError):
            raise self._error("faces must be an (F, 3) array of vertex indices") from None
        if f.size == 0:
            raise self._error("has no triangles")
        if f.ndim != 2 or f.shape[1] != 3:
            raise self._error(f"faces must have shape (F, 3), got {f.shape}")
        if f.dtype.kind not in "iu":
            if f.dtype.kind != "f" or not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
                raise self._error(f"face indices must be integers, got dtype {f.dtype}")
        f = np.array(f, dtype=np.int64)
        bad = (f < 0) | (f >= n_vertices)
        if bad.any():
            i = int(np.flatnonzero(bad.any(axis=1))[0])
            raise self._error(
                f"face {i} = {f[i].tolist()} has a vertex index out of range "
                f"(the mesh has {n_vertices} vertices: 0..{n_vertices - 1})"
            )
        return np.ascontiguousarray(f)

    def _make_normals(self, normals) -> np.ndarray:
        if normals is None:  # Mitsuba's rule: angle-weighted
            return angle_weighted_normals(self.positions, self.faces[self.live_faces])
        try:
            n = np.array(normals, dtype=np.float64)
        except (TypeError, ValueError):
            raise self._error("normals must be a (V, 3) array of numbers") from None
        if n.shape != self.positions.shape:
            raise self._error(
                f"normals must have shape {self.positions.shape} like the positions, got {n.shape}"
            )
        with np.errstate(invalid="ignore", over="ignore"):
            length = np.linalg.norm(n, axis=1)
        ok = np.isfinite(length) & (length > 0)
        n[ok] /= length[ok, None]
        if not ok.all():
            computed = angle_weighted_normals(self.positions, self.faces[self.live_faces])
            n[~ok] = computed[~ok]
        return np.ascontiguousarray(n)

    def __repr__(self) -> str:
        return (
            f"MeshSurface({self.name!r}, {len(self.positions)} vertices, "
            f"{len(self.faces)} triangles)"
        )

    @property
    def size(self) -> float:
        """Half the diagonal of the bounding box of the vertices the triangles use."""
        return self._size

    @property
    def backend(self) -> str:
        """The closest-point backend: ``"fcpw"`` (the default if installed) or ``"libigl"``."""
        if self._backend is None:
            try:
                import fcpw  # noqa: F401

                self._backend = "fcpw"
            except ImportError:
                self._backend = "libigl"
        return self._backend

    # ---------------------------------------------------------- closest points
    def _get_tree(self):
        if self._tree is None:
            try:
                self._tree = _TREES[self.backend](self.positions, self.faces[self.live_faces])
            except ImportError:
                raise self._error(
                    "closest points need fcpw or libigl: pip install fcpw (or libigl)"
                ) from None
        return self._tree

    def project(self, y) -> SurfacePoints:
        """Closest mesh point to each row of ``y`` ``(N, 3)``: position, triangle, barycentrics.

        The point and barycentrics are exact in float64 on the chosen triangle; the choice is
        exact with ``backend="libigl"`` and to float32 with fcpw (see the module notes). Rows
        with NaN or infinity come back as NaN (position and barycentrics) on a valid triangle.
        """
        q = np.asarray(y, dtype=np.float64)
        if q.ndim == 1 and q.shape == (3,):
            q = q[None]
        if q.ndim != 2 or q.shape[1] != 3:
            raise self._error(f"project needs (N, 3) points, got shape {q.shape}")
        n = len(q)
        p = np.full((n, 3), np.nan)
        face = np.full(n, self.live_faces[0], dtype=np.int64)
        bary = np.full((n, 3), np.nan)
        if n == 0:
            return SurfacePoints(p, face, bary)
        finite = np.isfinite(q).all(axis=1)
        with np.errstate(over="ignore", invalid="ignore"):
            far = np.abs(q - self._centre).max(axis=1) > MAX_RANGE * max(self._size, 1e-300)
        finite &= ~far
        all_finite = bool(finite.all())
        qf = q if all_finite else q[finite]
        live = self._get_tree().nearest(qf)
        pf, bf = self._closest_on_live(qf, live)
        if all_finite:
            return SurfacePoints(pf, self.live_faces[live], bf)
        p[finite], face[finite], bary[finite] = pf, self.live_faces[live], bf
        return SurfacePoints(p, face, bary)

    def _closest_on_live(self, q: np.ndarray, live: np.ndarray):
        corners = self.faces[self.live_faces[live]]
        v = self.positions
        return closest_points_on_triangles(q, v[corners[:, 0]], v[corners[:, 1]], v[corners[:, 2]])

    # ------------------------------------------------------ values on points
    def _corners(self, face: np.ndarray) -> np.ndarray:
        """``(N, 3)`` vertex indices of each point's triangle; ``(v, v, v)`` for ``-1 - v``."""
        face = np.asarray(face, dtype=np.int64)
        corners = np.take(self.faces, np.maximum(face, 0), axis=0)
        bare = face < 0
        if bare.any():
            corners[bare] = (-1 - face[bare])[:, None]
        return corners

    def _located(self, points: SurfacePoints) -> SurfacePoints:
        """``points`` with triangles and barycentrics (projected if they have none)."""
        if points.face is None or points.bary is None:
            return self.project(points.p)
        return points

    def normal(self, points: SurfacePoints) -> np.ndarray:
        """Unit normals: the barycentric blend of the triangle's vertex normals, renormalised.

        At a vertex (one-hot barycentrics) it is that vertex's stored normal exactly.
        """
        points = self._located(points)
        corners = self._corners(points.face)
        bary = np.asarray(points.bary, np.float64)
        # Columns, contiguous: numpy is slow on rows of three here.
        ct, bt = np.ascontiguousarray(corners.T), np.ascontiguousarray(bary.T)
        n_c = [np.take(self.normals, ct[k], axis=0) for k in range(3)]
        blend = bt[0][:, None] * n_c[0] + bt[1][:, None] * n_c[1] + bt[2][:, None] * n_c[2]
        length = np.sqrt(np.einsum("ij,ij->i", blend, blend))[:, None]
        with np.errstate(invalid="ignore", divide="ignore"):
            out = blend / length
        # At a vertex its own normal exactly; where opposite normals blend to zero, the
        # heaviest corner's.
        vertex_row = (np.maximum(np.maximum(bt[0], bt[1]), bt[2]) == 1.0) | (length[:, 0] == 0)
        if vertex_row.any():
            main = np.argmax(np.nan_to_num(bary[vertex_row], nan=0.0), axis=1)
            out[vertex_row] = np.stack(n_c, 1)[np.flatnonzero(vertex_row), main]
        return out

    def vertex_points(self) -> SurfacePoints:
        """Every vertex as a surface point: ``p`` the vertex, one-hot barycentrics.

        ``face`` is a triangle that uses the vertex (a non-degenerate one if any), so that
        ``normal(vertex_points())`` is ``normals`` bit for bit; ``-1 - v`` for a vertex ``v``
        no triangle uses.
        """
        n_v = len(self.positions)
        face = -1 - np.arange(n_v, dtype=np.int64)
        corner = np.zeros(n_v, dtype=np.int64)
        for subset in (np.arange(len(self.faces)), self.live_faces):  # live ones written last
            for k in range(3):
                face[self.faces[subset, k]] = subset
                corner[self.faces[subset, k]] = k
        bary = np.zeros((n_v, 3))
        bary[np.arange(n_v), corner] = 1.0
        # The positions themselves, not a copy (24 MB at 1e6 vertices), read-only: a write
        # through the points would move the mesh under its closest-point tree.
        p = self.positions.view()
        p.flags.writeable = False
        return SurfacePoints(p, face, bary)

    def interpolate(self, values, points: SurfacePoints) -> np.ndarray:
        """Per-vertex ``values`` ``(V,)`` or ``(V, k)`` at surface points, barycentrically."""
        values = np.asarray(values)
        if values.ndim not in (1, 2) or len(values) != len(self.positions):
            raise self._error(
                f"interpolate needs one value (or row) per vertex, {len(self.positions)}, "
                f"got shape {values.shape}"
            )
        points = self._located(points)
        corners = self._corners(points.face)
        bary = np.asarray(points.bary, np.float64)
        if values.ndim == 1:
            return np.einsum("ij,ij->i", bary, values[corners])
        return np.einsum("ij,ijk->ik", bary, values[corners])

    # ----------------------------------------------------------------- charts
    @property
    def topology(self) -> MeshTopology:
        """The welded connectivity (built on first use)."""
        if self._welded is None:
            live = np.zeros(len(self.faces), bool)
            live[self.live_faces] = True
            self._welded = MeshTopology(self.positions, self.faces, live)
        return self._welded

    @staticmethod
    def _chart_key(origin, axis) -> tuple:
        return (tuple(float(v) for v in np.asarray(origin, np.float64).ravel()),
                None if axis is None else tuple(float(v) for v in np.ravel(axis)))

    def _kept_chart(self, key: tuple, reach: float) -> MeshChart | None:
        cached = self._charts.get(key)
        if cached is not None and (cached.radius >= reach or np.isinf(cached.radius)):
            return cached
        return None

    def chart(self, origin, axis=None, reach: float = np.inf) -> MeshChart:
        """The chart around the surface point nearest ``origin`` (:mod:`.chart`), complete at
        least to ``reach`` (or over the whole part of the mesh it is on). Charts are kept per
        origin and axis, within :attr:`CHART_BUDGET`, and grown when a larger reach is asked
        for."""
        key = self._chart_key(origin, axis)
        cached = self._kept_chart(key, reach)
        if cached is not None:
            self._charts.move_to_end(key)
            return cached
        at = self.project(np.asarray(key[0])[None])
        if not np.isfinite(at.p).all():
            raise self._error(f"a chart origin must be finite, got {list(key[0])}")
        topology = self.topology
        self._charts.pop(key, None)  # too small: the new one replaces it, and is built without it
        self._make_room()
        limit = 1.25 * reach + 2 * topology.edge_length
        while True:
            chart = build_chart(topology, int(at.face[0]), at.bary[0], key[1], limit)
            if chart.radius >= reach or np.isinf(chart.radius):
                break
            # Grow by how far short it fell (paths along a grid's edges run up to ~1.4x the
            # distance in the chart), with 10% to spare: not a fixed 1.5x, which made charts
            # of half a mesh where a third sufficed.
            grow = 1.1 * reach / chart.radius if chart.radius > 0 else 4.0
            limit = max(limit * min(max(grow, 1.15), 4.0), 1.25 * reach)
            chart = None  # the larger one is built without this one held
        chart.key = key  # keeps_chart: one look-up
        self._charts[key] = chart
        self._charts.move_to_end(key)
        self._last_chart_bytes = chart.nbytes
        held = sum(c.nbytes for c in self._charts.values())
        while len(self._charts) > 1 and held > self.CHART_BUDGET:
            held -= self._charts.popitem(last=False)[1].nbytes
        return chart

    def _make_room(self) -> None:
        """Let go of the least recently used charts until one as large as the last one made
        fits in the budget too: a chart over half of a 1e6-vertex mesh is ~200 MB, and the
        old ones would otherwise be held while the new one is built."""
        held = sum(c.nbytes for c in self._charts.values())
        while self._charts and held + self._last_chart_bytes > self.CHART_BUDGET:
            held -= self._charts.popitem(last=False)[1].nbytes

    def make_room_for_chart(self, origin, axis=None, reach: float = np.inf) -> None:
        key = self._chart_key(origin, axis)
        if self._kept_chart(key, reach) is None:
            # A kept chart about this origin that does not reach far enough is replaced by
            # the larger one: let it go before that is built (half a 1e6-vertex mesh's chart
            # held beside the build of one over more).
            self._charts.pop(key, None)
            self._make_room()

    def keeps_chart(self, chart) -> bool:
        return self._charts.get(getattr(chart, "key", None)) is chart

    def drag_length(self, a, b) -> float:
        """The chart distance from ``a`` to ``b``: along the surface (inf: another part)."""
        b_point = self.project(np.asarray(b, np.float64).reshape(1, 3))
        reach = 1.5 * float(np.linalg.norm(np.subtract(a, b))) + self.topology.edge_length
        while True:
            chart = self.chart(a, None, reach)
            c = chart.coords(b_point)[0]
            if np.isfinite(c).all():
                return float(np.linalg.norm(c))
            if np.isinf(chart.radius):
                return np.inf
            reach *= 2

    def fold(self, points: SurfacePoints, p_field: np.ndarray, n_field: np.ndarray):
        """Per-vertex positions and normals ``(V, 3)`` interpolated at surface points (the
        normals renormalised)."""
        corners = self._corners(points.face)
        bary = np.asarray(points.bary, np.float64)
        p = sum(bary[:, k:k + 1] * np.take(p_field, corners[:, k], axis=0) for k in range(3))
        n = sum(bary[:, k:k + 1] * np.take(n_field, corners[:, k], axis=0) for k in range(3))
        length = np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
        zero = np.flatnonzero(length[:, 0] == 0)
        n = n / np.where(length > 0, length, 1)
        if len(zero):  # opposite normals: the heaviest corner's
            main = np.argmax(bary[zero], axis=1)
            n[zero] = n_field[corners[zero, main]]
        return p, n

    # --------------------------------------------------------------- topology
    def _get_topology(self) -> dict:
        """Welded vertices (identical positions merged) and connected components."""
        if self._topology is None:
            # + 0.0 turns -0.0 into 0.0, so that equal coordinates have equal bytes.
            welded_pos, weld = np.unique(self.positions + 0.0, axis=0, return_inverse=True)
            weld = weld.reshape(-1)
            wf = weld[self.faces]
            distinct = (wf[:, 0] != wf[:, 1]) & (wf[:, 1] != wf[:, 2]) & (wf[:, 2] != wf[:, 0])
            wf = wf[distinct]
            welded_components = connected_components(len(welded_pos), wf)
            self._topology = {
                "weld": weld,
                "welded_positions": welded_pos,
                "welded_faces": wf,
                "welded_components": welded_components,
                "components": welded_components[weld],
            }
        return self._topology

    @property
    def components(self) -> np.ndarray:
        """``(V,)`` connected component id per vertex, after welding identical positions.

        Triangles with three distinct welded vertices link them (the same triangles as the
        heat method's mesh); a vertex no such triangle uses is a component of its own.
        """
        return self._get_topology()["components"]

    # --------------------------------------------------------------- geodesics
    def _get_heat(self):
        """The heat-method solver on the welded mesh (built once), and its vertex map."""
        if self._heat is None:
            try:
                import potpourri3d as pp3d
            except ImportError:
                raise self._error(
                    "geodesic distances need potpourri3d: pip install potpourri3d"
                ) from None
            topo = self._get_topology()
            used, compact_faces = np.unique(topo["welded_faces"], return_inverse=True)
            compact_faces = compact_faces.reshape(-1, 3)
            to_compact = np.full(len(topo["welded_positions"]), -1, dtype=np.int64)
            to_compact[used] = np.arange(len(used))
            solver = pp3d.MeshHeatMethodDistanceSolver(
                np.ascontiguousarray(topo["welded_positions"][used]),
                np.ascontiguousarray(compact_faces),
            )
            self._heat = (solver, to_compact[topo["weld"]], len(used))
        return self._heat

    def vertex_geodesic(self, source) -> tuple[np.ndarray, SurfacePoints]:
        """Per-vertex geodesic distance ``(V,)`` from the surface point nearest ``source``.

        Heat method (potpourri3d) from each corner ``v_i`` of the source's triangle:
        ``d(v) = min_i heat_i(v) + |s - v_i|``; ``inf`` in other components. The last
        :attr:`distance_cache_size` sources are cached. Also returns the projected source.
        """
        s = np.asarray(source, dtype=np.float64).reshape(-1)
        if s.shape != (3,) or not np.isfinite(s).all():
            raise self._error(f"a geodesic source must be 3 finite numbers, got {source!r}")
        key = tuple(s.tolist())
        cached = self._distance_fields.get(key)
        if cached is not None:
            self._distance_fields.move_to_end(key)
            return cached
        src = self.project(s[None])
        solver, to_heat, n_heat = self._get_heat()
        corners = self.faces[src.face[0]]
        heat_field = np.full(n_heat, np.inf)
        for v in corners:
            heat_field = np.minimum(
                heat_field,
                solver.compute_distance(int(to_heat[v]))
                + float(np.linalg.norm(src.p[0] - self.positions[v])),
            )
        field = np.full(len(self.positions), np.inf)
        in_heat = to_heat >= 0
        field[in_heat] = heat_field[to_heat[in_heat]]
        components = self.components
        field[components != components[corners[0]]] = np.inf
        result = (field, src)
        self._distance_fields[key] = result
        while len(self._distance_fields) > self.distance_cache_size:
            self._distance_fields.popitem(last=False)
        return result

    def geodesic(self, source, points: SurfacePoints) -> np.ndarray:
        """Distance along the surface from the surface point ``source`` to each of ``points``.

        The per-vertex heat-method distances (:meth:`vertex_geodesic`) interpolated
        barycentrically, never below the straight-line distance (a geodesic is no shorter),
        and exactly the straight-line distance within the source's own triangle. ``inf`` where
        a corner of the point's triangle is in another component than the source. Accurate to
        about an edge length.
        """
        field, src = self.vertex_geodesic(source)
        points = self._located(points)
        corners = self._corners(points.face)
        bary = np.asarray(points.bary, np.float64)
        at_corners = field[corners]
        unreachable = np.isinf(at_corners).any(axis=1)
        d = np.einsum("ij,ij->i", bary, np.where(unreachable[:, None], 0.0, at_corners))
        straight = np.linalg.norm(np.asarray(points.p, np.float64) - src.p[0], axis=1)
        d = np.maximum(d, straight)
        same = np.asarray(points.face) == src.face[0]
        d[same] = straight[same]
        d[unreachable] = np.inf
        return d
