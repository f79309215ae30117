"""The paper's sphere as a triangle mesh: a UV sphere with normals, UVs and the lookup attribute.

Run ``python -m mi_shadeedit.geometry.uvsphere OUT.ply [U V]`` to (re)generate
``scenes/meshes/uvsphere.ply``.
"""

from __future__ import annotations

import sys

import numpy as np

from .meshio import write_ply

DEFAULT_SEGMENTS = (192, 96)


def uv_sphere(segments: tuple[int, int] = DEFAULT_SEGMENTS):
    """Unit sphere at the origin, u = phi / 2pi, v = theta / pi (theta from +z).

    Returns
    -------
    positions, normals, uvs, faces
        ``(U + 1) (V + 1)`` vertices (the seam and the poles are duplicated so that every
        vertex has its own (u, v)) and outward-wound triangles (none degenerate).
    """
    U, V = segments
    u, v = np.meshgrid(np.arange(U + 1) / U, np.arange(V + 1) / V)  # (V + 1, U + 1)
    phi, theta = 2 * np.pi * u, np.pi * v
    pos = np.stack(
        [np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], -1
    ).reshape(-1, 3)
    uvs = np.stack([u, v], -1).reshape(-1, 2)

    def idx(i, j):
        return j * (U + 1) + i

    i, j = np.meshgrid(np.arange(U), np.arange(V))
    i, j = i.ravel(), j.ravel()
    # (i, j) -> (i, j+1) -> (i+1, j) winds outward: dp/dv x dp/du points away from the centre.
    upper = np.stack([idx(i, j), idx(i, j + 1), idx(i + 1, j)], -1)
    lower = np.stack([idx(i + 1, j), idx(i, j + 1), idx(i + 1, j + 1)], -1)
    faces = np.concatenate([upper[j > 0], lower[j < V - 1]])
    return pos, pos.copy(), uvs, faces


def write_uv_sphere(path, segments: tuple[int, int] = DEFAULT_SEGMENTS) -> None:
    """Write the UV sphere as PLY, with ``lookup`` (= rest position: no edit) per vertex."""
    pos, nrm, uvs, faces = uv_sphere(segments)
    write_ply(path, pos, faces, normals=nrm, uvs=uvs, attributes={"lookup": pos})


if __name__ == "__main__":
    args = sys.argv[1:]
    if len(args) not in (1, 3):
        sys.exit("usage: python -m mi_shadeedit.geometry.uvsphere OUT.ply [U V]")
    seg = (int(args[1]), int(args[2])) if len(args) == 3 else DEFAULT_SEGMENTS
    write_uv_sphere(args[0], seg)
