"""Checking the mesh files a scene names before Mitsuba reads them.

Mitsuba's loaders trust their input: a PLY face index at or past the vertex count crashes the
interpreter (index 1e6, 2^31 - 1) or reads past the buffer, OBJ's relative (negative) indices
are refused although the format allows them, and a file with vertices but no faces loads into
a mesh that warns about normals. :func:`checked_mesh_file` reads the file's faces first:

- an index out of range is a one-line :class:`~mi_shadeedit.errors.ShadeEditError` naming
  the file, the face and the vertex count;
- a file with no faces (or nothing at all) is one too;
- an OBJ with relative indices is rewritten with absolute ones into a temporary copy, which
  Mitsuba then loads in its place (the copy lives as long as the process).

PLY (ASCII, binary little and big endian) and OBJ; other formats pass unchecked.
"""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .errors import ShadeEditError

__all__ = ["checked_mesh_file"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_rewritten: dict[tuple, Path] = {}
_folder: Path | None = None


def checked_mesh_file(path: str | os.PathLike) -> Path:
    """``path`` if Mitsuba can load it as it is, else the rewritten copy to load instead.

    Raises
    ------
    ShadeEditError
        Naming the file and the first bad face, or saying the file has no faces.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".obj":
        return _check_obj(path)
    if suffix == ".ply":
        _check_ply(path)
    return path


def _error(path: Path, what: str) -> ShadeEditError:
    return ShadeEditError(f"mesh file {path.name}: {what}")


# ---------------------------------------------------------------------------------- OBJ
_KINDS = (b"v", b"vt", b"vn")
_NAMES = {b"v": "vertex", b"vt": "texture coordinate", b"vn": "normal"}


def _check_obj(path: Path) -> Path:
    try:
        data = path.read_bytes()
    except OSError as e:
        raise _error(path, f"cannot be read ({e.strerror})") from None
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    faces = 0
    relative = False
    lines = data.splitlines()
    out = None
    for number, line in enumerate(lines, 1):
        head = line[:3]
        if head.startswith(b"v ") or head.startswith(b"v\t"):
            counts[b"v"] += 1
        elif head.startswith(b"vt"):
            counts[b"vt"] += 1
        elif head.startswith(b"vn"):
            counts[b"vn"] += 1
        elif head.startswith(b"f ") or head.startswith(b"f\t"):
            faces += 1
            tokens = line.split()[1:]
            if len(tokens) < 3:
                raise _error(path, f"face {faces} (line {number}) has {len(tokens)} vertices"
                                   " (a face needs at least 3)")
            fixed = []
            for token in tokens:
                parts = token.split(b"/")
                if len(parts) > 3 or not parts[0]:
                    raise _error(path, f"face {faces} (line {number}):"
                                       f" {token.decode(errors='replace')!r} is not a vertex"
                                       " reference")
                for k, raw in enumerate(parts):
                    if not raw:
                        continue
                    kind = _KINDS[k]
                    try:
                        i = int(raw)
                    except ValueError:
                        raise _error(path, f"face {faces} (line {number}):"
                                           f" {token.decode(errors='replace')!r} is not a"
                                           " vertex reference") from None
                    n = counts[kind]
                    if i < 0:
                        relative = True
                        i = n + 1 + i
                    if not 1 <= i <= n:
                        why = (" (OBJ counts from 1; negative numbers count back from the"
                               " last)") if i == 0 else ""
                        raise _error(path, f"face {faces} (line {number}) refers to"
                                           f" {_NAMES[kind]} {raw.decode()} but only {n} are"
                                           f" defined before it{why}")
                    parts[k] = str(i).encode()
                fixed.append(b"/".join(parts))
            if relative:
                if out is None:
                    out = list(lines[:number - 1])
                out.append(b"f " + b" ".join(fixed))
                continue
        if out is not None:
            out.append(line)
    if counts[b"v"] == 0:
        raise _error(path, "has no vertices")
    if faces == 0:
        raise _error(path, f"has {counts[b'v']} vertices but no faces")
    if out is None:
        return path
    return _rewritten_copy(path, b"\n".join(out) + b"\n")


def _rewritten_copy(path: Path, data: bytes) -> Path:
    global _folder
    stat = path.stat()
    key = (str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    cached = _rewritten.get(key)
    if cached is not None and cached.exists():
        return cached
    if _folder is None:
        _folder = Path(tempfile.mkdtemp(prefix="shadeedit-meshes-"))
        atexit.register(shutil.rmtree, _folder, True)
    target = _folder / f"{len(_rewritten)}-{path.name}"
    target.write_bytes(data)
    _rewritten[key] = target
    return target


# ---------------------------------------------------------------------------------- PLY
def _check_ply(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise _error(path, f"cannot be read ({e.strerror})") from None
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise _error(path, "is not a PLY file (no 'ply' ... 'end_header' header)")
    header = data[:end].decode("ascii", errors="replace").splitlines()
    body = end + len(b"end_header")
    body += 2 if data[body:body + 2] == b"\r\n" else 1
    fmt = None
    elements: list[list] = []  # [name, count, [(name, type) or (name, "list", count, item)]]
    for line in header[1:]:
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            fmt = words[1]
        elif words[0] == "element":
            elements.append([words[1], int(words[2]), []])
        elif words[0] == "property" and elements:
            if words[1] == "list":
                elements[-1][2].append((words[4], "list", words[2], words[3]))
            else:
                elements[-1][2].append((words[2], words[1]))
    counts = {name: count for name, count, _ in elements}
    n_vertices = counts.get("vertex", 0)
    if n_vertices == 0:
        raise _error(path, "has no vertices")
    if counts.get("face", 0) == 0:
        raise _error(path, f"has {n_vertices} vertices but no faces")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise _error(path, f"has an unknown PLY format {fmt!r}")
    try:
        faces = _ply_faces(data, body, fmt, elements)
    except (ValueError, IndexError, KeyError, TypeError):
        raise _error(path, "is truncated or malformed (its faces could not be read)") from None
    if isinstance(faces, np.ndarray):  # every face the same length: one test
        bad_faces = np.flatnonzero(((faces < 0) | (faces >= n_vertices)).any(axis=1))
        first = int(bad_faces[0]) if len(bad_faces) else None
    else:
        first = next((i for i, f in enumerate(faces)
                      if len(f) and (min(f) < 0 or max(f) >= n_vertices)), None)
    if first is not None:
        face = np.asarray(faces[first])
        value = int(face[(face < 0) | (face >= n_vertices)][0])
        raise _error(path, f"face {first} refers to vertex {value} but the file has"
                           f" {n_vertices} vertices (0..{n_vertices - 1})")


def _ply_faces(data: bytes, at: int, fmt: str, elements):
    """The vertex index lists of the ``face`` element (a list of arrays)."""
    if fmt == "ascii":
        text = data[at:].split()
        pos = 0
        for name, count, props in elements:
            if name != "face":
                for _ in range(count):
                    for p in props:
                        pos += 1 + int(text[pos]) if p[1] == "list" else 1
                continue
            faces = []
            for _ in range(count):
                for p in props:
                    if p[1] == "list":
                        n = int(text[pos])
                        values = [int(v) for v in text[pos + 1:pos + 1 + n]]
                        if p[0] in ("vertex_indices", "vertex_index"):
                            faces.append(values)
                        pos += 1 + n
                    else:
                        pos += 1
            return faces
        raise KeyError("face")
    order = "<" if fmt == "binary_little_endian" else ">"
    for name, count, props in elements:
        fixed = all(p[1] != "list" for p in props)
        if name != "face" and fixed:
            at += count * sum(np.dtype(_PLY_TYPES[p[1]]).itemsize for p in props)
            continue
        if name != "face":  # lists outside the faces: walk them
            for _ in range(count):
                at = _skip_record(data, at, props, order)
            continue
        return _binary_faces(data, at, count, props, order)
    raise KeyError("face")


def _skip_record(data: bytes, at: int, props, order: str) -> int:
    for p in props:
        if p[1] == "list":
            ct, it = np.dtype(order + _PLY_TYPES[p[2]]), np.dtype(order + _PLY_TYPES[p[3]])
            n = int(np.frombuffer(data, ct, 1, at)[0])
            at += ct.itemsize + n * it.itemsize
        else:
            at += np.dtype(_PLY_TYPES[p[1]]).itemsize
    return at


def _binary_faces(data: bytes, at: int, count: int, props, order: str):
    if len(props) == 1 and props[0][1] == "list":
        # The common layout: one list per face. Try every face having the first's length.
        ct = np.dtype(order + _PLY_TYPES[props[0][2]])
        it = np.dtype(order + _PLY_TYPES[props[0][3]])
        n = int(np.frombuffer(data, ct, 1, at)[0])
        record = np.dtype([("n", ct), ("i", it, (n,))])
        if at + count * record.itemsize <= len(data):
            rec = np.frombuffer(data, record, count, at)
            if np.all(rec["n"] == n):
                return rec["i"].astype(np.int64)
    faces = []
    for _ in range(count):
        for p in props:
            if p[1] == "list":
                ct = np.dtype(order + _PLY_TYPES[p[2]])
                it = np.dtype(order + _PLY_TYPES[p[3]])
                n = int(np.frombuffer(data, ct, 1, at)[0])
                values = np.frombuffer(data, it, n, at + ct.itemsize).astype(np.int64)
                if p[0] in ("vertex_indices", "vertex_index"):
                    faces.append(values)
                at += ct.itemsize + n * it.itemsize
            else:
                at += np.dtype(_PLY_TYPES[p[1]]).itemsize
    return faces
