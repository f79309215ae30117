"""Where the bundled scenes live, and finding a scene by name from any working directory.

The top-level ``scenes/`` folder ships inside the package as ``mi_shadeedit.scenes``, so
``shadeedit render sphere`` (or ``sphere.xml``, or ``scenes/sphere.xml``) works wherever it is
typed: a file of that name in the working directory wins, else the bundled one is used.
"""

from __future__ import annotations

import difflib
import os
from importlib import resources
from pathlib import Path

from .errors import ShadeEditError
from .values import one_line


def scenes_folder() -> Path:
    """The bundled scenes folder: the installed package's, or the source tree's ``scenes/``."""
    try:
        folder = Path(str(resources.files("mi_shadeedit.scenes")))
    except ModuleNotFoundError:  # a source checkout that is not installed
        folder = Path(__file__).resolve().parents[1] / "scenes"
    return folder


def bundled_names() -> list[str]:
    """Names of the bundled scenes and edit files (``sphere.xml``, ``fig1_edits.json``, ...)."""
    folder = scenes_folder()
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.suffix in (".xml", ".json"))


def _bundled_candidate(name: str) -> Path | None:
    p = Path(name)
    if p.is_absolute() or ".." in p.parts:
        return None
    if len(p.parts) == 2 and p.parts[0] == "scenes":  # the README's scenes/sphere.xml
        p = Path(p.parts[1])
    if len(p.parts) != 1:
        return None
    folder = scenes_folder()
    for candidate in (folder / p, folder / (p.name + ".xml")):
        if candidate.is_file():
            return candidate
    return None


def _did_you_mean(name: str | os.PathLike, scenes: list[str]) -> str:
    """``"did you mean sphere? "`` where ``name`` is a near miss of a bundled scene, else ``""``."""
    stem = Path(os.fspath(name)).name.removesuffix(".xml")
    close = difflib.get_close_matches(stem, scenes, n=1, cutoff=0.75)
    return f"did you mean {close[0]}? " if close else ""


def bundled_scene(name: str | os.PathLike) -> Path:
    """Path of a bundled scene (or edit file) given by name.

    Parameters
    ----------
    name
        ``"sphere"``, ``"sphere.xml"``, ``"scenes/sphere.xml"`` or ``"fig1_edits.json"``.

    Raises
    ------
    ShadeEditError
        If no bundled file has that name.
    """
    found = _bundled_candidate(os.fspath(name))
    if found is None:
        scenes = [n.removesuffix(".xml") for n in bundled_names() if n.endswith(".xml")]
        listed = ", ".join(scenes) or "none: reinstall mi_shadeedit"
        raise ShadeEditError(f"scene file not found: {one_line(os.fspath(name))}"
                             f" ({_did_you_mean(name, scenes)}bundled scenes: {listed})")
    return found


def resolve_input(path: str | os.PathLike, what: str = "scene file") -> Path:
    """``path`` if it exists; else the bundled file of that name; else an error.

    Parameters
    ----------
    path
        A file path, or the name of a bundled scene or edit file.
    what
        What the file is, for the message: ``"<what> not found: <path>"``.
    """
    p = Path(path)
    if p.is_dir():
        raise ShadeEditError(f"{what} {one_line(str(p))} is a folder, not a file")
    if p.exists():
        if what == "scene file" and p.suffix.lower() in (".ply", ".obj", ".stl", ".serialized"):
            # (Mitsuba's XML parser said "No document element found (line 1924, ...)".)
            raise ShadeEditError(
                f"{one_line(str(p))} is a mesh, not a scene: `shadeedit new {one_line(str(p))}`"
                " writes a scene with the shadeedit material on it")
        return p
    found = _bundled_candidate(os.fspath(path))
    if found is None:
        hint = ""
        if what == "scene file" and p.suffix in ("", ".xml") and len(p.parts) == 1:
            # A bare name may have meant a bundled scene: say which there are.
            scenes = [n.removesuffix(".xml") for n in bundled_names() if n.endswith(".xml")]
            hint = (f" ({_did_you_mean(p, scenes)}bundled scenes: {', '.join(scenes)})"
                    if scenes else "")
        raise ShadeEditError(f"{what} not found: {one_line(str(p))}{hint}")
    return found
