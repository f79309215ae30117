r"""A lookup carried to another pose of the same mesh: surface coordinates, then a gather.

An edit is made on one pose of a mesh (the *rest* pose). Its lookup L(X) is a point of that
surface; in surface coordinates it is a triangle t and barycentrics :math:`\beta` there, and
those name the same place of the body in every pose of a mesh with the same triangles. In
pose k the looked-up position and normal are therefore

.. math:: L_k(X) = \sum_i \beta_i V^k_{t_i}, \qquad
          n_k(X) = \frac{\sum_i \beta_i N^k_{t_i}}{\lVert \sum_i \beta_i N^k_{t_i} \rVert}

with :math:`V^k, N^k` pose k's vertex positions and (Mitsuba's) vertex normals: the normal
stored at the looked-up place, as the paper defines it, in that pose. Locating L once
(:func:`locate`: one closest-point query at the rest pose) makes every pose a gather
(:func:`carry`): no new lookup, no edit evaluated again.

Where the normal the rest pose looked up is not the blend of its triangle's normals (a lookup
point on a crease of split normals, where the point is shared by triangles that shade
differently), the stored normal is turned with its triangle instead (the rotation taking the
triangle's rest frame to its frame in pose k).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry import SurfacePoints
from .lattice import Lattice

__all__ = ["Located", "carry", "locate", "refine_for_poses", "rigid_faces"]

#: Looked-up normals further than this (chord length) from the blend of their triangle's
#: normals are turned with the triangle rather than blended again.
NORMAL_MATCH = 1e-4


@dataclass(eq=False)
class Located:
    """One stack's lookup in surface coordinates of the rest pose.

    Attributes
    ----------
    moved
        ``(V,)`` vertices whose lookup is not the vertex itself (the others show their own
        position and normal in every pose, bit for bit).
    vertex
        The moved vertices' lookup points (triangle and barycentrics).
    vertex_turned
        ``(M,)`` which of them keep their rest normal turned with the triangle, and
        ``vertex_normal`` ``(M, 3)`` that rest normal (object space).
    lattice
        The stack's sample lattices at rest (their faces, resolutions and offsets are kept).
    sample, sample_turned, sample_normal
        The same for every lattice sample.
    """

    moved: np.ndarray
    vertex: SurfacePoints
    vertex_turned: np.ndarray
    vertex_normal: np.ndarray
    lattice: Lattice
    sample: SurfacePoints
    sample_turned: np.ndarray
    sample_normal: np.ndarray


def _on_surface(surface, p: np.ndarray, n: np.ndarray):
    """Triangle and barycentrics of surface points p, and which normals n must be turned."""
    points = surface.project(p)
    if len(p) == 0:
        return points, np.zeros(0, bool)
    blend = surface.normal(points)
    turned = np.linalg.norm(blend - n, axis=1) > NORMAL_MATCH
    return points, turned


def locate(surface, rest: np.ndarray, p: np.ndarray, n: np.ndarray,
           lattice: Lattice) -> Located:
    """Locate one stack's lookup on the rest pose's ``surface`` (a mesh surface).

    ``rest``: ``(V, 3)`` the vertices X; ``p``, ``n``: the stack's looked-up positions and
    normals at them (object space); ``lattice``: its sample lattices.
    """
    moved = np.any(p != rest, axis=1) | np.any(n != surface.normals, axis=1)
    vertex, v_turned = _on_surface(surface, p[moved], n[moved])
    sample, s_turned = _on_surface(surface, lattice.p, lattice.n)
    return Located(moved, vertex, v_turned, n[moved][v_turned], lattice, sample, s_turned,
                   lattice.n[s_turned])


def _frames(corners: np.ndarray) -> np.ndarray:
    """``(N, 3, 3)`` orthonormal frames of triangles ``(N, 3 corners, 3)``: rows e1, e2, n."""
    e1 = corners[:, 1] - corners[:, 0]
    n = np.cross(e1, corners[:, 2] - corners[:, 0])
    e1 = e1 / np.linalg.norm(e1, axis=1, keepdims=True)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    return np.stack([e1, np.cross(n, e1), n], 1)


def _gather(faces: np.ndarray, points: SurfacePoints, turned: np.ndarray, rest_normal,
            rest: np.ndarray, positions: np.ndarray, normals: np.ndarray):
    corners = np.take(faces, points.face, axis=0)  # (N, 3)
    b = points.bary
    p = sum(b[:, k, None] * np.take(positions, corners[:, k], axis=0) for k in range(3))
    blend = sum(b[:, k, None] * np.take(normals, corners[:, k], axis=0) for k in range(3))
    length = np.sqrt(np.einsum("ij,ij->i", blend, blend))[:, None]
    n = blend / np.where(length > 0, length, 1)
    if turned.any():
        c = corners[turned]
        # R = F_k^T F_0 takes rest frame axes to pose k's: n_k = R n_0.
        f0, fk = _frames(rest[c]), _frames(positions[c])
        n[turned] = np.einsum("nji,njk,nk->ni", fk, f0, rest_normal)
    return p, n


def _gather_poses(faces, points: SurfacePoints, turned, rest_normal, rest, positions,
                  normals):
    """:func:`_gather` in every pose at once: ``positions``, ``normals`` ``(P, V, 3)``;
    returns ``(P, N, 3)`` positions and unit normals."""
    corners = np.take(faces, points.face, axis=0)
    b = points.bary[None, :, :, None]  # (1, N, 3, 1)
    p = (b * positions[:, corners]).sum(axis=2)  # (P, N, 3)
    blend = (b * normals[:, corners]).sum(axis=2)
    n = blend / np.maximum(np.linalg.norm(blend, axis=-1, keepdims=True), 1e-300)
    if turned.any():
        c = corners[turned]
        f0 = _frames(rest[c])
        for i in range(len(positions)):
            fk = _frames(positions[i][c])
            n[i, turned] = np.einsum("nji,njk,nk->ni", fk, f0, rest_normal)
    return p, n


def carry(located: Located, faces: np.ndarray, rest: np.ndarray, positions: np.ndarray,
          normals: np.ndarray, normal_matrix: np.ndarray | None = None):
    """The located lookup in another pose, at the moved vertices and the lattice samples.

    ``faces``: the mesh's triangles (the same in every pose); ``rest``: the rest pose's
    vertices; ``positions``, ``normals``: ``(V, 3)`` the pose's vertices and unit vertex
    normals, all in one space (object or world: a barycentric blend commutes with an affine
    map); ``normal_matrix``: maps the located object-space normals into that space
    (``n @ normal_matrix``; None: object space).

    Returns ``(p, n)`` at the moved vertices (``located.moved``) and ``(p, n)`` at the
    lattice samples, in that space; unmoved vertices keep the pose's own values.
    """
    def rest_normals(n):
        if normal_matrix is None or not len(n):
            return n
        n = n @ normal_matrix
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    vp, vn = _gather(faces, located.vertex, located.vertex_turned,
                     rest_normals(located.vertex_normal), rest, positions, normals)
    sp, sn = _gather(faces, located.sample, located.sample_turned,
                     rest_normals(located.sample_normal), rest, positions, normals)
    return vp, vn, sp, sn


def rigid_faces(rest: np.ndarray, faces: np.ndarray, poses, tolerance: float = 1e-9
                ) -> np.ndarray:
    """``(F,)`` faces around which every pose moves the mesh rigidly: each of their corners'
    faces turns and shifts by one and the same rigid motion (static parts, rigid limbs).

    A lookup that lands only on such faces is carried by a rigid motion, which commutes with
    the renderer's interpolation: its lattices need no check in the poses.
    """
    ok = np.ones(len(rest), bool)
    size = float(np.ptp(rest, axis=0).max()) or 1.0
    f0 = _frames(rest[faces])
    for positions, _ in poses:
        fk = _frames(positions[faces])
        rot = np.einsum("fji,fjk->fik", fk, f0)  # R_f = F_k^T F_0
        shift = positions[faces[:, 0]] - np.einsum("fij,fj->fi", rot, rest[faces[:, 0]])
        motion = np.concatenate([rot.reshape(-1, 9), shift / size], axis=1)  # (F, 12)
        # Each vertex's motions over its faces: their spread must be nil.
        lo = np.full((len(rest), 12), np.inf)
        hi = np.full((len(rest), 12), -np.inf)
        for k in range(3):
            np.minimum.at(lo, faces[:, k], motion)
            np.maximum.at(hi, faces[:, k], motion)
        ok &= (hi - lo).max(axis=1) <= tolerance
    return ok[faces].all(axis=1)


def refine_for_poses(located_on, surface, drags, mode: str, p: np.ndarray, n: np.ndarray,
                     faces: np.ndarray, check: np.ndarray, poses, rigid=None) -> Lattice:
    """Sample lattices exact to the lattices' tolerance at the rest pose *and* in ``poses``.

    A lattice refined at the rest pose interpolates the carried lookup well where the
    mesh moves rigidly; where it bends (a shoulder), the carried lookup of a sub-triangle
    bends with it and needs finer samples. The faces ``check`` are refined by
    :func:`~.lattice.refine` until the renderer's interpolation is within tolerance at the
    rest pose and, carried, in every pose.

    Parameters
    ----------
    located_on
        The rest pose's mesh surface (closest points, normals: where samples are located).
    surface
        The surface the edits are evaluated on (the mesh's, or the sphere it samples).
    drags, mode
        The stack; ``p``, ``n``: its lookup at the vertices (object space).
    faces
        ``(F, 3)`` the mesh's triangles; ``check``: the faces the stack may change.
    poses
        ``[(positions (V, 3), unit normals (V, 3))]`` object space.
    rigid
        ``(F,)`` :func:`rigid_faces` of the poses (None: every face checked in them): a face
        whose samples and test points all land on rigid faces is checked at rest only.
    """
    from .evaluate import lookup
    from .lattice import interpolation_error, refine

    rest = located_on.positions
    corners = faces[check]
    c = rest[corners]
    edge = np.max([np.linalg.norm(c[:, a] - c[:, b], axis=1)
                   for a, b in ((0, 1), (1, 2), (2, 0))], axis=0)

    def evaluate(face, bary):
        x = np.einsum("ij,ijk->ik", bary, rest[faces[face]])
        if getattr(surface, "can_fold", False):
            looked = lookup(list(drags), SurfacePoints(x, face.copy(), bary.copy()), surface,
                            mode)
        else:  # a mesh edited as its sphere: the lookup is on the sphere
            looked = lookup(list(drags), SurfacePoints(surface.project(x).p), surface, mode)
        return looked.p, surface.normal(looked)

    # Every pose at once: (P, V, 3) arrays, so each check is a few large numpy operations.
    pose_p = np.stack([np.asarray(q, np.float64) for q, _ in poses]) if poses else None
    pose_n = np.stack([np.asarray(m, np.float64) for _, m in poses]) if poses else None

    def error(f_act, res, sp, sn, tp, tn, edge_act, tol_p):
        err = interpolation_error(f_act, res, sp, sn, tp, tn, edge_act, tol_p)
        if pose_p is None:
            return err
        samples, s_turned = _on_surface(located_on, sp.reshape(-1, 3), sn.reshape(-1, 3))
        tests, t_turned = _on_surface(located_on, tp.reshape(-1, 3), tn.reshape(-1, 3))
        s, t = sp.shape[1], tp.shape[1]
        if rigid is not None:  # only where a pose bends what the lookup lands on
            bends = ~(rigid[samples.face].reshape(-1, s).all(axis=1)
                      & rigid[tests.face].reshape(-1, t).all(axis=1))
            if not bends.any():
                return err
            rows = np.flatnonzero(bends)
            sp, sn, tp, tn = sp[rows], sn[rows], tp[rows], tn[rows]
            f_act, edge_act = f_act[rows], edge_act[rows]
            samples = samples.take(np.flatnonzero(np.repeat(bends, s)))
            tests = tests.take(np.flatnonzero(np.repeat(bends, t)))
            s_turned = s_turned[np.repeat(bends, s)]
            t_turned = t_turned[np.repeat(bends, t)]
        else:
            rows = slice(None)
        k = sp.shape[0]
        spk, snk = _gather_poses(faces, samples, s_turned, sn.reshape(-1, 3)[s_turned], rest,
                                 pose_p, pose_n)
        tpk, tnk = _gather_poses(faces, tests, t_turned, tn.reshape(-1, 3)[t_turned], rest,
                                 pose_p, pose_n)
        q = len(pose_p)
        pose_err = interpolation_error(
            np.tile(f_act, q), res, spk.reshape(q * k, s, 3), snk.reshape(q * k, s, 3),
            tpk.reshape(q * k, t, 3), tnk.reshape(q * k, t, 3), np.tile(edge_act, q), tol_p)
        err = err.copy()
        err[rows] = np.maximum(err[rows], pose_err.reshape(q, k).max(axis=0))
        return err

    return refine(np.asarray(check, np.int64), p[corners], n[corners], evaluate, edge,
                  located_on.size, error=error)
