"""An ordered stack of edits with undo/redo, and the lookup L(X) it defines."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ShadeEditError, checked_calls
from ..geometry import Sphere, Surface, SurfacePoints
from ..values import choice, show, string
from .base import Edit, edit_from_dict
from .evaluate import MODES, lookup
from .files import EditFile


@checked_calls
@dataclass
class Edits:
    """The edit stack of one shape, oldest first, with undo/redo.

    Parameters
    ----------
    drags
        The edits, oldest first (:class:`~.drag.Drag` and operator records, or their file
        dictionaries). The attribute keeps its name from the paper's one kind, the drag.
    mode
        ``"sequential"`` (default) or ``"paper"``.
    """

    drags: list[Edit] = field(default_factory=list)
    mode: str = "sequential"
    _redo: list[Edit] = field(default_factory=list, repr=False)

    def __post_init__(self):
        choice(self.mode, "mode", MODES)
        if not isinstance(self.drags, list | tuple):
            raise ShadeEditError("drags must be a list of edits (records or their"
                                 f" dictionaries), got {show(self.drags)}")
        out = []
        for i, g in enumerate(self.drags):
            try:
                out.append(g if isinstance(g, Edit) else edit_from_dict(g))
            except ShadeEditError as e:
                raise ShadeEditError(f"drags[{i}]: {e}") from None
        self.drags = out

    def __len__(self) -> int:
        return len(self.drags)

    @property
    def default_kernel(self) -> str:
        """The kernel of a new drag: the paper's ``inverse`` in paper mode, else ``wendland``."""
        return "inverse" if self.mode == "paper" else "wendland"

    # ---------------------------------------------------------------- stack
    def push(self, drag: Edit) -> None:
        """Add a drag on top (clears the redo history)."""
        self.drags.append(_edit(drag, "drag"))
        self._redo.clear()

    def replace_newest(self, drag: Edit) -> None:
        """Replace the newest drag (a drag in progress moving); the redo history stays."""
        drag = _edit(drag, "drag")
        if not self.drags:
            raise ShadeEditError("there is no drag to replace")
        self.drags[-1] = drag

    def undo(self) -> Edit | None:
        """Remove the newest drag; returns it (None if there was none)."""
        if not self.drags:
            return None
        g = self.drags.pop()
        self._redo.append(g)
        return g

    def discard(self) -> Edit | None:
        """Remove the newest drag for good (not kept for redo): a drag still being made."""
        return self.drags.pop() if self.drags else None

    def redo(self) -> Edit | None:
        """Re-apply the last undone drag; returns it (None if there was none)."""
        if not self._redo:
            return None
        g = self._redo.pop()
        self.drags.append(g)
        return g

    # --------------------------------------------------------------- lookup
    def lookup(self, points, surface: Surface | None = None) -> np.ndarray:
        """L(X) for ``(N, 3)`` object-space points; ``surface`` defaults to the unit sphere.

        Points need not be vertices: each is projected onto the surface first.
        """
        surface = Sphere() if surface is None else surface
        if not isinstance(surface, Surface):
            raise ShadeEditError(f"surface must be a Surface (Sphere, MeshSurface), got"
                                 f" {type(surface).__name__}")
        if isinstance(points, str | bytes):
            raise ShadeEditError(f"points must be an (N, 3) array of numbers, not a string:"
                                 f" {show(points)}")
        try:
            pts = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError):
            raise ShadeEditError(
                f"points must be an (N, 3) array of numbers, got {show(points)}") from None
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise ShadeEditError(f"points must be an (N, 3) array, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise ShadeEditError("points contain NaN or Inf (points must be finite)")
        if len(pts) == 0:
            return np.zeros((0, 3))
        start = surface.project(pts)
        bad = ~np.isfinite(start.p).all(axis=1)
        if bad.any():
            where = [float(f"{v:.4g}") for v in pts[bad][0]]
            raise ShadeEditError(
                f"point {where} has no nearest point on {surface!r} (its centre, or too far"
                " from it to project: more than 1e12 times its size)")
        # Points given on the surface stay exactly as given.
        on = np.abs(start.p - pts).max(axis=1) <= 1e-9 * surface.size / np.sqrt(3)
        start.p[on] = pts[on]
        return lookup(self.drags, start, surface, self.mode).p

    def lookup_dr(self, x, surface: Surface):
        """L(X) for Dr.Jit points on an analytic surface (see :mod:`.analytic`)."""
        from .analytic import lookup_dr

        return lookup_dr(self.drags, self.mode, x, surface)

    # ----------------------------------------------------------------- files
    def to_dict(self, shape: str | None = None) -> dict:
        """The stack as an edit file dictionary (version 2; ``shape`` names its shape)."""
        return self._file(shape).to_dict()

    def save(self, path, shape: str | None = None) -> None:
        """Write the stack as an edit file, atomically."""
        self._file(shape).save(path)

    def _file(self, shape: str | None) -> EditFile:
        if shape is not None:
            string(shape, "shape", "a shape id (a string)")
        return EditFile(self.mode, [(shape, g) for g in self.drags])

    @classmethod
    def from_file(cls, file: EditFile, shape: str | None = None) -> Edits:
        """The stack of one shape of an edit file (the only one when ``shape`` is None)."""
        if not isinstance(file, EditFile):
            raise ShadeEditError(f"file must be an EditFile (EditFile.load(path)), got"
                                 f" {type(file).__name__}")
        return cls(file.edits_of(shape), file.mode)

    @classmethod
    def load(cls, path, shape: str | None = None) -> Edits:
        """The stack of one shape from an edit file (the only one when ``shape`` is None)."""
        return cls.from_file(EditFile.load(path), shape)


def _edit(value, what: str) -> Edit:
    """An edit record, or its file dictionary made one."""
    if isinstance(value, dict):
        return edit_from_dict(value)
    if not isinstance(value, Edit):
        raise ShadeEditError(f"{what} must be an edit record (Drag, Scale, ...) or its"
                             f" dictionary, got {type(value).__name__}")
    return value


def load_edits(path, shape: str | None = None) -> Edits:
    """Read one shape's edit stack from an edit file (see :meth:`Edits.load`)."""
    return Edits.load(path, shape)


__all__ = ["Edits", "SurfacePoints", "load_edits"]
