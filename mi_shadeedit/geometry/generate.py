r"""Test meshes made in code: torus, torus knot, icospheres, a waving figure, and writers.

Every generator returns ``(positions, faces, normals)``: ``(V, 3)`` float64 positions,
``(F, 3)`` int64 triangles wound counter-clockwise seen from outside (so the signed volume is
positive), and ``(V, 3)`` float64 unit vertex normals, analytic where the shape has them.
The closed shapes (torus, knot, icosphere) are watertight: no duplicated vertices, every edge
is used by exactly two triangles.

Write one for a scene with::

    python -m mi_shadeedit.geometry.generate torus OUT.ply [key=value ...]

(``.ply`` through :func:`~mi_shadeedit.geometry.meshio.write_ply`, ``.obj`` through
:func:`write_obj`; ``key=value`` are the generator's keyword arguments, e.g. ``minor=0.3``).

For animation there is :func:`waving_figure`, a deforming character: ``(frames, V, 3)``
positions of one watertight mesh whose arm waves by linear-blend skinning, with the same
faces in every frame. It is not in ``GENERATORS`` (those make one frame); write its frames
with :func:`write_sequence`.
"""

from __future__ import annotations

import ast
import inspect
import math
import os
import sys
from pathlib import Path

import numpy as np

from ..errors import ShadeEditError
from ..values import one_line
from .mesh import area_weighted_normals
from .meshio import write_ply

__all__ = [
    "torus",
    "knot",
    "icosphere",
    "lumpy_sphere",
    "two_parts",
    "waving_figure",
    "write_obj",
    "write_sequence",
    "GENERATORS",
]


def _grid_faces(n_rings: int, n_around: int, flip: bool = False) -> np.ndarray:
    """Triangles of a periodic ``n_rings x n_around`` grid (vertex ``i * n_around + j``).

    Quad ``(i, j)``-``(i+1, j)``-``(i+1, j+1)``-``(i, j+1)`` is split into two triangles, both
    wrapping in ``i`` and ``j`` (a torus topology: no seam vertices are duplicated).
    """
    i, j = np.meshgrid(np.arange(n_rings), np.arange(n_around), indexing="ij")
    i1, j1 = (i + 1) % n_rings, (j + 1) % n_around
    a = i * n_around + j
    b = i1 * n_around + j
    c = i1 * n_around + j1
    d = i * n_around + j1
    if flip:
        tri = np.stack([np.stack([a, c, b], -1), np.stack([a, d, c], -1)], axis=2)
    else:
        tri = np.stack([np.stack([a, b, c], -1), np.stack([a, c, d], -1)], axis=2)
    return tri.reshape(-1, 3).astype(np.int64)


#: The most vertices a generated mesh has (the finest icosphere's: 10 subdivisions). A
#: product of segments beyond it would take tens of GB before failing.
MAX_VERTICES = 10 * 4**10 + 2


def _pair(segments, name: str) -> tuple[int, int]:
    """``segments`` as two whole numbers (a clear refusal otherwise)."""
    try:
        n_a, n_b = segments
        if not all(float(v).is_integer() for v in (n_a, n_b)):
            raise ValueError
    except (TypeError, ValueError, OverflowError):
        raise ShadeEditError(f"{name} needs segments as two whole numbers, e.g."
                             f" segments=(96,48), got {segments!r}") from None
    n_a, n_b = int(n_a), int(n_b)
    if n_a * n_b > MAX_VERTICES:
        raise ShadeEditError(f"{name} segments={n_a},{n_b} make {n_a * n_b:,} vertices; at"
                             f" most {MAX_VERTICES:,} (about the finest icosphere's)")
    return n_a, n_b


def torus(
    major: float = 1.0, minor: float = 0.4, segments: tuple[int, int] = (96, 48)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Torus around the z axis, watertight (the seams at u = 0 and v = 0 share vertices).

    .. math:: p(u, v) = ((R + r \cos v) \cos u, (R + r \cos v) \sin u, r \sin v), \quad
              n(u, v) = (\cos v \cos u, \cos v \sin u, \sin v)

    with ``u = 2 pi i / segments[0]`` around the z axis and ``v = 2 pi j / segments[1]``
    around the tube. ``R = major``, ``r = minor``; needs ``0 < minor < major``.
    """
    n_u, n_v = _pair(segments, "torus")
    if not (0 < minor < major) or n_u < 3 or n_v < 3:
        raise ShadeEditError("torus needs 0 < minor < major and at least 3 segments each way")
    u = 2 * np.pi * np.arange(n_u) / n_u
    v = 2 * np.pi * np.arange(n_v) / n_v
    uu, vv = np.meshgrid(u, v, indexing="ij")
    normals = np.stack([np.cos(vv) * np.cos(uu), np.cos(vv) * np.sin(uu), np.sin(vv)], -1)
    ring = major + minor * np.cos(vv)
    positions = np.stack([ring * np.cos(uu), ring * np.sin(uu), minor * np.sin(vv)], -1)
    positions, normals = positions.reshape(-1, 3), normals.reshape(-1, 3)
    # dp/du x dp/dv points outwards, so (i, j) -> (i+1, j) -> (i+1, j+1) is counter-clockwise.
    return positions, _grid_faces(n_u, n_v), normals


def _torus_knot_curve(p: int, q: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""The (p, q) torus knot c(t) = ((2 + cos qt) cos pt, (2 + cos qt) sin pt, -sin qt) and c'."""
    r = 2.0 + np.cos(q * t)
    dr = -q * np.sin(q * t)
    c = np.stack([r * np.cos(p * t), r * np.sin(p * t), -np.sin(q * t)], -1)
    dc = np.stack(
        [
            dr * np.cos(p * t) - p * r * np.sin(p * t),
            dr * np.sin(p * t) + p * r * np.cos(p * t),
            -q * np.cos(q * t),
        ],
        -1,
    )
    return c, dc


def _closed_rotation_minimizing_frame(
    points: np.ndarray, tangents: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Normal and binormal of a closed curve: a rotation-minimising frame, made periodic.

    The double-reflection method (Wang, Juettler, Zheng, Liu 2008) transports the normal from
    sample to sample with no twist; after a full loop it comes back rotated by the curve's
    holonomy angle, which is then spread evenly along the curve so that the frame closes.
    """
    n = len(points)
    t = tangents / np.linalg.norm(tangents, axis=1, keepdims=True)
    helper = np.array([0.0, 0.0, 1.0]) if abs(t[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    r = np.empty_like(points)
    r[0] = np.cross(t[0], helper)
    r[0] /= np.linalg.norm(r[0])
    for i in range(n):  # n + 1 steps would revisit sample 0: transport to i + 1 (mod n)
        k = (i + 1) % n
        v1 = points[k] - points[i]
        c1 = v1 @ v1
        r_l = r[i] - (2.0 / c1) * (v1 @ r[i]) * v1
        t_l = t[i] - (2.0 / c1) * (v1 @ t[i]) * v1
        v2 = t[k] - t_l
        c2 = v2 @ v2
        r_next = r_l - (2.0 / c2) * (v2 @ r_l) * v2 if c2 > 0 else r_l
        if k == 0:
            closing = r_next
        else:
            r[k] = r_next
    # Holonomy: the angle from the frame we started with to the one we came back with.
    b0 = np.cross(t[0], r[0])
    twist = math.atan2(closing @ b0, closing @ r[0])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    length = s[-1] + np.linalg.norm(points[0] - points[-1])
    angle = -twist * s / length
    b = np.cross(t, r)
    normal = np.cos(angle)[:, None] * r + np.sin(angle)[:, None] * b
    binormal = np.cross(t, normal)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    binormal /= np.linalg.norm(binormal, axis=1, keepdims=True)
    return normal, binormal


def knot(
    p: int = 2, q: int = 3, tube: float = 0.25, segments: tuple[int, int] = (256, 24)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""A tube of radius ``tube`` around the (p, q) torus knot, watertight.

    The centre line is c(t) = ((2 + cos qt) cos pt, (2 + cos qt) sin pt, -sin qt),
    t in [0, 2 pi) (the trefoil for p, q = 2, 3), sampled at ``segments[0]`` points; the tube's
    cross-sections are circles of ``segments[1]`` points in a rotation-minimising frame (no
    twist; closed by spreading the holonomy evenly). The vertex normals are the exact normals of
    the pipe surface: the unit offset from the centre line.
    """
    n_t, n_a = _pair(segments, "knot")
    if math.gcd(int(p), int(q)) != 1 or n_t < 3 or n_a < 3 or not tube > 0:
        raise ShadeEditError("knot needs coprime p, q, tube > 0 and at least 3 segments each way")
    t = 2 * np.pi * np.arange(n_t) / n_t
    centre, tangent = _torus_knot_curve(int(p), int(q), t)
    normal, binormal = _closed_rotation_minimizing_frame(centre, tangent)
    a = 2 * np.pi * np.arange(n_a) / n_a
    offset = (
        np.cos(a)[None, :, None] * normal[:, None, :]
        + np.sin(a)[None, :, None] * binormal[:, None, :]
    )
    positions = (centre[:, None, :] + tube * offset).reshape(-1, 3)
    normals = offset.reshape(-1, 3)
    # The frame (T, N, B) is right-handed, so d/dt x d/da points inwards: flip the winding.
    return positions, _grid_faces(n_t, n_a, flip=True), normals


_PHI = (1.0 + math.sqrt(5.0)) / 2.0
_ICOSAHEDRON_VERTICES = np.array(
    [
        [-1, _PHI, 0], [1, _PHI, 0], [-1, -_PHI, 0], [1, -_PHI, 0],
        [0, -1, _PHI], [0, 1, _PHI], [0, -1, -_PHI], [0, 1, -_PHI],
        [_PHI, 0, -1], [_PHI, 0, 1], [-_PHI, 0, -1], [-_PHI, 0, 1],
    ],
    dtype=np.float64,
)  # fmt: skip
_ICOSAHEDRON_FACES = np.array(
    [
        [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
        [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
        [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
        [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
    ],
    dtype=np.int64,
)  # fmt: skip


def icosphere_vertex_count(subdivisions: int) -> int:
    """Vertices of :func:`icosphere`: 10 * 4^s + 2 (163,842 for s = 7)."""
    return 10 * 4 ** int(subdivisions) + 2


def icosphere(subdivisions: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit icosphere: the icosahedron with each triangle split in 4, ``subdivisions`` times.

    Each split puts a vertex at every edge's midpoint, pushed out to the unit sphere. It has
    ``10 * 4^s + 2`` vertices and ``20 * 4^s`` triangles; normals are the positions.
    """
    # 10 is ten million vertices; one more would be 42 million (gigabytes).
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)) \
            or not 0 <= subdivisions <= 10:
        raise ShadeEditError(f"subdivisions must be an integer from 0 to 10, got {subdivisions!r}")
    s = int(subdivisions)
    positions = _ICOSAHEDRON_VERTICES / np.linalg.norm(_ICOSAHEDRON_VERTICES, axis=1)[:, None]
    faces = _ICOSAHEDRON_FACES.copy()
    for _ in range(s):
        n_v = len(positions)
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        edges = np.stack([np.stack([a, b], 1), np.stack([b, c], 1), np.stack([c, a], 1)])
        lo, hi = edges.min(axis=2), edges.max(axis=2)
        key = lo * n_v + hi  # (3, F)
        unique_key, inverse = np.unique(key.ravel(), return_inverse=True)
        mid = positions[unique_key // n_v] + positions[unique_key % n_v]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = (inverse.reshape(3, -1) + n_v).astype(np.int64)
        ab, bc, ca = m[0], m[1], m[2]
        faces = np.concatenate(
            [
                np.stack([a, ab, ca], 1),
                np.stack([ab, b, bc], 1),
                np.stack([ca, bc, c], 1),
                np.stack([ab, bc, ca], 1),
            ]
        )
        positions = np.concatenate([positions, mid])
    return positions, faces, positions.copy()


def _lump(direction: np.ndarray, seed: int, count: int = 4) -> np.ndarray:
    """A smooth function of the unit direction: the mean of a few low-frequency sinusoids."""
    rng = np.random.default_rng(seed)
    wave = rng.normal(size=(count, 3))
    wave *= rng.uniform(1.5, 3.0, size=(count, 1)) / np.linalg.norm(wave, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, size=count)
    return np.sin(direction @ wave.T + phase).mean(axis=1)


def lumpy_sphere(
    subdivisions: int = 4, amplitude: float = 0.15, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""An icosphere with smooth bumps: radius ``1 + amplitude * f(d)`` along each direction d.

    ``f`` is the mean of four sinusoids :math:`\sin(k_i \cdot d + \varphi_i)` with random
    :math:`|k_i| \in [1.5, 3]` (``seed``), so ``|f| <= 1``. Normals are the mesh's own
    area-weighted vertex normals.
    """
    direction, faces, _ = icosphere(subdivisions)
    positions = direction * (1.0 + amplitude * _lump(direction, seed))[:, None]
    return positions, faces, area_weighted_normals(positions, faces)


def two_parts(
    gap: float = 0.05, subdivisions: int = 3
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two unit icospheres, one mesh with two connected components, ``gap`` apart.

    Each sphere is turned so that one of its vertices points at the other sphere (along x);
    the two meshes are convex, so their closest points are exactly those two vertices, at
    ``(-gap / 2, 0, 0)`` and ``(gap / 2, 0, 0)``. Normals are analytic (the directions).
    """
    if not gap > 0:
        raise ShadeEditError("two_parts needs gap > 0")
    direction, faces, _ = icosphere(subdivisions)
    # Rotate vertex 9 (a corner of the icosahedron) onto +x: Rodrigues' rotation.
    d = direction[9]
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(d, x)
    s, c = np.linalg.norm(axis), d @ x
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rot = np.eye(3) + s * kx + (1 - c) * (kx @ kx)
    unit = direction @ rot.T
    unit[9] = x  # exactly
    shift = 1.0 + gap / 2.0
    left = unit - (shift, 0.0, 0.0)  # vertex 9 at -gap/2
    turned = unit * (-1.0, -1.0, 1.0)  # half a turn about z (a rotation: winding kept)
    right = turned + (shift, 0.0, 0.0)  # vertex 9 at +gap/2
    positions = np.concatenate([left, right])
    all_faces = np.concatenate([faces, faces + len(unit)])
    normals = np.concatenate([unit, turned])
    return positions, all_faces, normals


def _sphere_exit(origin: np.ndarray, d: np.ndarray, centre: np.ndarray, r: float) -> np.ndarray:
    """Largest t with ``|origin + t d - centre| = r`` for unit rows ``d``; -inf on a miss."""
    oc = origin - centre
    b = d @ oc
    disc = b * b - (oc @ oc - r * r)
    return np.where(disc >= 0, -b + np.sqrt(np.maximum(disc, 0.0)), -np.inf)


def _capsule_exit(
    origin: np.ndarray, d: np.ndarray, a: np.ndarray, b: np.ndarray, r: float
) -> np.ndarray:
    """Where rays from ``origin`` (inside the capsule) along unit rows ``d`` leave it.

    The capsule (points within ``r`` of the segment ab) is the union of its two end balls and
    the finite cylinder, so the exit is the largest of their exits; the cylinder's counts only
    where its exit point lies over the segment (elsewhere the ray leaves through a ball).
    """
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length
    t = np.maximum(_sphere_exit(origin, d, a, r), _sphere_exit(origin, d, b, r))
    oa = origin - a
    d_perp = d - np.outer(d @ u, u)
    o_perp = oa - (oa @ u) * u
    qa = np.einsum("ij,ij->i", d_perp, d_perp)
    qb = d_perp @ o_perp
    qc = o_perp @ o_perp - r * r  # <= 0: the origin is inside the infinite cylinder
    valid = qa > 1e-12  # rays along the axis leave through a ball
    t_cyl = (-qb + np.sqrt(np.maximum(qb * qb - qa * qc, 0.0))) / np.where(valid, qa, 1.0)
    s = oa @ u + t_cyl * (d @ u)
    return np.maximum(t, np.where(valid & (s >= 0) & (s <= length), t_cyl, -np.inf))


# The waving figure's rest pose (T-pose): a body capsule along z and an arm capsule along +x
# that starts inside the body, so that both contain _FIGURE_CENTRE and their union is
# star-shaped from it.
_FIGURE_BODY = (np.array([0.0, 0.0, -0.52]), np.array([0.0, 0.0, 0.52]), 0.28)
_FIGURE_ARM = (np.array([0.14, 0.0, 0.38]), np.array([0.78, 0.0, 0.38]), 0.12)
_FIGURE_CENTRE = np.array([0.14, 0.0, 0.38])
_FIGURE_SHOULDER = np.array([0.28, 0.0, 0.38])  # the pivot: where the arm's axis leaves the body
_FIGURE_BLEND = (0.02, 0.26)  # the skinning weight's ramp along the arm, from the shoulder


def _figure_radius(d: np.ndarray) -> np.ndarray:
    """Distance from the figure's centre to its surface along unit rows ``d``.

    A soft maximum (a 6-norm) of the two capsules' exits: a small smooth fillet at the armpit
    instead of a crease, and still one surface point per direction.
    """
    t_body = _capsule_exit(_FIGURE_CENTRE, d, *_FIGURE_BODY)
    t_arm = _capsule_exit(_FIGURE_CENTRE, d, *_FIGURE_ARM)
    return (t_body**6 + t_arm**6) ** (1.0 / 6.0)


def _waving_figure_rig(subdivisions: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rest pose of :func:`waving_figure`: ``(positions, faces, skinning weights)``.

    Each icosphere vertex is a direction from the figure's centre, placed where that ray
    leaves the body-and-arm union. The directions are first pulled towards the arm (polar
    angle ``a -> a - 0.5 sin a`` from +x, so the thin arm gets about a third of the vertices)
    and then relaxed for 20 steps towards their neighbours' mean on the surface, which evens
    out the edge lengths (the feet, far from the centre, are otherwise coarse; the bare
    icosahedron is not relaxed). While every spherical triangle of directions keeps its
    orientation, the mesh is an embedding.
    """
    d, faces, _ = icosphere(subdivisions)
    x = np.array([1.0, 0.0, 0.0])
    cos_a = np.clip(d[:, 0], -1.0, 1.0)
    side = d - cos_a[:, None] * x
    side_len = np.linalg.norm(side, axis=1, keepdims=True)
    side = np.divide(side, side_len, out=np.zeros_like(side), where=side_len > 1e-12)
    a = np.arccos(cos_a)
    a -= 0.5 * np.sin(a)
    d = np.cos(a)[:, None] * x + np.sin(a)[:, None] * side
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)
    degree = np.bincount(edges.ravel(), minlength=len(d)).astype(np.float64)
    for _ in range(20 if subdivisions > 0 else 0):  # the 12 corners alone drift together
        p = _figure_radius(d)[:, None] * d
        mean = np.zeros_like(p)
        np.add.at(mean, edges[:, 0], p[edges[:, 1]])
        np.add.at(mean, edges[:, 1], p[edges[:, 0]])
        mean /= degree[:, None]
        d += 0.5 * (mean / np.linalg.norm(mean, axis=1, keepdims=True) - d)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
    positions = _FIGURE_CENTRE + _figure_radius(d)[:, None] * d
    # Smoothstep along the arm's axis from the shoulder: 0 on the whole body.
    u0, u1 = _FIGURE_BLEND
    u = np.clip(((positions - _FIGURE_SHOULDER) @ x - u0) / (u1 - u0), 0.0, 1.0)
    return positions, faces, u * u * (3.0 - 2.0 * u)


def waving_figure(
    frames: int = 20, subdivisions: int = 3, wave: float = 50.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""A figure waving its arm: ``frames`` poses of one watertight mesh, for animation tests.

    A body capsule 1.6 tall along z (radius 0.28, centred at the origin) with an arm capsule
    (radius 0.12) along +x from a shoulder at height 0.38, reaching x = 0.9 in the rest pose;
    the two are joined by a small smooth fillet into one closed genus-0 surface, built from
    ``icosphere(subdivisions)`` (``10 * 4^s + 2`` vertices: 642 for s = 3, 2562 for s = 4).
    Frame k is linear-blend skinning of the rest pose X (frame 0):

    .. math:: x_k = (1 - w) X + w (R(\theta_k)(X - S) + S), \quad
              \theta_k = \mathrm{radians}(\mathit{wave}) \sin(2 \pi k / \mathit{frames})

    with S the shoulder, R a rotation about -y (a positive angle raises the arm) and w the
    smoothstep of the distance along the arm from S over [0.02, 0.26]: 0 on the whole body,
    which stays bitwise fixed, and 1 on the outer arm, which turns rigidly. At frame
    ``frames / 4`` the arm is up by ``wave`` degrees, at ``3 frames / 4`` down, close to the
    body's side. For ``|wave| <= 60`` no frame self-intersects (checked for s <= 5; at 90 the
    arm goes into the body) and every frame is wound counter-clockwise seen from outside.

    Returns
    -------
    positions : (frames, V, 3) float64
    faces : (F, 3) int64, the same for every frame
    rest_normals : (V, 3) float64, the area-weighted vertex normals of frame 0
    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ShadeEditError(f"waving_figure needs an integer frames >= 1, got {frames!r}")
    if isinstance(subdivisions, bool) or not isinstance(subdivisions, (int, np.integer)):
        raise ShadeEditError(f"waving_figure needs an integer subdivisions, got {subdivisions!r}")
    if not 0 <= subdivisions <= 6:
        raise ShadeEditError(f"waving_figure needs 0 <= subdivisions <= 6, got {subdivisions}")
    try:
        wave = float(wave)
    except (TypeError, ValueError):
        raise ShadeEditError(f"waving_figure needs a number for wave, got {wave!r}") from None
    if not math.isfinite(wave):
        raise ShadeEditError(f"waving_figure needs a finite wave, got {wave}")
    rest, faces, w = _waving_figure_rig(int(subdivisions))
    moving = w > 0
    arm, w_arm = rest[moving] - _FIGURE_SHOULDER, w[moving, None]
    positions = np.repeat(rest[None], int(frames), axis=0)
    for k in range(1, int(frames)):
        theta = math.radians(wave) * math.sin(2.0 * math.pi * k / frames)
        if theta == 0.0:
            continue  # exactly the rest pose (the blend would round (X - S) + S)
        c, s = math.cos(theta), math.sin(theta)
        rot = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        # Only the arm is written: the body's vertices stay the rest pose's, bit for bit.
        positions[k, moving] = (1.0 - w_arm) * rest[moving] + w_arm * (
            arm @ rot.T + _FIGURE_SHOULDER
        )
    return positions, faces, area_weighted_normals(rest, faces)


def write_obj(
    path: str | os.PathLike,
    positions: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray | None = None,
    uvs: np.ndarray | None = None,
) -> None:
    """Write a Wavefront OBJ (1-based ``f`` records, ``v/vt/vn`` per vertex), float32 precision.

    Normals and uvs are per vertex, indexed like the positions.
    """
    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    faces = np.asarray(faces, np.int64).reshape(-1, 3) + 1
    lines = ["# mi_shadeedit.geometry.generate"]
    lines += [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in positions]
    if uvs is not None:
        lines += [f"vt {u:.9g} {v:.9g}" for u, v in np.asarray(uvs, np.float64).reshape(-1, 2)]
    if normals is not None:
        normals = np.asarray(normals, np.float64).reshape(-1, 3)
        lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in normals]
    if uvs is not None and normals is not None:
        fmt = "f {0}/{0}/{0} {1}/{1}/{1} {2}/{2}/{2}"
    elif uvs is not None:
        fmt = "f {0}/{0} {1}/{1} {2}/{2}"
    elif normals is not None:
        fmt = "f {0}//{0} {1}//{1} {2}//{2}"
    else:
        fmt = "f {0} {1} {2}"
    lines += [fmt.format(a, b, c) for a, b, c in faces]
    with open(path, "w", encoding="ascii") as f:
        f.write("\n".join(lines) + "\n")


def write_sequence(
    folder: str | os.PathLike,
    positions: np.ndarray,
    faces: np.ndarray,
    pattern: str = "frame_{frame:04d}.ply",
) -> list[Path]:
    """Write each of the ``(frames, V, 3)`` ``positions`` as a PLY in ``folder`` (made if missing).

    File k is named ``pattern.format(frame=k)``. No normals are stored, so Mitsuba computes
    its own smooth normals for each frame. Returns the paths, in frame order.
    """
    positions = np.asarray(positions, np.float64)
    if positions.ndim != 3 or positions.shape[2] != 3:
        raise ShadeEditError(f"write_sequence needs (frames, V, 3) positions: {positions.shape}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = [folder / pattern.format(frame=k) for k in range(len(positions))]
    if len(set(paths)) != len(paths):
        raise ShadeEditError(f"write_sequence: pattern {pattern!r} gives the same name twice")
    for path, frame in zip(paths, positions, strict=True):
        write_ply(path, frame, faces)
    return paths


GENERATORS = {
    "torus": torus,
    "knot": knot,
    "icosphere": icosphere,
    "lumpy_sphere": lumpy_sphere,
    "two_parts": two_parts,
}


def _check_options(kwargs: dict, accepted) -> None:
    """Whole numbers where the default is one (a seed: not negative), finite numbers where it
    is a float: the generators' own errors would be numpy's words, or a traceback."""
    for key, value in kwargs.items():
        default = accepted[key].default
        if isinstance(default, bool) or not isinstance(default, (int, float)):
            continue
        real = isinstance(value, (int, float)) and not isinstance(value, bool)
        if isinstance(default, int) and not (real and float(value).is_integer()
                                             and (key != "seed" or value >= 0)):
            what = "a whole number >= 0" if key == "seed" else "a whole number"
            raise ShadeEditError(f"{key} must be {what}, got {value!r}")
        if isinstance(default, int):
            kwargs[key] = int(value)  # 2.0 is 2 (numpy's seeding takes no float)
        if isinstance(default, float) and not (real and math.isfinite(value)):
            raise ShadeEditError(f"{key} must be a finite number, got {value!r}")


def main(argv: list[str] | None = None) -> int:
    """``python -m mi_shadeedit.geometry.generate SHAPE OUT.(ply|obj) [key=value ...]``."""
    argv = sys.argv[1:] if argv is None else argv
    usage = ("usage: python -m mi_shadeedit.geometry.generate "
             f"{{{','.join(GENERATORS)}}} OUT.ply|OUT.obj [key=value ...]")
    if argv[:1] in (["-h"], ["--help"]):
        print(usage + "\n\nshapes and their options (key=value, Python literals):")
        for name, generator in GENERATORS.items():
            options = ", ".join(f"{k}={p.default!r}" for k, p in
                                inspect.signature(generator).parameters.items())
            print(f"  {name:<16}{options or '(none)'}")
        return 0
    if argv and argv[0] not in GENERATORS and not argv[0].startswith("-"):
        print(f"generate: no shape {argv[0]!r} (shapes: {', '.join(GENERATORS)})",
              file=sys.stderr)
        return 2
    if len(argv) < 2 or argv[0] not in GENERATORS:
        print(usage + " (--help: the shapes' options)", file=sys.stderr)
        return 2
    out = argv[1]
    if not out.lower().endswith((".ply", ".obj")):
        print(f"generate {argv[0]}: the output must be a .ply or .obj file, got {out!r}",
              file=sys.stderr)
        return 2
    folder = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(folder):
        print(f"generate {argv[0]}: the output's folder does not exist: {folder}",
              file=sys.stderr)
        return 2
    kwargs = {}
    try:
        for arg in argv[2:]:
            key, sep, value = arg.partition("=")
            if not sep:
                raise ShadeEditError(f"expected key=value, got {arg!r}")
            if value.strip().lstrip("+-").lower() in ("inf", "infinity", "nan"):
                raise ShadeEditError(f"{key} must be a finite number, got {value}")
            try:
                kwargs[key] = ast.literal_eval(value)
            except (ValueError, SyntaxError):
                raise ShadeEditError(f"{key}: not a Python literal: {value!r}") from None
        generator = GENERATORS[argv[0]]
        accepted = inspect.signature(generator).parameters
        unknown = [k for k in kwargs if k not in accepted]
        if unknown:
            raise ShadeEditError(f"no option {', '.join(unknown)} (its options:"
                                 f" {', '.join(accepted) or 'none'})")
        _check_options(kwargs, accepted)
        with np.errstate(all="ignore"):  # an overflow is said below, in one line
            positions, faces, normals = generator(**kwargs)
        if not np.all(np.abs(positions) < np.finfo(np.float32).max):
            raise ShadeEditError("these options put vertices beyond what a mesh file holds"
                                 " (float32: |x| < 3.4e38); give smaller sizes")
    except (ShadeEditError, TypeError, ValueError) as e:
        print(f"generate {argv[0]}: {one_line(str(e))}", file=sys.stderr)
        return 2
    try:
        if out.lower().endswith(".obj"):
            write_obj(out, positions, faces, normals)
        else:
            write_ply(out, positions, faces, normals)
    except OSError as e:  # a folder by that name, no permission, a full disk
        print(f"generate {argv[0]}: cannot write {out}: {e.strerror or e}", file=sys.stderr)
        return 2
    print(f"{out}: {len(positions)} vertices, {len(faces)} triangles")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
