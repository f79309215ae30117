"""Edit files: JSON, one list of edits in the order they were made, each naming its shape.

Version 2::

    {"version": 2, "mode": "sequential" | "paper",
     "edits": [{"type": "drag", "shape": "spot", "source": [x, y, z], "target": [x, y, z],
                "kernel": "wendland" | "inverse", "radius": r,
                "distance": "euclidean" | "geodesic"}]}

Version 1 files have no ``shape``: their edits belong to the scene's one editable shape.
Version 3 adds keyframes: an edit may hold ``"keys"``, its parameters' values at frames
(:mod:`.keys`). A file is written as version 3 only when it holds keys, so that still edits
stay readable by releases that know version 2.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field

from ..errors import ShadeEditError
from ..fileio import atomic_output
from ..values import choice, file_path, one_line, read_json, string
from .base import Edit, edit_from_dict
from .evaluate import MODES
from .keys import Keys

EDIT_FILE_VERSION = 3
#: The version of a file without keys (readable by releases before keyframes).
STILL_FILE_VERSION = 2
READABLE_VERSIONS = (1, 2, 3)
#: The most edits a file may hold: far beyond any made by hand (each costs a pass over the
#: points it reaches, and a loop iteration per shading point on an analytic shape).
MAX_EDITS = 10_000


@dataclass
class EditFile:
    """The contents of an edit file: a mode, ``(shape id or None, edit)`` in order, and the
    keys of some edits (by their position in ``entries``)."""

    mode: str = "sequential"
    entries: list[tuple[str | None, Edit]] = field(default_factory=list)
    version: int = EDIT_FILE_VERSION
    keys: dict[int, Keys] = field(default_factory=dict)

    @property
    def shapes(self) -> list[str | None]:
        """The shapes named, in order of first appearance."""
        return list(dict.fromkeys(s for s, _ in self.entries))

    def edits_of(self, shape: str | None = None) -> list[Edit]:
        """The edits of one shape, in order (None: the file must name at most one shape)."""
        if shape is not None:
            string(shape, "shape", "a shape id (a string)")
        if shape is None:
            named = self.shapes
            if len(named) > 1:
                raise ShadeEditError(
                    f"the edit file has edits for several shapes ({', '.join(map(str, named))});"
                    " name one")
            return [g for _, g in self.entries]
        return [g for s, g in self.entries if s in (shape, None)]

    def to_dict(self) -> dict:
        edits = []
        for i, (shape, g) in enumerate(self.entries):
            d = g.to_dict()
            if shape is not None:
                d = {"type": d.pop("type"), "shape": shape, **d}
            if self.keys.get(i):
                d["keys"] = self.keys[i].to_dict()
            edits.append(d)
        keyed = any(self.keys.get(i) for i in range(len(self.entries)))
        return {"version": EDIT_FILE_VERSION if keyed else STILL_FILE_VERSION,
                "mode": self.mode, "edits": edits}

    @classmethod
    def from_dict(cls, d) -> EditFile:
        if not isinstance(d, dict):
            raise ShadeEditError("edit file must hold a JSON object")
        version = d.get("version")
        if isinstance(version, bool) or version not in READABLE_VERSIONS:
            raise ShadeEditError(
                f"unsupported edit file version {version!r} (this reads"
                f" {', '.join(map(str, READABLE_VERSIONS))})")
        unknown = set(d) - {"version", "mode", "edits"}
        if unknown:
            raise ShadeEditError(f"unknown edit file field(s): {', '.join(sorted(unknown))}")
        mode = choice(d.get("mode", "sequential"), "edit mode", MODES)
        edits = d.get("edits", [])
        if not isinstance(edits, list):
            raise ShadeEditError("\"edits\" must be a list")
        if len(edits) > MAX_EDITS:
            raise ShadeEditError(f"the file has {len(edits)} edits; at most {MAX_EDITS} are"
                                 " supported")
        entries, keys = [], {}
        for i, e in enumerate(edits):
            try:
                shape = e.get("shape") if isinstance(e, dict) else None
                if version == 1 and shape is not None:
                    raise ShadeEditError("version 1 edits have no \"shape\" (use version 2)")
                if shape is not None and not (isinstance(shape, str) and shape):
                    raise ShadeEditError(f"\"shape\" must be a shape id (a string), got {shape!r}")
                tracks = None
                if isinstance(e, dict) and "keys" in e:
                    if version < 3:
                        raise ShadeEditError(f"version {version} edits have no \"keys\""
                                             " (keyframes need version 3)")
                    e = dict(e)
                    tracks = e.pop("keys")
                edit = edit_from_dict(e)
                entries.append((shape, edit))
                if tracks is not None:
                    keys[i] = Keys.checked(tracks, edit)
            except ShadeEditError as err:
                raise ShadeEditError(f"edit {i + 1}: {err}") from None
        return cls(mode, entries, version, keys)

    def save(self, path: str | os.PathLike) -> None:
        """Write the file atomically (an existing file is replaced only on success).

        Raises
        ------
        ShadeEditError
            Naming ``path``, if it is not a path, is a folder, or its folder does not exist.
        """
        text = json.dumps(self.to_dict(), indent=2) + "\n"
        with atomic_output(path, what="path") as tmp, open(tmp, "w", encoding="utf-8") as f:
            f.write(text)

    @classmethod
    def load(cls, path: str | os.PathLike) -> EditFile:
        """Read and check an edit file (one-line :class:`ShadeEditError` on any problem)."""
        shown = file_path(path, "path")
        if shown.is_dir():
            raise ShadeEditError(f"path {one_line(str(shown))} is a folder; give an edit file"
                                 " (.json) in it")
        if not shown.exists() and not shown.is_symlink():
            raise ShadeEditError(f"path {one_line(str(shown))}: edit file not found")
        data = read_json(path, "edit file")
        try:
            return cls.from_dict(data)
        except ShadeEditError as e:
            raise ShadeEditError(f"{path}: {e}") from None
