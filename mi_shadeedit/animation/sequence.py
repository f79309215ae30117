"""A mesh that moves: one pose per frame, every pose with the same triangles.

Frames come from files named by a pattern (one PLY or OBJ per frame) or from arrays made in
Python. A pattern names the frame number as ``{frame}`` / ``{frame:04d}`` (Python), ``####``
(one ``#`` per digit, zero-padded) or ``%04d`` (printf)::

    MeshSequence.from_pattern("walk/body_####.ply")          # every frame found
    MeshSequence.from_pattern("walk/body_{frame:04d}.ply", frames=range(0, 20))
    MeshSequence.from_arrays(positions, faces)               # (F, V, 3), (T, 3)

Files are read by Mitsuba's own loaders (checked first, :mod:`~mi_shadeedit.meshfiles`), so
a pose's vertices are in the order the scene's mesh has them. Positions are object space
(the file's coordinates); the scene's ``to_world`` applies to every pose.
"""

from __future__ import annotations

import functools
import glob
import os
import re
from pathlib import Path

import numpy as np

from ..errors import ShadeEditError
from ..values import one_line, show

__all__ = ["MeshSequence", "frame_pattern", "frames_on_disk"]

_PY = re.compile(r"\{frame(?::0?(\d+)d)?\}")
_HASH = re.compile(r"#+")
_PRINTF = re.compile(r"%0?(\d*)d")


def frame_pattern(pattern: str, what: str = "pattern"):
    """``(format(frame) -> str, glob, regex)`` of a frame file pattern (see the module)."""
    text = os.fspath(pattern) if isinstance(pattern, os.PathLike) else pattern
    if not isinstance(text, str) or not text:
        raise ShadeEditError(f"{what} must be a file pattern such as 'body_####.ply', got"
                             f" {show(pattern)}")
    for rx in (_PY, _HASH, _PRINTF):
        found = list(rx.finditer(text))
        if len(found) > 1:
            raise ShadeEditError(f"{what} {one_line(text)} names the frame number twice")
        if found:
            m = found[0]
            width = len(m.group(0)) if rx is _HASH else int(m.group(1) or 0)
            head, tail = text[: m.start()], text[m.end():]
            break
    else:
        example = "frames/frame_####.png" if what in ("output", "-o") else "body_####.ply"
        raise ShadeEditError(
            f"{what} {one_line(text)} has no frame number: write it as ####, {{frame:04d}}"
            f" or %04d (e.g. {example})")

    def name(frame: int) -> str:
        digits = str(abs(frame)).zfill(width)
        return f"{head}{'-' if frame < 0 else ''}{digits}{tail}"

    rx = re.compile(re.escape(head) + r"(-?\d+)" + re.escape(tail) + r"\Z")
    return name, glob.escape(head) + "*" + glob.escape(tail), rx


class MeshSequence:
    """Poses of one mesh, frame by frame, sharing one triangle list.

    Use :meth:`from_pattern` or :meth:`from_arrays`.

    Attributes
    ----------
    frames
        The frame numbers, increasing.
    faces
        ``(T, 3)`` the triangles of every pose.
    vertex_count
        Vertices per pose.
    """

    def __init__(self, frames, faces, vertex_count: int, load, names=None):
        self.frames = list(frames)
        self.faces = faces
        self.vertex_count = vertex_count
        self._load = load
        self._names = names or {}

    def __len__(self) -> int:
        return len(self.frames)

    def __repr__(self) -> str:
        span = f"{self.frames[0]}..{self.frames[-1]}" if self.frames else "none"
        return f"MeshSequence({len(self)} frames {span}, {self.vertex_count} vertices)"

    def name(self, frame: int) -> str:
        """Where a frame comes from, for messages (its file, or 'frame N')."""
        return self._names.get(frame, f"frame {frame}")

    def _check(self, frame) -> int:
        if isinstance(frame, bool) or not isinstance(frame, int | np.integer):
            raise ShadeEditError(f"frame must be a whole number, got {show(frame)}")
        if int(frame) not in self._index:
            raise ShadeEditError(
                f"frame {frame} is not in the mesh sequence (it has frames"
                f" {self.frames[0]}..{self.frames[-1]})" if self.frames else
                "the mesh sequence has no frames")
        return int(frame)

    @functools.cached_property
    def _index(self) -> set[int]:
        return set(self.frames)

    def pose(self, frame: int) -> tuple[np.ndarray, np.ndarray | None]:
        """``(positions (V, 3) float64, normals (V, 3) or None)`` of one frame (object space;
        None: the file stores no normals, Mitsuba computes them)."""
        return self._load(self._check(frame))

    def positions(self, frame: int) -> np.ndarray:
        return self.pose(frame)[0]

    # ------------------------------------------------------------ sources
    @classmethod
    def from_arrays(cls, positions, faces, first: int = 0, normals=None) -> MeshSequence:
        """Poses made in Python: ``positions`` ``(F, V, 3)``, ``faces`` ``(T, 3)``, frames
        numbered from ``first``; ``normals`` ``(F, V, 3)`` or None (Mitsuba's own)."""
        try:
            p = np.asarray(positions, np.float64)
        except (TypeError, ValueError):
            raise ShadeEditError(f"positions must be an (F, V, 3) array, got {show(positions)}"
                                 ) from None
        if p.ndim != 3 or p.shape[2] != 3 or p.shape[0] == 0 or p.shape[1] == 0:
            raise ShadeEditError(f"positions must be an (F, V, 3) array with F, V >= 1, got"
                                 f" shape {p.shape}")
        bad = np.flatnonzero(~np.isfinite(p).all(axis=(1, 2)))
        if len(bad):
            raise ShadeEditError(f"frame {first + int(bad[0])}: positions hold NaN or Inf")
        f = _faces(faces, p.shape[1], "faces")
        n = None
        if normals is not None:
            n = np.asarray(normals, np.float64)
            if n.shape != p.shape:
                raise ShadeEditError(f"normals must have the positions' shape {p.shape}, got"
                                     f" {n.shape}")
        first = int(first)
        frames = range(first, first + len(p))
        return cls(frames, f, p.shape[1],
                   lambda k: (p[k - first], None if n is None else n[k - first]))

    @classmethod
    def from_pattern(cls, pattern, frames=None) -> MeshSequence:
        """Poses from files, one per frame (see the module notes for patterns).

        ``frames``: the frame numbers to use (default: every file the pattern finds). Every
        file is read once now, so that a missing frame or one whose vertices or triangles
        differ from the first is an error before anything renders.

        Raises
        ------
        ShadeEditError
            One line naming the file: missing, unreadable, or of another topology.
        """
        name, _, _ = frame_pattern(pattern)
        if frames is None:
            frames = frames_on_disk(pattern)
        else:
            frames = [int(f) for f in frames]
        if not frames:
            raise ShadeEditError("the mesh sequence has no frames (an empty frame range)")
        paths = {f: Path(name(f)) for f in frames}
        missing = [f for f in frames if not paths[f].is_file()]
        if missing:
            more = (f" (and {len(missing) - 1} more file{'s' * (len(missing) > 2)})"
                    if len(missing) > 1 else "")
            try:
                found = frames_on_disk(pattern)
                have = f"; the files found hold frames {found[0]}..{found[-1]}"
            except ShadeEditError:
                have = ""
            else:
                have += _padding_hint(pattern, name)
            raise ShadeEditError(f"frame {missing[0]}: mesh file {one_line(str(paths[missing[0]]))}"
                                 f" not found{more}{have}")
        first = frames[0]
        p0, f0, _ = _read(paths[first])
        for k in frames[1:]:
            p, f, _ = _read(paths[k])
            if len(p) != len(p0):
                raise ShadeEditError(
                    f"mesh file {paths[k].name} has {len(p)} vertices, frame {first}'s"
                    f" ({paths[first].name}) {len(p0)}: every frame needs the same topology")
            if f.shape != f0.shape or not np.array_equal(f, f0):
                raise ShadeEditError(
                    f"mesh file {paths[k].name}: its triangles differ from frame {first}'s"
                    f" ({paths[first].name}): every frame needs the same topology")

        @functools.lru_cache(maxsize=2)
        def load(k):
            p, _, n = _read(paths[k])
            return p, n

        return cls(frames, f0, len(p0), load, {k: str(v) for k, v in paths.items()})


def _padding_hint(pattern, name) -> str:
    """What to write instead, when the files on disk number their frames with another
    count of digits than ``pattern`` (``body_###.ply`` for ``body_0000.ply``)."""
    _, pattern_glob, rx = frame_pattern(pattern)
    for path in sorted(glob.glob(pattern_glob)):
        m = rx.match(path)
        if m and path != name(int(m.group(1))):
            digits = len(m.group(1).lstrip("-"))
            return (f", numbered with {digits} digits ({Path(path).name}): write the frame"
                    f" number as {'#' * digits}")
    return ""


def frames_on_disk(pattern) -> list[int]:
    """The frame numbers of the files a pattern names, increasing (one line if none)."""
    _, pattern_glob, rx = frame_pattern(pattern)
    found = sorted(int(m.group(1)) for m in (rx.match(p) for p in glob.glob(pattern_glob)) if m)
    if not found:
        raise ShadeEditError(f"no mesh file matches {one_line(str(pattern))}")
    return found


def _faces(faces, n_vertices: int, what: str) -> np.ndarray:
    try:
        f = np.asarray(faces)
    except (TypeError, ValueError):
        raise ShadeEditError(f"{what} must be a (T, 3) array of vertex indices") from None
    if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0 or not np.issubdtype(f.dtype, np.integer):
        raise ShadeEditError(f"{what} must be a (T, 3) integer array, got shape {f.shape}"
                             f" of {f.dtype}")
    if f.min() < 0 or f.max() >= n_vertices:
        raise ShadeEditError(f"{what} index vertices 0..{n_vertices - 1}; found {int(f.max())}"
                             if f.max() >= n_vertices else f"{what} hold negative indices")
    return f.astype(np.int64)


def _read(path: Path):
    """Positions, triangles and normals (None if the file has none) as Mitsuba loads them."""
    import mitsuba as mi

    from ..editable import file_has_normals
    from ..meshfiles import checked_mesh_file
    from ..variant import set_variant

    set_variant()  # the active one, else llvm_ad_rgb: Mitsuba's loaders need a variant

    kind = {".ply": "ply", ".obj": "obj"}.get(path.suffix.lower())
    if kind is None:
        raise ShadeEditError(f"mesh file {path.name}: not a .ply or .obj file")
    load = checked_mesh_file(path)
    try:
        mesh = mi.load_dict({"type": kind, "filename": str(load)})
    except RuntimeError as e:
        from ..values import mitsuba_message

        raise ShadeEditError(f"mesh file {path.name}: {mitsuba_message(e)}") from None
    params = mi.traverse(mesh)
    p = np.array(params["vertex_positions"], np.float64).reshape(-1, 3)
    f = np.array(params["faces"], np.int64).reshape(-1, 3)
    n = None
    if file_has_normals(path) and mesh.has_vertex_normals():
        n = np.array(params["vertex_normals"], np.float64).reshape(-1, 3)
    return p, f, n
