r"""Meshes like the ones users bring, made in code: coarse, irregular, creased, nearly touching.

Scanned and modelled meshes are not smooth icospheres. These generators make small versions
of what goes wrong on them, for tests and benchmarks (nothing here needs a file):

- :func:`finger`: a coarse, irregular body with a thin finger sticking out of it (a small
  feature next to a broad area: long thin triangles up its sides, a cut locus behind it);
- :func:`bevelled_box`: a box with chamfered edges, split normals at every crease (a CAD part);
- :func:`washer`: a thick tube (a cylinder with a hole), creased at its rims, genus one;
- :func:`c_shape`: a tube bent round until its two capped ends nearly touch;
- :func:`plate`: a flat coarse plate of a few irregular triangles.

Each returns ``(positions, faces, normals)`` like :mod:`.generate`, wound counter-clockwise
from outside; ``normals`` is None where Mitsuba should compute them (smooth meshes without a
file normal), and split per flat face where the mesh is creased (the vertices duplicated, as
a CAD export has them).
"""

from __future__ import annotations

import numpy as np

from .generate import icosphere

__all__ = ["finger", "bevelled_box", "washer", "c_shape", "plate", "ROUGH"]


def _jitter_on_sphere(d: np.ndarray, amount: float, seed: int) -> np.ndarray:
    """Unit directions moved by up to ``amount`` (radians) in a random tangent direction."""
    rng = np.random.default_rng(seed)
    t = rng.normal(size=d.shape)
    t -= np.sum(t * d, 1, keepdims=True) * d
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    out = d + np.tan(amount * rng.uniform(0, 1, (len(d), 1))) * t
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def finger(subdivisions: int = 3, length: float = 0.9, width: float = 0.16, seed: int = 1):
    r"""An irregular ellipsoidal body (radii 0.8, 1, 0.7) with a thin finger along +x.

    An icosphere, its vertices jittered by a third of an edge, pushed out along their
    direction d by :math:`(1 + H s(\theta))` with θ the angle from the finger's axis and s a
    smooth step from 1 inside ``width`` (radians, the finger's half-width) to 0 at 1.6 times
    it: a cylinder-like finger of height H = ``length`` whose sides are a few long triangles.
    """
    d, faces, _ = icosphere(subdivisions)
    edge = 1.1 / 2 ** subdivisions
    d = _jitter_on_sphere(d, edge / 3, seed)
    axis = np.array([1.0, 0.0, 0.0])
    theta = np.arccos(np.clip(d @ axis, -1, 1))
    t = np.clip((theta - width) / (0.6 * width), 0, 1)
    step = 1 - t * t * (3 - 2 * t)
    body = d * np.array([0.8, 1.0, 0.7])
    r = np.linalg.norm(body, axis=1, keepdims=True)
    positions = body * (1 + length * step[:, None] / r)
    return positions, faces, None


def _flat_split(positions: np.ndarray, faces: np.ndarray, groups: np.ndarray):
    """Vertices duplicated per group of faces, each group's normal its own (area-weighted)."""
    out_p, out_f, out_n = [], [], []
    base = 0
    for g in np.unique(groups):
        f = faces[groups == g]
        used, local = np.unique(f, return_inverse=True)
        a, b, c = (positions[f[:, k]] for k in range(3))
        n = np.cross(b - a, c - a).sum(0)
        n /= np.linalg.norm(n)
        out_p.append(positions[used])
        out_f.append(local.reshape(-1, 3) + base)
        out_n.append(np.tile(n, (len(used), 1)))
        base += len(used)
    return np.concatenate(out_p), np.concatenate(out_f), np.concatenate(out_n)


def _grid_quad(a, b, c, d, n: int):
    """An n x n grid of the quad a, b, c, d (counter-clockwise): positions and triangles."""
    u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    u, v = u.ravel()[:, None], v.ravel()[:, None]
    p = (1 - u) * (1 - v) * a + u * (1 - v) * b + u * v * c + (1 - u) * v * d
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q0, q1, q2, q3 = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    tri = np.concatenate([np.stack([q0, q1, q2], -1).reshape(-1, 3),
                          np.stack([q0, q2, q3], -1).reshape(-1, 3)])
    return p, tri


def _grid_triangle(a, b, c, n: int):
    """The triangle a, b, c split into n² (n segments per edge): positions and triangles."""
    pts, index = [], {}
    for j in range(n + 1):
        for i in range(n + 1 - j):
            index[i, j] = len(pts)
            pts.append(a + (b - a) * i / n + (c - a) * j / n)
    tri = []
    for j in range(n):
        for i in range(n - j):
            tri.append((index[i, j], index[i + 1, j], index[i, j + 1]))
            if i + j < n - 1:
                tri.append((index[i + 1, j], index[i + 1, j + 1], index[i, j + 1]))
    return np.array(pts), np.array(tri)


def _weld(positions: np.ndarray, faces: np.ndarray, decimals: int = 9):
    key = np.round(positions, decimals)
    unique, index = np.unique(key, axis=0, return_inverse=True)
    return unique, index.reshape(-1)[faces]


def bevelled_box(size=(1.0, 0.7, 0.5), bevel: float = 0.12, n: int = 2):
    """A box with every edge chamfered by ``bevel``, its 26 flat faces split into ``n`` x
    ``n`` grids (6 sides, 12 chamfers, 8 corner triangles as three-quad fans), with split
    normals at every crease."""
    h = np.asarray(size, np.float64) / 2
    quads, groups = [], []

    def corner(sx, sy, sz, ix, iy, iz):
        # The point of the bevelled box near corner (sx, sy, sz) inset on axes i*.
        return np.array([sx * (h[0] - bevel * ix), sy * (h[1] - bevel * iy),
                         sz * (h[2] - bevel * iz)])

    g = 0
    for axis in range(3):
        for sign in (-1, 1):
            # Side: the corners inset on the other two axes.
            o1, o2 = (axis + 1) % 3, (axis + 2) % 3
            pts = []
            for s1, s2 in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                s = np.zeros(3)
                s[axis], s[o1], s[o2] = sign, s1, s2
                inset = np.ones(3)
                inset[axis] = 0
                pts.append(corner(*s, *inset))
            if sign < 0:
                pts = pts[::-1]
            quads.append(pts)
            groups.append(g)
            g += 1
    for axis in range(3):  # chamfers along each axis
        o1, o2 = (axis + 1) % 3, (axis + 2) % 3
        for s1 in (-1, 1):
            for s2 in (-1, 1):
                pts = []
                for sa, off in ((-1, (1, 0)), (1, (1, 0)), (1, (0, 1)), (-1, (0, 1))):
                    s = np.zeros(3)
                    s[axis], s[o1], s[o2] = sa, s1, s2
                    inset = np.zeros(3)
                    inset[axis] = 1
                    inset[o1], inset[o2] = off
                    pts.append(corner(*s, *inset))
                normal = np.zeros(3)
                normal[o1], normal[o2] = s1, s2
                if np.cross(pts[1] - pts[0], pts[2] - pts[0]) @ normal < 0:
                    pts = pts[::-1]
                quads.append(pts)
                groups.append(g)
                g += 1
    positions, faces, face_group = [], [], []
    base = 0
    for pts, grp in zip(quads, groups, strict=True):
        p, tri = _grid_quad(*pts, n)
        positions.append(p)
        faces.append(tri + base)
        face_group.append(np.full(len(tri), grp))
        base += len(p)
    for sx in (-1, 1):  # corner triangles
        for sy in (-1, 1):
            for sz in (-1, 1):
                tri = [corner(sx, sy, sz, 0, 1, 1), corner(sx, sy, sz, 1, 0, 1),
                       corner(sx, sy, sz, 1, 1, 0)]
                if np.cross(tri[1] - tri[0], tri[2] - tri[0]) @ np.array([sx, sy, sz]) < 0:
                    tri = tri[::-1]
                p, t = _grid_triangle(*tri, n)
                positions.append(p)
                faces.append(t + base)
                face_group.append(np.full(len(t), g))
                base += len(p)
                g += 1
    p, f = _weld(np.concatenate(positions), np.concatenate(faces))
    return _flat_split(p, f, np.concatenate(face_group))


def washer(outer: float = 1.0, inner: float = 0.45, height: float = 0.5, segments: int = 24):
    """A thick tube: outer and inner cylinders and two annular caps, creased at the four
    rims (split normals there), smooth around (vertex normals of the cylinders radial)."""
    a = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], 1)
    parts = []

    def band(r0, z0, r1, z1, n0, n1):
        p = np.concatenate([ring * r0, ring * r1])
        p[:segments, 2], p[segments:, 2] = z0, z1
        i = np.arange(segments)
        j = (i + 1) % segments
        f = np.concatenate([np.stack([i, j, j + segments], 1),
                            np.stack([i, j + segments, i + segments], 1)])
        return p, f, np.concatenate([n0, n1])

    zt, zb = height / 2, -height / 2
    parts.append(band(outer, zb, outer, zt, ring, ring))  # outer wall, normals out
    p, f, n = band(inner, zt, inner, zb, -ring, -ring)  # inner wall, normals in
    parts.append((p, f, n))
    top = np.tile([0.0, 0.0, 1.0], (segments, 1))
    parts.append(band(outer, zt, inner, zt, top, top))
    parts.append(band(inner, zb, outer, zb, -top, -top))
    positions, faces, normals, base = [], [], [], 0
    for p, f, n in parts:
        positions.append(p)
        faces.append(f + base)
        normals.append(n)
        base += len(p)
    return np.concatenate(positions), np.concatenate(faces), np.concatenate(normals)


def c_shape(radius: float = 1.0, tube: float = 0.3, gap: float = 0.08, around: int = 48,
            sides: int = 12):
    """A tube of radius ``tube`` along a circle of radius ``radius``, open by ``gap`` (the
    distance between its two flat end caps); smooth along the tube, creased at the caps."""
    span = 2 * np.pi - gap / radius
    t = np.linspace(0, span, around)
    s = np.linspace(0, 2 * np.pi, sides, endpoint=False)
    centre = np.stack([radius * np.cos(t), radius * np.sin(t), np.zeros_like(t)], 1)
    out = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)
    z = np.array([0.0, 0.0, 1.0])
    d = (np.cos(s)[None, :, None] * out[:, None, :] + np.sin(s)[None, :, None] * z)
    positions = (centre[:, None, :] + tube * d).reshape(-1, 3)
    normals = d.reshape(-1, 3)
    i, j = np.meshgrid(np.arange(around - 1), np.arange(sides), indexing="ij")
    a = i * sides + j
    b = i * sides + (j + 1) % sides
    c = (i + 1) * sides + (j + 1) % sides
    e = (i + 1) * sides + j
    faces = np.concatenate([np.stack([a, e, c], -1).reshape(-1, 3),
                            np.stack([a, c, b], -1).reshape(-1, 3)])
    parts_p, parts_f, parts_n = [positions], [faces], [normals]
    base = len(positions)
    for k, sign in ((0, -1.0), (around - 1, 1.0)):  # flat caps, split normals
        tangent = np.array([-np.sin(t[k]), np.cos(t[k]), 0.0]) * sign
        rim = centre[k] + tube * d[k]
        cap = np.concatenate([centre[k][None], rim])
        ring_idx = np.arange(sides)
        f = np.stack([np.zeros(sides, int), ring_idx + 1, (ring_idx + 1) % sides + 1], 1)
        if np.cross(cap[f[0, 1]] - cap[0], cap[f[0, 2]] - cap[0]) @ tangent < 0:
            f = f[:, [0, 2, 1]]
        parts_p.append(cap)
        parts_f.append(f + base)
        parts_n.append(np.tile(tangent, (len(cap), 1)))
        base += len(cap)
    return np.concatenate(parts_p), np.concatenate(parts_f), np.concatenate(parts_n)


def plate(n: int = 3, size: float = 2.0, jitter: float = 0.3, seed: int = 2):
    """A flat square plate in z = 0 of ``2 n²`` triangles, its inner vertices jittered by
    ``jitter`` cells: a few big irregular triangles (normals +z)."""
    rng = np.random.default_rng(seed)
    x = np.linspace(-size / 2, size / 2, n + 1)
    gx, gy = np.meshgrid(x, x)
    p = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    inner = (np.abs(p[:, 0]) < size / 2 - 1e-9) & (np.abs(p[:, 1]) < size / 2 - 1e-9)
    p[inner, :2] += rng.uniform(-jitter, jitter, (int(inner.sum()), 2)) * size / n
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    q0, q1, q2, q3 = idx[:-1, :-1], idx[:-1, 1:], idx[1:, 1:], idx[1:, :-1]
    faces = np.concatenate([np.stack([q0, q1, q2], -1).reshape(-1, 3),
                            np.stack([q0, q2, q3], -1).reshape(-1, 3)])
    return p, faces, np.tile([0.0, 0.0, 1.0], (len(p), 1))


ROUGH = {
    "finger": finger,
    "bevelled_box": bevelled_box,
    "washer": washer,
    "c_shape": c_shape,
    "plate": plate,
}
