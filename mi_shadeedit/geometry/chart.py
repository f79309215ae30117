r"""Charts of a mesh around a point, and walks along the surface in them.

An edit moves points *along* the surface, never through space. Each edit works in a chart of
the surface around its own origin O: a discrete exponential map (Schmidt, Grimm and Wyvill
2006, *Interactive decal compositing with discrete exponential maps*) that gives every vertex
within reach 2D coordinates :math:`u(v)` with :math:`u(O) = 0`, distances from O along the
surface and directions from O as seen in its tangent plane. A point X in a face has the
barycentric blend of its corners' coordinates, so the chart is a continuous, piecewise-linear
map of the surface patch into the plane.

A move by the 2D vector :math:`\Delta` takes X to the surface point whose chart coordinates
are :math:`u(X) + \Delta`, found by walking the straight chart segment from X face by face
(:func:`walk`): the walk follows the mesh's own adjacency, so it never leaves the surface,
and since the chart is continuous so is every edit built on it. A drag from A to B works in
A's chart, so the move :math:`u(A) - u(B)` takes B exactly to A.

The chart (Schmidt et al.'s construction, vectorised): shortest paths along edges from O give
each vertex a parent; O's own face is unfolded isometrically into the plane; every other vertex
q is placed from its parent p by the edge vector q - p projected into p's tangent plane,
rescaled to its length and written in p's frame, the frame carried from parent to child by
the minimal rotation between their normals. Vertices are placed a generation at a time.
"""

from __future__ import annotations

import numpy as np

from ..errors import ShadeEditError
from .surface import SurfacePoints
from .topology import BLOCK, MeshTopology, cross

__all__ = ["MeshChart", "build_chart", "walk_numpy"]

#: Barycentric slack when deciding that a walk's target lies in the current face.
INSIDE_EPS = 1e-12
#: Vertices of a pointer-jumping round computed together (their 3x3 temporaries).
JUMP_BLOCK = 1 << 16
#: The most faces one walk crosses (a guard against chart folds; never reached on the meshes
#: the tests use).
MAX_STEPS = 100_000


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.sqrt(_dot(v, v))
    return np.divide(v, length[:, None], out=np.zeros_like(v), where=length[:, None] > 0)


def rotate_between(n0: np.ndarray, n1: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate the rows of ``v`` by the minimal rotation taking unit ``n0`` to unit ``n1``.

    Rodrigues with :math:`k = n_0 \\times n_1`: :math:`v' = c v + k \\times v + k (k \\cdot v)
    / (1 + c)`, :math:`c = n_0 \\cdot n_1` (opposite normals keep ``v``).
    """
    k = cross(n0, n1)
    c = _dot(n0, n1)
    opposite = c <= -1 + 1e-12
    scale = np.divide(_dot(k, v), 1 + c, out=np.zeros_like(c), where=~opposite)
    out = v * c[:, None] + cross(k, v) + k * scale[:, None]
    out[opposite] = v[opposite]
    return out


def rotation_matrices(n0: np.ndarray, n1: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` minimal rotations taking unit ``n0`` to unit ``n1`` (Rodrigues)."""
    k = cross(n0, n1)
    c = _dot(n0, n1)
    kx = np.zeros((len(k), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    scale = np.divide(1.0, 1 + c, out=np.zeros_like(c), where=c > -1 + 1e-12)
    # [k]x^2 = k k^T - |k|^2 I
    kk = k[:, :, None] * k[:, None, :]
    kk[:, [0, 1, 2], [0, 1, 2]] -= _dot(k, k)[:, None]
    out = kx + kk * scale[:, None, None]
    out[:, [0, 1, 2], [0, 1, 2]] += 1.0
    out[c <= -1 + 1e-12] = np.eye(3)
    return out


def _matmul33(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched 3x3 products ``a @ b`` written out (several times faster than einsum here)."""
    out = np.empty_like(a)
    for i in range(3):
        for k in range(3):
            out[:, i, k] = (a[:, i, 0] * b[:, 0, k] + a[:, i, 1] * b[:, 1, k]
                            + a[:, i, 2] * b[:, 2, k])
    return out


def _place(pos, normals, parent, reached, source, corners, origin, root_axes):
    r"""Chart coordinates of the vertices of a shortest-path tree (the discrete exponential map).

    Each vertex q with parent p has :math:`u_q = u_p + \Pi F_p^T t_q`, where :math:`t_q` is the
    edge q - p projected into p's tangent plane and rescaled to its length and :math:`F_p` p's
    frame, carried from the root by :math:`F_q = R_q F_p` (:math:`R_q` the minimal rotation
    from p's normal to q's). With :math:`M_q` the product of the rotations along the path,
    :math:`u_q = \Pi F_0^T \sum_{x} M_{p(x)}^T t_x` over the path: both the products and the
    sums compose along the tree, so pointer jumping computes them for all vertices in
    log2(depth) vectorised rounds. The root is O (row ``source``); O's face's corners hang
    from it with their exact offsets in that face's plane.
    """
    n = len(parent)
    rot = np.tile(np.eye(3), (n, 1, 1))
    step = np.zeros((n, 3))
    kids = np.flatnonzero(reached)
    p = parent[kids]
    is_corner = np.isin(kids, corners)
    edge = pos[kids] - np.where(is_corner[:, None], origin, pos[p])
    n_p = normals[p]
    tangent = edge - _dot(edge, n_p)[:, None] * n_p
    full, flat = np.sqrt(_dot(edge, edge)), np.sqrt(_dot(tangent, tangent))
    tangent *= np.divide(full, flat, out=np.ones_like(full), where=flat > 0)[:, None]
    # O's corners lie in O's face: their offsets are exact (no projection, no rescale).
    tangent[is_corner] = edge[is_corner]
    step[kids] = tangent
    for at in range(0, len(kids), JUMP_BLOCK):  # its temporaries a block at a time
        part = kids[at:at + JUMP_BLOCK]
        rot[part] = rotation_matrices(n_p[at:at + JUMP_BLOCK], normals[part])
    # The steps' makings are not needed below (~100 bytes a vertex beside the jumping's).
    del p, is_corner, edge, n_p, tangent, full, flat
    # Pointer jumping: M_q = A_q M_j(q), S_q = S_j(q) + M_j(q)^T b_q, every vertex of a
    # round from the previous round's values (so the new ones are made before any is
    # written), a block at a time: whole-round temporaries are 300 MB at 1e6 vertices.
    up = np.where(reached, parent, source)
    up[source] = source
    a_mat, b_vec = rot, step  # updated in place: the per-vertex steps are not needed after
    a_mat[source] = np.eye(3)
    b_vec[source] = 0.0
    while True:
        moving = np.flatnonzero(up != source)
        if not len(moving):
            break
        new_a, new_b = np.empty((len(moving), 3, 3)), np.empty((len(moving), 3))
        for at in range(0, len(moving), JUMP_BLOCK):
            q = moving[at:at + JUMP_BLOCK]
            j = up[q]
            aj, bq = a_mat[j], b_vec[q]
            new_b[at:at + JUMP_BLOCK] = b_vec[j] + (aj[:, 0, :] * bq[:, 0:1]
                                                   + aj[:, 1, :] * bq[:, 1:2]
                                                   + aj[:, 2, :] * bq[:, 2:3])
            new_a[at:at + JUMP_BLOCK] = _matmul33(a_mat[q], aj)
        b_vec[moving], a_mat[moving] = new_b, new_a
        del new_a, new_b
        up[moving] = up[up[moving]]
    u = np.full((n, 2), np.nan)
    u[kids] = b_vec[kids] @ root_axes[:2].T
    return u


class MeshChart:
    """A chart of a mesh patch around a surface point (see the module notes).

    Made by :func:`build_chart`.

    Attributes
    ----------
    origin
        ``(3,)`` O.
    axes
        ``(3, 3)`` rows ``e1, e2, n``: the chart's axes at O in its tangent plane, and the
        normal they are taken about.
    faces
        Sorted ``(Fp,)`` indices of the mesh faces in the chart.
    corners
        ``(Fp, 3, 2)`` chart coordinates of each face's corners (in the mesh's corner order),
        made from :attr:`vertex_coords` by :attr:`corner_rows`.
    radius
        The chart is complete up to this distance from O in chart coordinates: every surface
        point with :math:`|u| <` ``radius`` connected to O inside the patch is in a chart face
        (inf: the patch is O's whole connected part of the mesh).
    boundary
        Welded vertices on the patch's open border (where it was cut off).
    """

    def __init__(self, topology: MeshTopology, origin, axes, faces, corner_rows, radius,
                 boundary, vertices, coords):
        self.topology = topology
        self.origin = origin
        self.axes = axes
        self.faces = faces
        #: ``(Fp, 3)`` int32: each face's corners as rows of :attr:`vertex_coords` (a
        #: vertex has one chart point, so the corners are never stored twice: 48 bytes a
        #: face less, ~45 MB for a chart over half of a 1e6-vertex mesh).
        self.corner_rows = corner_rows
        self.radius = radius
        self.boundary = boundary
        #: Welded vertex ids in the chart and their coordinates.
        self.vertices = vertices
        self.vertex_coords = coords
        self._walk_data = None

    @property
    def corners(self) -> np.ndarray:
        """``(Fp, 3, 2)`` chart coordinates of each face's corners (in the mesh's corner
        order; made anew at each call from :attr:`vertex_coords`)."""
        return np.take(self.vertex_coords, self.corner_rows, axis=0)

    def __repr__(self) -> str:
        return (f"MeshChart({len(self.faces)} faces about {np.round(self.origin, 4).tolist()},"
                f" complete to {self.radius:.4g})")

    def local(self, face: np.ndarray) -> np.ndarray:
        """Index of each face in :attr:`faces`, or -1 where it is not in the chart."""
        face = np.asarray(face, np.int64)
        table = self.topology.face_map(self, self.faces)
        return np.where(face >= 0, np.take(table, np.maximum(face, 0)), -1)

    dim = 2

    def coords_at(self, face: np.ndarray, bary: np.ndarray) -> np.ndarray:
        """``(N, 2)`` chart coordinates of surface points; NaN outside the chart."""
        loc = self.local(face)
        out = np.full((len(loc), 2), np.nan)
        ok = np.flatnonzero(loc >= 0)
        b = np.take(np.asarray(bary, np.float64), ok, axis=0)
        c = np.take(self.vertex_coords, np.take(self.corner_rows, np.take(loc, ok), axis=0),
                    axis=0)
        out[ok] = b[:, 0:1] * c[:, 0] + b[:, 1:2] * c[:, 1] + b[:, 2:3] * c[:, 2]
        return out

    # The chart interface of :mod:`mi_shadeedit.edits.evaluate`, on surface points.
    def covers(self, points: SurfacePoints) -> np.ndarray:
        """Whether each surface point lies in a face of the chart."""
        return self.local(points.face) >= 0

    def coords(self, points: SurfacePoints) -> np.ndarray:
        """``(N, 2)`` chart coordinates; NaN outside the chart."""
        return self.coords_at(points.face, points.bary)

    def carry(self, points: SurfacePoints, coords: np.ndarray, move: np.ndarray
              ) -> SurfacePoints:
        """The surface points at chart points ``coords + move``, walked to from ``points``
        (whose chart points are ``coords``)."""
        face, bary = self.walk(points.face, points.bary, coords + move)
        P = self.topology.positions
        F = np.take(self.topology.faces, face, axis=0)
        p = sum(bary[:, k:k + 1] * np.take(P, F[:, k], axis=0) for k in range(3))
        return SurfacePoints(p, face, bary)

    def untrusted_corner_distances(self, which: np.ndarray) -> np.ndarray:
        """``(Fp, 3)`` distance along edges from each chart face's corners to the untrusted
        faces ``which`` (indices into the untrusted faces; inf: none)."""
        from scipy.sparse.csgraph import dijkstra

        sources = np.unique(self._untrusted_corners[which])
        if not len(sources):
            return np.full(self.corner_rows.shape, np.inf)
        away = dijkstra(self._graph, directed=True, indices=sources, min_only=True)
        return away[: self._local_count][self._trusted_corners]

    def untrusted_corners_coords(self) -> np.ndarray:
        """``(Fu, 3, 2)`` chart coordinates of the untrusted faces' corners."""
        return self._untrusted_coords

    def untrusted_distance(self, points: SurfacePoints, corner_away: np.ndarray,
                           below: float = np.inf) -> np.ndarray:
        """Per point, ``corner_away`` (:meth:`untrusted_corner_distances`) interpolated in its
        face; 0 outside the chart. Points whose face's corners are all at least ``below``
        away get inf (not computed)."""
        loc = self.local(points.face)
        out = np.zeros(len(loc))
        ok = loc >= 0
        near = np.flatnonzero(ok)
        away = np.take(corner_away, np.take(loc, near), axis=0)
        close = away.min(axis=1) < below
        near, away = near[close], away[close]
        out[ok] = np.inf
        out[near] = np.einsum("ij,ij->i", np.take(np.asarray(points.bary, np.float64), near,
                                                  axis=0), away)
        return out

    @property
    def edge_lengths(self) -> np.ndarray:
        """``(Fp,)`` each chart face's longest edge in the chart (made once: every edit
        placed in the chart asks for it)."""
        if getattr(self, "_edge_lengths", None) is None:
            c = self.corners
            self._edge_lengths = np.max([np.linalg.norm(c[:, a] - c[:, b], axis=1)
                                         for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)
        return self._edge_lengths

    @property
    def nbytes(self) -> int:
        """About the memory it holds: its own arrays twice over (the walk's Dr.Jit copies
        and the taper's data are made from them when first needed) and its edge graph."""
        if getattr(self, "_nbytes", None) is None:  # counted once: it is asked often
            graph = getattr(self, "_graph", None)
            self._nbytes = 2 * sum(v.nbytes for v in vars(self).values()
                                   if isinstance(v, np.ndarray)) + (
                0 if graph is None else
                graph.data.nbytes + graph.indices.nbytes + graph.indptr.nbytes)
        return self._nbytes

    def add_nbytes(self, count: int) -> None:
        """Count memory that users of the chart keep on it (:attr:`nbytes`)."""
        self._nbytes = self.nbytes + int(count)

    def surface_distance(self, coords: np.ndarray, center: np.ndarray) -> np.ndarray:
        """Distance in the chart: along the surface, as the chart measures it."""
        return np.linalg.norm(coords - np.asarray(center)[:2], axis=1)

    def _welded_points(self, welded: np.ndarray) -> SurfacePoints:
        face, corner = self.topology.vertex_face[welded], self.topology.vertex_corner[welded]
        bary = np.zeros((len(welded), 3))
        bary[np.arange(len(welded)), corner] = 1.0
        return SurfacePoints(self.topology.positions[welded], face, bary)

    def mesh_vertices(self, center=None, within: float | None = None) -> np.ndarray:
        """The mesh's own vertices in the chart (sorted); with ``within``, only those less
        than that far from the chart point ``center``."""
        welded = self.vertices
        if within is not None:
            d = self.vertex_coords - np.asarray(center, np.float64)[:2]
            welded = welded[np.einsum("ij,ij->i", d, d) < within * within]
        return self.topology.originals(np.sort(welded))

    def border_points(self) -> SurfacePoints:
        """The vertices on the chart's open border, as surface points."""
        return self._welded_points(self.boundary)

    def vertex_points(self) -> SurfacePoints:
        """Every vertex of the chart, as surface points."""
        return self._welded_points(self.vertices)

    def walk_data(self, keep: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Per chart face: corner 0's coordinates ``(Fp, 2)`` and the inverse of the edge
        matrix ``(Fp, 2, 2)`` (chart point -> barycentrics 1 and 2). Kept on the chart for
        later calls unless ``keep`` is false (the Dr.Jit walk keeps its own copy)."""
        if self._walk_data is not None:
            return self._walk_data
        c = self.corners
        e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        det = np.where(det == 0, np.finfo(np.float64).tiny, det)
        inv = np.stack([np.stack([e2[:, 1], -e2[:, 0]], 1),
                        np.stack([-e1[:, 1], e1[:, 0]], 1)], 1) / det[:, None, None]
        data = (np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(inv))
        if keep:
            self._walk_data = data
        return data

    def walk(self, face: np.ndarray, bary: np.ndarray, target: np.ndarray
             ) -> tuple[np.ndarray, np.ndarray]:
        """Walk from surface points (``face``, ``bary``) straight to chart points ``target``.

        Returns the faces and barycentrics reached. A walk that meets the border of the
        mesh (or a non-manifold edge) stops there, on the edge; one that leaves the chart
        stops where it left.
        """
        face = np.asarray(face, np.int64)
        if len(face) == 0:
            return face.copy(), np.zeros((0, 3))
        from . import walking

        return walking.walk(self, face, np.asarray(bary, np.float64),
                            np.asarray(target, np.float64))


#: A chart face whose area is outside this factor of its area on the mesh is not trusted.
AREA_RATIO = 25.0


def build_chart(topology: MeshTopology, face: int, bary, axis, reach: float) -> MeshChart:
    """The chart around the surface point (``face``, ``bary``), complete to about ``reach``.

    Parameters
    ----------
    topology
        The mesh's welded connectivity.
    face, bary
        The origin O: a live face and barycentrics in it.
    axis
        ``(3,)`` the direction of the first axis at O (projected into O's face), or None for
        the face's first edge.
    reach
        How far along edges from O the patch extends (inf: O's whole part of the mesh); its
        :attr:`~MeshChart.radius` says to what chart distance it is complete.

    Notes
    -----
    Beyond a thin part of the surface (around a finger, over a fold) geodesics from O meet
    again and no chart of the plane holds the surface there: those faces come out wound the
    other way or crushed. The chart keeps only the faces it can be trusted on (wound as O's
    face, their area within :data:`AREA_RATIO` of the mesh's) connected to O's face through
    such faces; :meth:`MeshChart.untrusted_distance` says how far each point is from the rest.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components, dijkstra

    P = topology.positions
    corners_w = topology.faces[face]
    a, b, c = P[corners_w]
    bary = np.asarray(bary, np.float64)
    o = bary @ P[corners_w]
    n_face = np.cross(b - a, c - a)
    length = np.linalg.norm(n_face)
    if not length > 0:
        raise ShadeEditError("a chart needs a face with an area at its origin")
    n_face /= length
    t1 = (b - a) if axis is None else np.asarray(axis, np.float64)
    t1 = t1 - (t1 @ n_face) * n_face
    if not np.linalg.norm(t1) > 1e-12 * np.linalg.norm(b - a):
        t1 = (b - a) - ((b - a) @ n_face) * n_face
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n_face, t1)

    limit = float(reach)
    if np.isfinite(limit):
        # Path lengths along edges are never shorter than straight lines: the vertices within
        # ``limit`` along the surface lie in the ball of that radius.
        cand = np.asarray(topology.tree.query_ball_point(o, limit), np.int64)
        cand = np.union1d(cand, corners_w)
    else:
        cand = np.arange(len(P))
    m = len(cand)
    to_local = np.full(len(P), -1, np.int64)
    to_local[cand] = np.arange(m)
    source = m
    w0 = np.maximum(np.linalg.norm(P[corners_w] - o, axis=1), np.finfo(np.float64).tiny)
    lc = to_local[corners_w]
    graph = _graph_with_source(*topology.subgraph(cand), m, lc, w0)
    dist, parent = dijkstra(graph, directed=True, indices=source, limit=limit,
                            return_predecessors=True)
    reached = np.isfinite(dist)
    reached[source] = False
    parent = np.where(parent < 0, source, parent)
    normals = np.vstack([topology.normals[cand], n_face])  # the source's: O's face normal

    u = _place(P[np.append(cand, corners_w[0])], normals, parent, reached, source, lc, o,
               np.stack([t1, t2, n_face]))

    # The patch: live faces with all three corners placed.
    near = topology.faces_of(cand[np.flatnonzero(reached)])
    near = near[topology.live[near]]
    local_corners = to_local[topology.faces[near]]
    placed = (local_corners >= 0).all(axis=1)
    placed[placed] &= reached[local_corners[placed]].all(axis=1)
    patch = near[placed]
    lp = local_corners[placed]
    cut = near[~placed]  # faces the patch was cut off at
    # Trusted faces: wound as O's face, not crushed, connected to O's face through such.
    area2 = _chart_double_areas(u, lp)
    area3 = _double_areas(P, topology.faces, patch)
    good = (area2 > area3 / AREA_RATIO) & (area2 < area3 * AREA_RATIO)
    del area2, area3
    at = np.searchsorted(patch, face)
    if not (at < len(patch) and patch[at] == face):
        raise ShadeEditError("the chart's origin face could not be placed")
    good[at] = True
    half = topology.neighbor[patch].ravel()
    other = np.searchsorted(patch, np.where(half >= 0, half // 3, -1))
    other = np.minimum(other, len(patch) - 1)
    link = (half >= 0) & (patch[other] == half // 3)
    link &= np.repeat(good, 3) & good[other]
    del half
    # Face i's links are its three half-edges' rows, in order: the CSR arrays directly (a
    # COO matrix's row and column arrays and its conversion were ~65 MB more a million
    # faces, at the session's peak).
    index_type = np.int32 if 3 * len(patch) < 2**31 else np.int64  # scipy's, no upcast
    indptr = np.zeros(len(patch) + 1, index_type)
    np.cumsum(link.reshape(-1, 3).sum(axis=1), out=indptr[1:])
    indices = other[link].astype(index_type)
    del other, link
    adj = csr_matrix((np.ones(len(indices), np.int8), indices, indptr),
                     shape=(len(patch), len(patch)))
    _, label = connected_components(adj, directed=False)
    del adj, indices, indptr
    trusted = label == label[at]
    faces = patch[trusted]
    # Open border: placed vertices of live faces not in the patch (where it was cut off).
    border = np.unique(to_local[topology.faces[cut]])
    border = border[(border >= 0)]
    border = border[reached[border]]
    radius = float(np.sqrt((u[border] ** 2).sum(1)).min()) if len(border) else np.inf
    axes = np.stack([t1, t2, n_face])
    # Each chart face's corners as rows of its vertex_coords (the chart stores a point per
    # vertex; a distance per vertex, not per corner, decides which faces an edit reaches).
    row = np.full(len(u), -1, np.int32)
    row[np.flatnonzero(reached)] = np.arange(int(reached.sum()), dtype=np.int32)
    chart = MeshChart(topology, o, axes, faces, row[lp[trusted]], radius, cand[border],
                      cand[np.flatnonzero(reached)], u[np.flatnonzero(reached)])
    # What the kernel's taper needs: the untrusted faces' corners and the local graph
    # (local vertex indices, int32: half the memory).
    chart.untrusted = int(len(patch) - trusted.sum())
    chart._untrusted_corners = lp[~trusted]
    chart._untrusted_coords = u[lp[~trusted]]
    chart._trusted_corners = lp[trusted].astype(np.int32)
    chart._graph, chart._local_count = graph, m
    return chart


def _graph_with_source(row: np.ndarray, col: np.ndarray, data: np.ndarray, m: int,
                       corners: np.ndarray, w0: np.ndarray):
    """The CSR graph of ``m`` local vertices (edges ``row -> col``, rows sorted, columns
    sorted within rows) with a source vertex ``m`` joined both ways to ``corners`` (lengths
    ``w0``): the arrays scipy's COO conversion makes (canonical: columns sorted in each row),
    written straight in place (the conversion's copies were ~150 MB at 1e6 vertices)."""
    from scipy.sparse import csr_matrix

    order = np.argsort(corners)
    corners, w0 = corners[order], w0[order]
    extra = np.zeros(m + 1, np.int64)
    extra[corners] = 1  # each corner's row ends with its edge to the source (column m)
    counts = np.bincount(row, minlength=m + 1) + extra
    counts[m] = len(corners)
    indptr = np.zeros(m + 2, np.int64)
    np.cumsum(counts, out=indptr[1:])
    at = np.arange(len(row)) + (np.cumsum(extra) - extra)[row]
    indices = np.empty(int(indptr[-1]), np.int32)
    values = np.empty(len(indices))
    indices[at], values[at] = col, data
    end = indptr[corners + 1] - 1
    indices[end], values[end] = m, w0
    indices[indptr[m]:], values[indptr[m]:] = corners, w0
    if indptr[-1] < np.iinfo(np.int32).max:  # scipy's own index type at this size
        indptr = indptr.astype(np.int32)
    return csr_matrix((values, indices, indptr), shape=(m + 1, m + 1))


def _chart_double_areas(u: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Signed doubled area in the chart of each face whose corners are the rows
    ``corners`` ``(K, 3)`` of ``u``, a block of faces at a time (whole-patch temporaries
    are hundreds of MB on a big mesh)."""
    out = np.empty(len(corners))
    for at in range(0, len(corners), BLOCK):
        cu = u[corners[at:at + BLOCK]]
        out[at:at + BLOCK] = ((cu[:, 1, 0] - cu[:, 0, 0]) * (cu[:, 2, 1] - cu[:, 0, 1])
                              - (cu[:, 1, 1] - cu[:, 0, 1]) * (cu[:, 2, 0] - cu[:, 0, 0]))
    return out


def _double_areas(P: np.ndarray, faces: np.ndarray, which: np.ndarray) -> np.ndarray:
    """Doubled area on the mesh of the faces ``which``, a block at a time."""
    out = np.empty(len(which))
    for at in range(0, len(which), BLOCK):
        f3 = P[faces[which[at:at + BLOCK]]]
        out[at:at + BLOCK] = np.linalg.norm(cross(f3[:, 1] - f3[:, 0], f3[:, 2] - f3[:, 0]),
                                            axis=1)
    return out


def walk_numpy(chart: MeshChart, face: np.ndarray, bary: np.ndarray, target: np.ndarray,
               max_steps: int = MAX_STEPS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`MeshChart.walk` in numpy, one face crossing per pass over the moving points.

    Returns faces, barycentrics and the number of faces crossed per point. The reference for
    the Dr.Jit walk (:mod:`.walking`), which gives the same answers much faster.
    """
    topo = chart.topology
    c0, inv = chart.walk_data()
    neighbor, consistent = topo.neighbor, topo.consistent
    face_out = np.asarray(face, np.int64).copy()
    bary_out = np.asarray(bary, np.float64).copy()
    steps = np.zeros(len(face_out), np.int64)
    idx = np.arange(len(face_out))
    f, b, t = face_out.copy(), bary_out.copy(), np.asarray(target, np.float64)
    for _ in range(max_steps):
        if not len(idx):
            break
        loc = chart.local(f)
        inside = loc >= 0
        lf = np.maximum(loc, 0)
        e12 = np.einsum("ijk,ik->ij", inv[lf], t - c0[lf])
        beta = np.stack([1 - e12[:, 0] - e12[:, 1], e12[:, 0], e12[:, 1]], 1)
        done = (beta.min(axis=1) >= -INSIDE_EPS) | ~inside
        if done.any():
            fin = done & inside
            bf = np.maximum(beta[fin], 0)
            bary_out[idx[fin]] = bf / bf.sum(axis=1, keepdims=True)
            face_out[idx[fin]] = f[fin]
            out = done & ~inside
            face_out[idx[out]], bary_out[idx[out]] = f[out], b[out]
            keep = ~done
            idx, f, b, t, beta = idx[keep], f[keep], b[keep], t[keep], beta[keep]
            if not len(idx):
                break
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(beta < 0, b / (b - beta), np.inf)
        k = np.argmin(s, axis=1)
        rows = np.arange(len(idx))
        x = b + s[rows, k][:, None] * (beta - b)
        x[rows, k] = 0
        np.maximum(x, 0, out=x)
        x /= x.sum(axis=1, keepdims=True)
        half = neighbor[f, k]
        stop = half < 0
        if stop.any():
            face_out[idx[stop]], bary_out[idx[stop]] = f[stop], x[stop]
            keep = ~stop
            idx, f, t, x, k, half = idx[keep], f[keep], t[keep], x[keep], k[keep], half[keep]
            rows = np.arange(len(idx))
        g, kg = half // 3, half % 3
        same = consistent[f, k]
        wa, wb = x[rows, (k + 1) % 3], x[rows, (k + 2) % 3]
        nb = np.zeros_like(x)
        # Our corner k+1 is the neighbour's k_g+2 when the two faces agree in orientation.
        nb[rows, np.where(same, (kg + 2) % 3, (kg + 1) % 3)] = wa
        nb[rows, np.where(same, (kg + 1) % 3, (kg + 2) % 3)] = wb
        f, b = g, nb
        steps[idx] += 1
    return face_out, bary_out, steps
