"""Sample lattices of edited meshes, as the ``shadeedit`` material's tables.

:mod:`.edits.lattice` decides where the lookup needs more samples than a triangle's corners
and computes them (object space). This module finds the faces an edit touches, and turns the
lattices of every mesh sharing a material into that material's two tables: one record per
refined face (its resolution, first sample, jump threshold and world-space barycentric frame)
and the world-space samples. A refined face's flag is 2 + its record's index.
"""

from __future__ import annotations

import numpy as np

from .bsdf import LATTICE_RECORD, LATTICE_SAMPLE
from .edits.lattice import Lattice, jump_threshold, refine
from .geometry.mesh import closest_points_on_triangles


def triangle_distance(corners: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Distance from the point ``q`` ``(3,)`` to each triangle ``(K, 3, 3)``."""
    if not len(corners):
        return np.zeros(0)
    qq = np.broadcast_to(np.asarray(q, np.float64), (len(corners), 3))
    p, _ = closest_points_on_triangles(qq, corners[:, 0], corners[:, 1], corners[:, 2])
    return np.linalg.norm(p - qq, axis=1)


def faces_reached(surface, faces: np.ndarray, rest: np.ndarray, edit) -> np.ndarray:
    """The faces with a point the edit's kernel may weigh (a superset, sorted).

    On a mesh, the chart's faces whose chart triangle comes within the radius of the
    kernel's centre (chart distance), or whose triangle does in space (the straight and
    geodesic distances, never shorter); elsewhere (a mesh edited as a sphere), the mesh's
    faces within the radius in space.
    """
    from .edits.evaluate import place
    from .edits.weights import reach

    radius = reach(edit.kernel, edit.radius)
    placed = place(edit, surface)
    chart = placed.chart
    if hasattr(chart, "faces"):
        if not np.isfinite(radius):
            return chart.faces
        if placed.distance == "surface":
            tri = np.concatenate([chart.corners, np.zeros((*chart.corners.shape[:2], 1))], 2)
            q = np.append(placed.center[:2], 0.0)
        else:
            tri = surface.positions[surface.faces[chart.faces]]
            q = np.asarray(edit.center, np.float64)
        return chart.faces[triangle_distance(tri, q) < radius * (1 + 1e-9)]
    tri = rest[faces]
    if not np.isfinite(radius):
        return np.arange(len(faces))
    return np.flatnonzero(triangle_distance(tri, np.asarray(edit.center)) < radius * 1.001)


def build(editable, edits, mode: str, reached: np.ndarray, corners_p: np.ndarray,
          corners_n: np.ndarray) -> Lattice:
    """Lattices of the faces ``reached``, for the stack ``edits`` of ``editable``."""
    from .edits.evaluate import lookup
    from .geometry import SurfacePoints

    surface = editable.surface
    rest = editable.rest
    faces = editable.faces

    def evaluate(face, bary):
        p = np.einsum("ij,ijk->ik", bary, rest[faces[face]])
        if not hasattr(surface, "faces"):  # a sphere: its surface points, projected
            points = SurfacePoints(surface.project(p).p)
        else:
            points = SurfacePoints(p, face.copy(), bary.copy())
        looked = lookup(edits, points, surface, mode)
        return looked.p, surface.normal(looked)

    corners = rest[faces[reached]]
    edge = np.max([np.linalg.norm(corners[:, a] - corners[:, b], axis=1)
                   for a, b in ((0, 1), (1, 2), (2, 0))], axis=0) if len(reached) else \
        np.zeros(0)
    return refine(reached, corners_p, corners_n, evaluate, edge, surface.size)


def records(lattice: Lattice, world: np.ndarray, faces: np.ndarray, to_world: np.ndarray,
            normal_to_world: np.ndarray, first_sample: int):
    """The material's records ``(K, LATTICE_RECORD)`` and samples ``(S, LATTICE_SAMPLE)``
    of one mesh's lattices (world space), its samples starting at ``first_sample``."""
    k = len(lattice)
    rec = np.zeros((k, LATTICE_RECORD))
    if k == 0:
        return rec, np.zeros((0, LATTICE_SAMPLE))
    v = world[faces[lattice.faces]]  # (K, 3, 3) as Mitsuba holds them
    e1, e2 = v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]
    # Dual basis: b = G^T (p - v0) with G = E (E^T E)^-1.
    a11, a12, a22 = (np.einsum("ij,ij->i", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
    det = a11 * a22 - a12 * a12
    det = np.where(det == 0, np.finfo(np.float64).tiny, det)
    g1 = (a22[:, None] * e1 - a12[:, None] * e2) / det[:, None]
    g2 = (a11[:, None] * e2 - a12[:, None] * e1) / det[:, None]
    edge = np.max([np.linalg.norm(v[:, a] - v[:, b], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))],
                  axis=0)
    rec[:, 0] = lattice.res
    rec[:, 1] = first_sample + lattice.offset
    rec[:, 2] = jump_threshold(edge, lattice.res)
    rec[:, 3:6], rec[:, 6:9], rec[:, 9:12] = v[:, 0], g1, g2
    p_world = lattice.p @ to_world[:3, :3].T + to_world[:3, 3]
    n_world = lattice.n @ normal_to_world
    length = np.linalg.norm(n_world, axis=1, keepdims=True)
    n_world = n_world / np.where(length > 0, length, 1)
    return rec, np.concatenate([n_world, p_world], 1)
