r"""How a triangle mesh's faces connect: welded vertices, neighbours across edges, the edge graph.

Mesh files split a vertex wherever its UV or normal changes (Mitsuba's OBJ loader does so at
every UV seam), so the faces of a visually closed surface need not share vertex indices. Edits
move points *along* the surface, across any such seam: everything here is on the mesh with
vertices at identical positions welded.

- ``faces``: each face's welded corners (same face order as the mesh).
- ``neighbor``: the face across the edge opposite each corner (the half-edge
  :math:`3 g + k_g` of that face), ``-1`` at a boundary, at a non-manifold edge (three or more
  faces) and next to a degenerate face, where a walk along the surface stops.
- ``normals``: angle-weighted unit vertex normals of the welded mesh (Thürmer and Wüthrich
  1998, as Mitsuba computes them), the tangent planes of the charts.
- ``graph``: the welded edge graph with edge lengths (scipy CSR), for shortest paths.

Everything is numpy, built once per mesh in a few vectorised passes (no Python loop over
elements): 0.1-0.3 s at 163,842 vertices.
"""

from __future__ import annotations

import weakref

import numpy as np

__all__ = ["MeshTopology", "angle_weighted_normals", "weld"]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product (``np.cross`` without its axis handling, 5x faster on rows)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


#: The dtype of stored indices.
INDEX = np.int32
#: Faces processed together where a pass over every face makes (F, 3) temporaries.
BLOCK = 1 << 18


def weld(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge vertices at identical positions: ``(welded positions (W, 3), index (V,))``.

    Exact equality (``-0.0`` equals ``0.0``); the welded vertices come in lexicographic order.
    """
    p = np.asarray(positions, np.float64) + 0.0
    if len(p) == 0:
        return p.reshape(0, 3), np.zeros(0, np.int64)
    order = np.lexsort((p[:, 2], p[:, 1], p[:, 0]))
    sorted_p = p[order]
    new = np.ones(len(p), bool)
    new[1:] = np.any(sorted_p[1:] != sorted_p[:-1], axis=1)
    group = np.cumsum(new) - 1
    index = np.empty(len(p), np.int64)
    index[order] = group
    return sorted_p[new], index


def angle_weighted_normals(positions: np.ndarray, faces: np.ndarray,
                           fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    r"""Unit vertex normals: the incident faces' unit normals weighted by their corner angles.

    :math:`n_v \propto \sum_f \theta_{f,v}\, \hat n_f` (Thürmer and Wüthrich 1998), the rule of
    Mitsuba's ``Mesh::recompute_vertex_normals``. Degenerate faces add nothing; a vertex whose
    sum vanishes gets ``fallback``.
    """
    p = np.asarray(positions, np.float64)
    faces = np.asarray(faces).reshape(-1, 3)
    n_v = len(p)
    total = np.zeros((n_v, 3))
    for at in range(0, len(faces), BLOCK):  # bounded temporaries at any size
        f = faces[at:at + BLOCK].astype(np.int64)
        corners = [p[f[:, k]] for k in range(3)]
        face_n = cross(corners[1] - corners[0], corners[2] - corners[0])
        length = np.sqrt(_dot(face_n, face_n))
        ok = length > 0
        face_n[ok] /= length[ok, None]
        face_n[~ok] = 0.0
        for k in range(3):
            e1 = corners[(k + 1) % 3] - corners[k]
            e2 = corners[(k + 2) % 3] - corners[k]
            # The angle from atan2(|e1 x e2|, e1 . e2): accurate for slivers too.
            angle = np.arctan2(np.sqrt(_dot(c := cross(e1, e2), c)), _dot(e1, e2))
            weighted = face_n * angle[:, None]
            for axis in range(3):
                total[:, axis] += np.bincount(f[:, k], weighted[:, axis], minlength=n_v)
    length = np.sqrt(_dot(total, total))
    out = np.empty_like(total)
    good = length > 0
    out[good] = total[good] / length[good, None]
    out[~good] = np.asarray(fallback, np.float64) / np.linalg.norm(fallback)
    return out


def _ranges(start: np.ndarray, count: np.ndarray, dtype=np.int64) -> np.ndarray:
    """The concatenated index ranges ``start[i] .. start[i] + count[i] - 1`` (``dtype``:
    one that holds every index)."""
    total = int(count.sum())
    if total == 0:
        return np.zeros(0, dtype)
    offsets = np.repeat((start - np.cumsum(count) + count).astype(dtype), count)
    offsets += np.arange(total, dtype=dtype)
    return offsets


class MeshTopology:
    """The welded connectivity of a triangle mesh (see the module notes).

    Parameters
    ----------
    positions
        ``(V, 3)`` float64 vertex positions.
    faces
        ``(F, 3)`` int64 vertex indices.
    live
        ``(F,)`` bool: the faces with an area. Others are never entered by a walk.

    Attributes
    ----------
    positions, weld, faces, live, neighbor, consistent, normals, graph, edge_length
        See the module notes; ``consistent[f, k]`` says whether the face across edge ``k``
        runs the shared edge the other way (consistent orientation), ``edge_length`` is the
        mean edge length.
    """

    def __init__(self, positions: np.ndarray, faces: np.ndarray, live: np.ndarray):
        import scipy.sparse as sparse

        self.positions, welded = weld(positions)
        n_w = len(self.positions)
        # Indices are stored as int32 (half the memory of int64 at 1e6 vertices; a mesh
        # Mitsuba renders has fewer than 2^31 of anything).
        self.weld = welded.astype(INDEX)
        self.faces = f = welded[np.asarray(faces, np.int64)].astype(INDEX)
        del welded
        distinct = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
        self.live = np.asarray(live, bool) & distinct
        n_f = len(f)
        # Half-edge (face, k): the edge opposite corner k, from corner k+1 to corner k+2.
        start = f[:, [1, 2, 0]].ravel()
        end = f[:, [2, 0, 1]].ravel()
        live3 = np.repeat(self.live, 3)
        lo, hi = np.minimum(start, end), np.maximum(start, end)
        key = np.where(live3, lo.astype(np.int64) * n_w + hi, -1)
        order = np.argsort(key)
        k_sorted = key[order]
        del key
        run_start = np.ones(len(k_sorted), bool)
        run_start[1:] = k_sorted[1:] != k_sorted[:-1]
        starts = np.flatnonzero(run_start)
        lengths = np.diff(np.append(starts, len(k_sorted)))
        # Exactly two live half-edges on an edge: neighbours. One (boundary) or more than
        # two (non-manifold): none.
        pair = starts[(lengths == 2) & (k_sorted[starts] >= 0)]
        neighbor = np.full(3 * n_f, -1, np.int64)
        x, y = order[pair], order[pair + 1]
        neighbor[x], neighbor[y] = y, x
        del run_start, x, y
        self.neighbor = neighbor.reshape(n_f, 3).astype(INDEX)
        # Consistent: the neighbour runs the edge the other way (its end is our start).
        has = neighbor >= 0
        consistent = np.zeros(3 * n_f, bool)
        consistent[has] = end[neighbor[has]] == start[has]
        self.consistent = consistent.reshape(n_f, 3)
        del neighbor, has, start, end, live3
        self.normals = angle_weighted_normals(self.positions, f[self.live])
        # One live face (and the corner in it) per welded vertex: a vertex as a surface point.
        self.vertex_face = np.full(n_w, -1, INDEX)
        self.vertex_corner = np.zeros(n_w, np.int8)
        live_faces = np.flatnonzero(self.live)
        for k in range(3):
            self.vertex_face[f[live_faces, k]] = live_faces
            self.vertex_corner[f[live_faces, k]] = k
        # One edge per run of equal keys (the sort above already grouped them).
        first = order[starts[k_sorted[starts] >= 0]]
        edge = np.stack([lo[first], hi[first]], 1)
        del lo, hi, order, starts, lengths, pair, first, k_sorted
        length = np.linalg.norm(self.positions[edge[:, 0]] - self.positions[edge[:, 1]], axis=1)
        self.edge_length = float(length.mean()) if len(length) else 0.0
        # Zero-length edges cannot occur between distinct welded vertices; tiny ones are kept
        # positive so that scipy keeps them.
        weights = np.maximum(length, np.finfo(np.float64).tiny)
        self.graph = sparse.csr_matrix(
            (np.concatenate([weights, weights]),
             (np.concatenate([edge[:, 0], edge[:, 1]]), np.concatenate([edge[:, 1], edge[:, 0]]))),
            shape=(n_w, n_w))
        # Welded vertex -> the faces using it (CSR), to find a patch's faces without a pass
        # over the whole mesh.
        corner_vertex = f.ravel()
        order_v = np.argsort(corner_vertex, kind="stable")
        self.vertex_faces = (order_v // 3).astype(INDEX)
        self.vertex_faces_start = np.searchsorted(corner_vertex[order_v],
                                                  np.arange(n_w + 1)).astype(np.int64)
        del order_v
        # Welded vertex -> the mesh's own vertices at its position (CSR).
        self._unweld = np.argsort(self.weld, kind="stable").astype(INDEX)
        self._unweld_start = np.searchsorted(self.weld[self._unweld],
                                             np.arange(n_w + 1)).astype(np.int64)
        self._tree = None

    def originals(self, welded: np.ndarray) -> np.ndarray:
        """The mesh's own vertices at the welded vertices ``welded`` (sorted)."""
        start = self._unweld_start[welded]
        count = self._unweld_start[np.asarray(welded) + 1] - start
        return np.sort(self._unweld[_ranges(start, count)])

    def faces_of(self, vertices: np.ndarray) -> np.ndarray:
        """The faces using any of the welded ``vertices`` (sorted, unique)."""
        start = self.vertex_faces_start[vertices]
        count = self.vertex_faces_start[vertices + 1] - start
        mask = np.zeros(len(self.faces), bool)
        mask[self.vertex_faces[_ranges(start, count)]] = True
        return np.flatnonzero(mask)

    def face_map(self, owner, faces: np.ndarray) -> np.ndarray:
        """A face -> index-in-``faces`` map (-1 elsewhere) shared by the charts: it holds
        one chart's faces at a time, so switching costs that chart's size, not the mesh's."""
        if getattr(self, "_map", None) is None:
            self._map = np.full(len(self.faces), -1, INDEX)
            self._map_owner, self._map_faces = None, np.zeros(0, np.int64)
        if self._map_owner is None or self._map_owner() is not owner:
            self._map[self._map_faces] = -1
            self._map[faces] = np.arange(len(faces), dtype=INDEX)
            # A weak reference: the map must not keep an evicted chart alive.
            self._map_owner, self._map_faces = weakref.ref(owner), faces
        return self._map

    def subgraph(self, vertices: np.ndarray):
        """The edge graph among ``vertices`` (local indices), as COO arrays (row, col, length)."""
        g = self.graph
        # int32 where every index fits (the values are the same): at a chart over half of a
        # 1e6-vertex mesh, int64 made these temporaries 170 MB, at the session's peak.
        index = np.int32 if max(len(self.positions), g.nnz) < 2**31 else np.int64
        to_local = np.full(len(self.positions), -1, index)
        to_local[vertices] = np.arange(len(vertices), dtype=index)
        start = g.indptr[vertices]
        count = g.indptr[vertices + 1] - start
        at = _ranges(start, count, index)
        col = to_local[g.indices[at]]
        data = g.data[at]
        del at, to_local
        row = np.repeat(np.arange(len(vertices), dtype=index), count)
        keep = col >= 0
        if keep.all():  # no edge leaves the set
            return row, col, data
        return row[keep], col[keep], data[keep]

    def __len__(self) -> int:
        return len(self.positions)

    @property
    def tree(self):
        """A k-d tree of the welded vertices (built on first use)."""
        if self._tree is None:
            from scipy.spatial import cKDTree

            self._tree = cKDTree(self.positions)
        return self._tree
