"""Writing triangle meshes as binary PLY files that Mitsuba's ``ply`` loader reads."""

from __future__ import annotations

import os

import numpy as np


def write_ply(
    path: str | os.PathLike,
    positions: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray | None = None,
    uvs: np.ndarray | None = None,
    attributes: dict[str, np.ndarray] | None = None,
) -> None:
    """Write a binary little-endian PLY.

    ``attributes`` maps a name to an (N, 3) array stored as ``<name>_x/_y/_z``; Mitsuba loads
    it as the mesh attribute ``vertex_<name>`` (3 channels: 2-channel ones are dropped).
    """
    cols = [("x", "y", "z")]
    data = [np.asarray(positions, np.float32)]
    if normals is not None:
        cols.append(("nx", "ny", "nz"))
        data.append(np.asarray(normals, np.float32))
    if uvs is not None:
        cols.append(("u", "v"))
        data.append(np.asarray(uvs, np.float32))
    for name, values in (attributes or {}).items():
        cols.append((f"{name}_x", f"{name}_y", f"{name}_z"))
        data.append(np.asarray(values, np.float32))
    vertex = np.ascontiguousarray(np.concatenate(data, axis=1), dtype="<f4")
    faces = np.asarray(faces, dtype="<i4")
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertex)}"]
    header += [f"property float {c}" for group in cols for c in group]
    header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    header += ["end_header"]
    face_rec = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face_rec["n"] = 3
    face_rec["i"] = faces
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode("ascii"))
        f.write(vertex.tobytes())
        f.write(face_rec.tobytes())
