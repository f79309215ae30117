"""Sample lattices of edited meshes, as the ``shadeedit`` material's tables.

:mod:`.edits.lattice` decides where the lookup needs more samples than a triangle's corners
and computes them (object space, :mod:`.edits.field`). This module turns the lattices of a
mesh into its part of its material's two tables: one record per refined face (its
resolution, first sample, jump threshold and world-space barycentric frame) and the
world-space samples. A refined face's flag is 2 + its record's index.
"""

from __future__ import annotations

import numpy as np

from .bsdf import LATTICE_RECORD, LATTICE_SAMPLE
from .edits.lattice import Lattice, jump_threshold

#: Samples converted together (bounded temporaries at any size).
BLOCK = 1 << 16


def records(lattice: Lattice, world: np.ndarray, faces: np.ndarray, to_world: np.ndarray,
            normal_to_world: np.ndarray, first_sample: int):
    """The material's records ``(K, LATTICE_RECORD)`` and samples ``(S, LATTICE_SAMPLE)``
    of one mesh's lattices (world space), its samples starting at ``first_sample``."""
    k = len(lattice)
    rec = np.zeros((k, LATTICE_RECORD))
    if k == 0:
        return rec, np.zeros((0, LATTICE_SAMPLE), np.float32)
    v = np.asarray(world[faces[lattice.faces]], np.float64)  # (K, 3, 3) as Mitsuba holds them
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
    # The samples in float32, as the table holds them (the same rounding), a block at a
    # time: whole-lattice float64 temporaries were ~100 MB at two million samples, at the
    # session's peak.
    samples = np.empty((len(lattice.p), LATTICE_SAMPLE), np.float32)
    for at in range(0, len(samples), BLOCK):
        part = slice(at, at + BLOCK)
        samples[part, 3:] = lattice.p[part] @ to_world[:3, :3].T + to_world[:3, 3]
        n_world = lattice.n[part] @ normal_to_world
        length = np.linalg.norm(n_world, axis=1, keepdims=True)
        samples[part, :3] = n_world / np.where(length > 0, length, 1)
    return rec, samples
