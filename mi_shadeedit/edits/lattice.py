r"""The lookup at the resolution the image needs: per-face sample lattices, refined adaptively.

The paper's vertex map is a texture: the looked-up normal and position are known at any
surface point. The renderer interpolates them across each triangle from the triangle's
corners, which is exact where L is affine across the triangle and faceted where L, or the
normal at L, bends inside it (a drag of a few pixels on a coarse mesh). Faces where that
interpolation departs from the true lookup get a regular lattice of samples instead, Mesh
Colors style (Yuksel, Keyser and House 2010: no UVs needed), of resolution R: the points

.. math:: X_{ij} = \left(1 - \tfrac{i + j}{R}\right) v_0 + \tfrac{i}{R} v_1 + \tfrac{j}{R} v_2,
          \qquad i, j \ge 0,\ i + j \le R,

stored row by row (row j holds i = 0 .. R - j: sample :func:`index`), interpolated over the
:math:`R^2` sub-triangles. R doubles from 1 (the corners) while any sub-edge midpoint or
sub-triangle centre of a face is further than the tolerance from its interpolated value, up to
:data:`MAX_RES`. Where the lookup jumps (a split's dividing line) the error stays large at
every resolution: the renderer then takes the nearest sample of a sub-triangle whose samples
are far apart instead of blending across the jump (:func:`jump_threshold`).

Everything here is numpy on object-space values; the session turns a :class:`Lattice` into
the renderer's buffers.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..geometry.topology import _ranges

#: The finest lattice: 32 x 32 sub-triangles (561 samples) per face.
MAX_RES = 32
#: Angle (radians) between the interpolated and the true looked-up normal that refines.
NORMAL_TOLERANCE = 5e-3
#: Distance (times the surface size) between interpolated and true looked-up positions that
#: refines.
POSITION_TOLERANCE = 1e-3
#: A sub-triangle whose samples lie this many times its own longest edge apart interpolates
#: across a jump of the lookup: the nearest sample is shown instead.
JUMP_FACTOR = 8.0
#: ... and so does one whose sample normals differ by more than this angle (radians): the
#: lookup crosses a crease of the mesh (split normals), where the normal jumps.
JUMP_ANGLE = np.radians(20.0)
#: The most samples all lattices of a shape hold (about 4.6e7 bytes in the renderer).
MAX_SAMPLES = 2_000_000


def count(res: int) -> int:
    """Samples in a lattice of resolution ``res``: (R + 1)(R + 2) / 2."""
    return (res + 1) * (res + 2) // 2


def index(res, i, j):
    """Position of lattice point (i, j) in a face's samples (row j, then i)."""
    return j * (res + 1) - (j * (j - 1)) // 2 + i


@functools.lru_cache(maxsize=16)
def _lattice_bary(res: int) -> np.ndarray:
    jj, ii = np.meshgrid(np.arange(res + 1), np.arange(res + 1), indexing="ij")
    keep = ii + jj <= res
    i, j = ii[keep], jj[keep]  # row-major in j: exactly the sample order
    out = np.stack([res - i - j, i, j], 1) / res
    out.flags.writeable = False
    return out


def lattice_bary(res: int) -> np.ndarray:
    """``(count(res), 3)`` barycentrics of the lattice points, in sample order."""
    return _lattice_bary(int(res))


def locate(res: int, bary: np.ndarray):
    """The sub-triangle of each barycentric point and its weights there.

    Returns ``(corners (N, 3) sample indices, weights (N, 3))`` — the renderer's rule.
    """
    b = np.clip(np.asarray(bary, np.float64), 0.0, 1.0)
    s1, s2 = b[:, 1] * res, b[:, 2] * res
    i = np.clip(np.floor(s1), 0, res - 1).astype(np.int64)
    j = np.clip(np.floor(s2), 0, res - 1).astype(np.int64)
    over = i + j > res - 1
    i = np.where(over, np.maximum(res - 1 - j, 0), i)
    f1, f2 = s1 - i, s2 - j
    # The last row has no upper sub-triangle: a point a rounding outside the face's far
    # edge (b1 + b2 > 1) takes the lower one there, not samples past the face's own.
    upper = (f1 + f2 > 1) & (i + j < res - 1)
    lower_c = np.stack([index(res, i, j), index(res, i + 1, j), index(res, i, j + 1)], 1)
    upper_c = np.stack([index(res, i + 1, j + 1), index(res, i, j + 1), index(res, i + 1, j)], 1)
    lower_w = np.stack([1 - f1 - f2, f1, f2], 1)
    upper_w = np.stack([f1 + f2 - 1, 1 - f1, 1 - f2], 1)
    corners = np.where(upper[:, None], upper_c, lower_c)
    weights = np.where(upper[:, None], upper_w, lower_w)
    return corners, np.clip(weights, 0.0, 1.0)


def jump_threshold(face_edge: np.ndarray, res) -> np.ndarray:
    """Squared sample spread above which a sub-triangle shows its nearest sample."""
    return (JUMP_FACTOR * np.asarray(face_edge, np.float64) / np.asarray(res)) ** 2


def interpolate(res: int, p: np.ndarray, n: np.ndarray, bary: np.ndarray, edge: np.ndarray):
    """Interpolated positions and normals of lattices of one resolution.

    ``p``, ``n``: ``(K, count(res), 3)`` samples of K faces; ``bary`` ``(T, 3)`` the same
    points in every face; ``edge`` ``(K,)`` each face's longest edge (the jump rule).
    Returns ``(K, T, 3)`` positions and unit normals, by the renderer's rule.
    """
    corners, weights = locate(res, bary)
    if res == 1:  # one sub-triangle, the face: no gather of its corners per point
        pc = np.broadcast_to(p[:, None], (len(p), len(bary), 3, 3))
        nc = np.broadcast_to(n[:, None], (len(n), len(bary), 3, 3))
        w = weights[None, :, :, None]  # the corners' sum, in their order (as einsum)
        pi = w[:, :, 0] * p[:, None, 0] + w[:, :, 1] * p[:, None, 1] + w[:, :, 2] * p[:, None, 2]
        ni = w[:, :, 0] * n[:, None, 0] + w[:, :, 1] * n[:, None, 1] + w[:, :, 2] * n[:, None, 2]
    else:
        pc = p[:, corners]  # (K, T, 3 corners, 3)
        nc = n[:, corners]
        pi = np.einsum("tc,ktcx->ktx", weights, pc)
        ni = np.einsum("tc,ktcx->ktx", weights, nc)
    # Whether a sub-triangle interpolates across a jump is its own property: judged once
    # per sub-triangle (at R = 1 the face itself), not once per point in it.
    tri, which = np.unique(corners, axis=0, return_inverse=True)
    pt, nt = p[:, tri], n[:, tri]  # (K, S, 3 corners, 3)
    pairs = ((0, 1), (1, 2), (2, 0))
    spread = np.max([np.sum((pt[:, :, a] - pt[:, :, b]) ** 2, -1) for a, b in pairs], axis=0)
    agree = np.min([np.sum(nt[:, :, a] * nt[:, :, b], -1) for a, b in pairs], axis=0)
    jump = ((spread > jump_threshold(edge, res)[:, None])
            | (agree < np.cos(JUMP_ANGLE)))[:, which.ravel()]
    if jump.any():
        nearest = np.argmax(weights, axis=1)  # (T,)
        t = np.arange(len(bary))
        pi = np.where(jump[..., None], pc[:, t, nearest], pi)
        ni = np.where(jump[..., None], nc[:, t, nearest], ni)
    length = np.linalg.norm(ni, axis=-1, keepdims=True)
    return pi, ni / np.where(length > 0, length, 1)


def sample_at(lattice: Lattice, face: np.ndarray, bary: np.ndarray, edge: np.ndarray):
    """Positions and unit normals of ``lattice`` at surface points of its faces (the
    renderer's rule, point by point); ``edge``: each point's face's longest edge.

    Every ``face`` must have a lattice (``lattice.faces``).
    """
    k = np.searchsorted(lattice.faces, face)
    res, first = lattice.res[k], lattice.offset[k]
    p_out, n_out = np.empty((len(face), 3)), np.empty((len(face), 3))
    for r in np.unique(res):
        rows = np.flatnonzero(res == r)
        corners, weights = locate(int(r), bary[rows])
        idx = first[rows, None] + corners
        pc, nc = lattice.p[idx], lattice.n[idx]  # (M, 3 corners, 3)
        p = np.einsum("mc,mcx->mx", weights, pc)
        n = np.einsum("mc,mcx->mx", weights, nc)
        pairs = ((0, 1), (1, 2), (2, 0))
        spread = np.max([np.sum((pc[:, a] - pc[:, b]) ** 2, -1) for a, b in pairs], axis=0)
        agree = np.min([np.sum(nc[:, a] * nc[:, b], -1) for a, b in pairs], axis=0)
        jump = (spread > jump_threshold(edge[rows], r)) | (agree < np.cos(JUMP_ANGLE))
        near = np.argmax(weights, axis=1)
        m = np.arange(len(rows))
        p = np.where(jump[:, None], pc[m, near], p)
        n = np.where(jump[:, None], nc[m, near], n)
        length = np.linalg.norm(n, axis=1, keepdims=True)
        p_out[rows], n_out[rows] = p, n / np.where(length > 0, length, 1)
    return p_out, n_out


@functools.lru_cache(maxsize=16)
def _test_bary(res: int) -> np.ndarray:
    """Where a lattice of resolution ``res`` is checked: the points the next resolution
    adds (every sub-edge's midpoint) and every sub-triangle's centre."""
    fine = lattice_bary(2 * res)
    r2 = np.rint(fine * 2 * res).astype(np.int64)
    new = fine[np.any(r2 % 2 == 1, axis=1)]
    centres = []
    for corners in _subtriangles(res):
        centres.append(lattice_bary(res)[corners].mean(axis=0))
    return np.concatenate([new, np.array(centres).reshape(-1, 3)])


@functools.lru_cache(maxsize=16)
def _subtriangles(res: int) -> np.ndarray:
    """``(res², 3)`` sample indices of the sub-triangles of a lattice."""
    out = []
    for j in range(res):
        for i in range(res - j):
            out.append((index(res, i, j), index(res, i + 1, j), index(res, i, j + 1)))
            if i + j < res - 1:
                out.append((index(res, i + 1, j + 1), index(res, i, j + 1),
                            index(res, i + 1, j)))
    return np.array(out, np.int64)


def is_member(values: np.ndarray, of: np.ndarray) -> np.ndarray:
    """``np.isin`` for face indices: a mask over the faces (no sort of either array)."""
    values, of = np.asarray(values, np.int64), np.asarray(of, np.int64)
    if not len(values) or not len(of):
        return np.zeros(len(values), bool)
    mask = np.zeros(int(max(values.max(), of.max(), 0)) + 1, bool)
    mask[of[of >= 0]] = True
    return (values >= 0) & mask[np.maximum(values, 0)]


def _sorted_unique(faces: np.ndarray) -> np.ndarray:
    """``np.unique`` of face indices, free when they are sorted and distinct already."""
    if len(faces) < 2 or bool(np.all(faces[1:] > faces[:-1])):
        return faces.copy()
    return np.unique(faces)


@dataclass(eq=False)
class Lattice:
    """Sample lattices of some faces of one mesh (object space).

    Attributes
    ----------
    faces
        ``(K,)`` the faces with a lattice (R >= 2), sorted.
    res
        ``(K,)`` each one's resolution R.
    offset
        ``(K,)`` where its samples start in ``p`` and ``n``.
    p, n
        ``(S, 3)`` looked-up positions and unit normals at the samples.
    checked
        ``(C,)`` the faces the refinement that made the newest of these lattices looked at
        (those that kept R = 1 too): merged onto older lattices, they replace those.
    """

    faces: np.ndarray
    res: np.ndarray
    offset: np.ndarray
    p: np.ndarray
    n: np.ndarray
    checked: np.ndarray

    @classmethod
    def empty(cls) -> Lattice:
        z = np.zeros(0, np.int64)
        return cls(z, z, z, np.zeros((0, 3)), np.zeros((0, 3)), z)

    def __len__(self) -> int:
        return len(self.faces)

    @property
    def samples(self) -> int:
        return len(self.p)

    def without(self, faces: np.ndarray) -> Lattice:
        """The lattices of faces not in ``faces``."""
        if not len(self.faces) and not len(self.checked):
            return self
        keep = ~is_member(self.faces, faces)
        return self._subset(keep, self.checked[~is_member(self.checked, faces)])

    def _subset(self, keep: np.ndarray, checked: np.ndarray) -> Lattice:
        res, offset = self.res[keep], self.offset[keep]
        sizes = (res + 1) * (res + 2) // 2
        rows = _ranges(offset, sizes)
        new_offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) \
            if len(res) else np.zeros(0, np.int64)
        return Lattice(self.faces[keep], res, new_offset, self.p[rows], self.n[rows], checked)

    @staticmethod
    def merge(a: Lattice, b: Lattice, drop: np.ndarray | None = None) -> Lattice:
        """Both sets of lattices (faces of ``b`` replace those of ``a``; ``a``'s faces in
        ``drop`` are left out too: ``merge(a.without(drop), b)`` without its copy).

        The samples are gathered once from ``a`` and ``b`` into the result: no concatenated
        or subset copy of either (each is 48 bytes a sample, hundreds of MB after a broad
        edit on a big mesh).
        """
        keep = ~is_member(a.faces, b.checked)
        if drop is not None:
            keep &= ~is_member(a.faces, drop)
        faces = np.concatenate([a.faces[keep], b.faces])
        order = np.argsort(faces, kind="stable")
        res = np.concatenate([a.res[keep], b.res])[order]
        sizes = (res + 1) * (res + 2) // 2
        # Rows of the samples in a.p followed by b.p (not made: gathered from each below).
        offsets = np.concatenate([a.offset[keep], b.offset + a.samples])[order]
        rows = _ranges(offsets, sizes)
        from_a = rows < a.samples
        p, n = np.empty((len(rows), 3)), np.empty((len(rows), 3))
        p[from_a], n[from_a] = a.p[rows[from_a]], a.n[rows[from_a]]
        from_b = ~from_a
        p[from_b], n[from_b] = b.p[rows[from_b] - a.samples], b.n[rows[from_b] - a.samples]
        new_offset = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64) \
            if len(res) else np.zeros(0, np.int64)
        # Only b's checked faces are kept: a union over a long session grows with every edit
        # (a sort of up to every face per commit) and nothing needs it.
        return Lattice(faces[order], res, new_offset, p, n, b.checked)


#: Faces refined together (each step's arrays hold their samples).
BLOCK = 1 << 15
#: Points the exact lookup is evaluated at in one call: its temporaries (tens of arrays of
#: this many rows) stay a few hundred MB however many faces a big edit reaches.
CHUNK = 1 << 15


def _in_chunks(evaluate):
    """``evaluate`` called on at most :data:`CHUNK` points at a time."""
    def chunked(face: np.ndarray, bary: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if len(face) <= CHUNK:
            return evaluate(face, bary)
        parts = [evaluate(face[i:i + CHUNK], bary[i:i + CHUNK])
                 for i in range(0, len(face), CHUNK)]
        return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
    return chunked


#: Points along an edge that :func:`_evaluate_tests` tells apart: every lattice's test points
#: sit at multiples of 1 / (4 MAX_RES) of it.
EDGE_STEPS = 4 * MAX_RES


def _evaluate_tests(evaluate, faces: np.ndarray, test: np.ndarray, shared=None):
    """The exact lookup at the test points ``test`` ``(T, 3)`` of every face: ``(K, T, 3)``
    positions and normals.

    ``shared = (face_vertices, private)``: a test point on a face's edge (one barycentric
    zero) is the same surface point in the face across it when both use the same two mesh
    vertices there, so it is looked up once and given to both (an edge's test points are most
    of a face's, and two faces then hold the same samples along their edge);
    ``face_vertices`` ``(F, 3)`` the mesh's faces, ``private`` ``(F,)`` faces whose points are
    never shared (their stored lookup is their own, e.g. a lattice below) or None.
    """
    k, t = len(faces), len(test)
    if shared is None or k < 2:
        p, n = evaluate(np.repeat(faces, t), np.tile(test, (k, 1)))
        return p.reshape(k, t, 3), n.reshape(k, t, 3)
    face_vertices, private = shared
    corners = np.asarray(face_vertices)[faces].astype(np.int64)  # (K, 3)
    share = corners.max(axis=1) < (1 << 27)
    if private is not None:
        share &= ~private[faces]
    zero = test == 0
    keys = np.full((k, t), -1, np.int64)
    for j in np.flatnonzero(zero.sum(axis=1) == 1):  # the test points on an edge
        z = int(np.argmax(zero[j]))
        a, c = (z + 1) % 3, (z + 2) % 3
        va, vc = corners[:, a], corners[:, c]
        # The point: its edge's two vertices and the lower one's weight, a multiple of
        # 1 / EDGE_STEPS on every lattice's test points (others are not shared).
        w = np.where(va < vc, test[j, a], 1.0 - test[j, a]) * EDGE_STEPS
        q = np.rint(w)
        key = ((np.minimum(va, vc) << 27) + np.maximum(va, vc)) * (EDGE_STEPS + 1) \
            + q.astype(np.int64)
        keys[:, j] = np.where(share & (q == w), key, -1)
    flat = keys.ravel()
    rows = np.flatnonzero(flat >= 0)
    _, first, inverse = np.unique(flat[rows], return_index=True, return_inverse=True)
    ask = np.ones(k * t, bool)
    ask[rows] = False
    ask[rows[first]] = True
    asked = np.flatnonzero(ask)
    p, n = evaluate(faces[asked // t], test[asked % t])
    where = np.empty(k * t, np.int64)
    where[asked] = np.arange(len(asked))
    where[rows] = where[rows[first]][inverse.ravel()]
    return p[where].reshape(k, t, 3), n[where].reshape(k, t, 3)


def refine(faces: np.ndarray, corners_p: np.ndarray, corners_n: np.ndarray, evaluate,
           edge: np.ndarray, size: float, max_res: int = MAX_RES,
           max_samples: int = MAX_SAMPLES, error=None, shared=None) -> Lattice:
    """Lattices for ``faces`` where their corners' interpolation is not the lookup.

    Parameters
    ----------
    faces
        ``(K,)`` faces to check.
    corners_p, corners_n
        ``(K, 3, 3)`` the exact lookup at their corners (position, unit normal); or
        ``corners_p`` a function ``corners(faces) -> (p, n)`` giving those of some of the
        faces and ``corners_n`` None (a block of faces at a time: ~40 MB less at the peak of
        an edit over 270,000 faces).
    evaluate
        ``evaluate(face (M,), bary (M, 3)) -> (p (M, 3), n (M, 3))``: the exact lookup at
        surface points.
    edge
        ``(K,)`` each face's longest edge.
    size
        The surface's size (the position tolerance is relative to it).
    error
        ``error(faces, res, p, n, tp, tn, edge) -> (K,)``: how far each face's lattice of
        resolution ``res`` (samples ``p``, ``n`` ``(K, count(res), 3)``) is from the exact
        values ``tp``, ``tn`` ``(K, T, 3)`` at the test points, in tolerances (> 1 refines).
        Default: :func:`interpolation_error`, the renderer's interpolation here.
    shared
        ``(face_vertices, private)``: test points on an edge two faces share are looked up
        once (see :func:`_evaluate_tests`).
    """
    faces = np.asarray(faces, np.int64)
    error = interpolation_error if error is None else error
    evaluate = _in_chunks(evaluate)
    tol_p = POSITION_TOLERANCE * size
    budget = max_samples
    done: tuple[list, list, list, list] = ([], [], [], [])
    # A block of faces at a time: the arrays of a resolution step are (faces, samples, 3).
    for at in range(0, len(faces), BLOCK):
        part = slice(at, at + BLOCK)
        cp, cn = (corners_p(faces[part]) if callable(corners_p)
                  else (corners_p[part], corners_n[part]))
        budget = _refine_block(faces[part], cp, cn, evaluate, edge[part], tol_p, max_res,
                               budget, done, error, shared)
    done_faces, done_res, done_p, done_n = done
    if not done_faces:
        out = Lattice.empty()
        out.checked = _sorted_unique(faces)
        return out
    f = np.concatenate(done_faces)
    r = np.concatenate(done_res).astype(np.int64)
    ps, ns = np.concatenate(done_p), np.concatenate(done_n)
    sizes = (r + 1) * (r + 2) // 2
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    order = np.argsort(f, kind="stable")
    rows = _ranges(starts[order], sizes[order])
    offset = np.concatenate([[0], np.cumsum(sizes[order])[:-1]]).astype(np.int64)
    return Lattice(f[order], r[order], offset, ps[rows], ns[rows], _sorted_unique(faces))


def interpolation_error(faces, res, p, n, tp, tn, edge, tol_p) -> np.ndarray:
    """Per face, the largest departure of the renderer's interpolation of a lattice from the
    exact values at the test points, in tolerances (see :func:`refine`)."""
    if res == 1:
        return _corner_error(p, n, tp, tn, edge, tol_p)
    test = _test_bary(res)
    # A chunk of faces at a time: interpolate's temporaries are (faces, test points, 3
    # corners, 3) arrays, ~225 MB for a block of faces at R = 8 and 16 on a big edit.
    step = max(1, CHUNK // len(test))
    out = np.empty(len(p))
    for at in range(0, len(p), step):
        part = slice(at, at + step)
        ip, inn = interpolate(res, p[part], n[part], test, edge[part])
        cos = np.clip(np.sum(tn[part] * inn, -1), -1.0, 1.0)
        out[part] = np.maximum(np.arccos(cos) / NORMAL_TOLERANCE,
                               np.linalg.norm(tp[part] - ip, axis=-1) / tol_p).max(axis=1)
    return out


def _corner_error(p, n, tp, tn, edge, tol_p) -> np.ndarray:
    """:func:`interpolation_error` at R = 1, where every face is checked: the faces' corners
    blended at the test points (a matrix product per coordinate, on (face, test point)
    planes: the same rule as :func:`interpolate`, a few times faster)."""
    test = _test_bary(1)
    _, weights = locate(1, test)  # the weights of the face's corners 0, 1, 2
    wt = np.ascontiguousarray(weights.T)  # (3, T)
    pc = [np.ascontiguousarray(p[:, :3, x]) for x in range(3)]  # (K, 3 corners) each
    nc = [np.ascontiguousarray(n[:, :3, x]) for x in range(3)]
    ip = [c @ wt for c in pc]  # (K, T) each
    inn = [c @ wt for c in nc]
    pairs = ((0, 1), (1, 2), (2, 0))
    spread = np.max([sum((c[:, a] - c[:, b]) ** 2 for c in pc) for a, b in pairs], axis=0)
    agree = np.min([sum(c[:, a] * c[:, b] for c in nc) for a, b in pairs], axis=0)
    jump = np.flatnonzero((spread > jump_threshold(edge, 1)) | (agree < np.cos(JUMP_ANGLE)))
    if len(jump):  # the nearest corner is shown there
        nearest = np.argmax(weights, axis=1)  # (T,)
        for x in range(3):
            ip[x][jump] = pc[x][jump][:, nearest]
            inn[x][jump] = nc[x][jump][:, nearest]
    length = np.sqrt(inn[0] * inn[0] + inn[1] * inn[1] + inn[2] * inn[2])
    length[length == 0] = 1.0
    tn0, tn1, tn2 = tn[..., 0], tn[..., 1], tn[..., 2]
    cos = np.clip((tn0 * inn[0] + tn1 * inn[1] + tn2 * inn[2]) / length, -1.0, 1.0)
    d0, d1, d2 = tp[..., 0] - ip[0], tp[..., 1] - ip[1], tp[..., 2] - ip[2]
    dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    err = np.maximum(np.arccos(cos) / NORMAL_TOLERANCE, dist / tol_p)  # (K, T)
    return err.max(axis=1) if len(err) else np.zeros(0)


def _refine_block(faces, corners_p, corners_n, evaluate, edge, tol_p, max_res, budget,
                  done, error, shared=None) -> int:
    """:func:`refine` for a block of faces; appends to ``done`` and returns the budget left."""
    done_faces, done_res, done_p, done_n = done
    active = np.arange(len(faces))
    p, n = np.asarray(corners_p, np.float64), np.asarray(corners_n, np.float64)
    res = 1
    while len(active) and res < max_res:
        test = _test_bary(res)
        fine = lattice_bary(2 * res)
        f_act = faces[active]
        # Exact values at the test points of every active face.
        tp, tn = _evaluate_tests(evaluate, f_act, test, shared)
        err = error(f_act, res, p, n, tp, tn, edge[active], tol_p)
        refine_mask = err > 1
        if res > 1:  # faces at this resolution that need no finer one are finished
            keep = ~refine_mask
            done_faces.append(f_act[keep])
            done_res.append(np.full(int(keep.sum()), res))
            done_p.append(p[keep].reshape(-1, 3))
            done_n.append(n[keep].reshape(-1, 3))
        grow = np.flatnonzero(refine_mask)
        need = len(grow) * count(2 * res)
        if not len(grow) or need > budget:
            if len(grow) and res > 1:  # out of budget: keep what they have
                done_faces.append(f_act[grow])
                done_res.append(np.full(len(grow), res))
                done_p.append(p[grow].reshape(-1, 3))
                done_n.append(n[grow].reshape(-1, 3))
            active = np.zeros(0, np.int64)
            break
        budget -= need
        # The next resolution: old samples where they fall, the checked midpoints elsewhere.
        r2 = np.rint(fine * 2 * res).astype(np.int64)
        old = np.all(r2 % 2 == 0, axis=1)
        old_index = index(res, r2[old, 1] // 2, r2[old, 2] // 2)
        is_mid = np.any(r2 % 2 == 1, axis=1)
        n_mid = int(is_mid.sum())
        new_p = np.empty((len(grow), len(fine), 3))
        new_n = np.empty((len(grow), len(fine), 3))
        new_p[:, old], new_n[:, old] = p[grow][:, old_index], n[grow][:, old_index]
        new_p[:, is_mid], new_n[:, is_mid] = tp[grow, :n_mid], tn[grow, :n_mid]
        p, n = new_p, new_n
        active = active[grow]
        res *= 2
    if len(active):  # reached the finest resolution
        done_faces.append(faces[active])
        done_res.append(np.full(len(active), res))
        done_p.append(p.reshape(-1, 3))
        done_n.append(n.reshape(-1, 3))
    return budget
